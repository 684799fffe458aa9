"""The key of a kept program (`jaxsnake._programs`): what a trace depends on, exactly.

Oracle: the definition of a trace's inputs. Two calls share a key exactly when they give
the same trace: same static values (by type and exact value), same array shapes, dtypes
and weak types, whatever the array values. Static parts that jaxsnake cannot name (the
user's own code, unknown objects) have no key. Whole-process behaviour (a warm process
skipping the trace, corrupt entries, the off switch) is in `test_compile_cache.py`.
"""

import functools

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake import _programs
from jaxsnake.simulation import SimulationOptions

FN = js.simulate  # any function of the package: it names the program


def key(*args):
    return _programs.program_key(FN, args)


def test_array_values_do_not_enter_the_key_but_shapes_dtypes_and_weak_types_do():
    a = jnp.arange(3.0)
    assert key(a) == key(a + 1.0) == key(np.arange(3.0))
    assert key(a) != key(jnp.arange(4.0))
    assert key(a) != key(a.astype(jnp.float32))
    assert key(jnp.asarray(1.0)) != key(jnp.asarray(1.0, dtype=jnp.float64) + np.float64(0))  # weak vs strong


@pytest.mark.parametrize(
    "a, b",
    [
        (1, 1.0),
        (1, True),
        (0.1, 0.1 + 2**-56),  # one bit apart
        ("lu", "schur"),
        ((1, 2), [1, 2]),
        (None, ()),
        ({"a": 1, "b": 2}, {"a": 1, "b": 3}),
    ],
)
def test_static_values_enter_the_key_by_type_and_exact_value(a, b):
    assert key(a) == key(a) and key(a) != key(b)


def test_options_that_change_the_trace_change_the_key():
    base = dict(t1=1.0, rtol=1e-8, atol=1e-8)
    same = key(SimulationOptions(**base)), key(SimulationOptions(**base))
    assert same[0] == same[1]
    for change in (
        dict(stepsize_controller=diffrax.PIDController(rtol=1e-9, atol=1e-8)),  # floats: static
        dict(solver=diffrax.Dopri8()),
        dict(formulation="hamiltonian"),
        dict(linear_solver="schur"),
        dict(max_steps=100),
        dict(stop_at_singularity=False),
        dict(ts=jnp.linspace(0.0, 1.0, 11)),
    ):
        assert key(SimulationOptions(**base | change)) != same[0], change
    # t1 and the default controller's tolerances are arrays: their values are arguments
    # of the program, not part of its key
    assert key(SimulationOptions(**base | dict(t1=2.0, ts=jnp.linspace(0.0, 2.0, 101)))) == same[0]
    assert key(SimulationOptions(**base | dict(rtol=1e-9, atol=1e-11))) == same[0]


def test_systems_and_controls_of_the_package_have_keys():
    board = js.Snakeboard(js.SnakeboardParams.realistic())
    drive = js.PrescribedShape(js.drive_gait())
    assert key(board, drive) == key(board, js.PrescribedShape(js.drive_gait()))
    # the gaits' amplitudes, frequencies and phases are arrays: arguments, not key
    assert key(board, drive) == key(board, js.PrescribedShape(js.rotate_gait()))
    assert key(board, drive) != key(board, js.Torque(js.ConstantSignal(jnp.zeros(2))))
    assert key(board) != key(js.ChaplyginSleigh())


class UserSystem(eqx.Module):
    mass: float = 1.0


def _user_function(x):
    return x


@pytest.mark.parametrize("thing", [UserSystem(), _user_function, lambda x: x, object(), (1, object())])
def test_code_outside_the_package_has_no_key(thing):
    with pytest.raises(_programs.Unnamed):
        key(thing)


def test_a_tracer_has_no_key():
    import jax

    def f(x):
        with pytest.raises(_programs.Unnamed):
            key(x)
        return x

    jax.jit(f)(1.0)


def test_package_functions_are_named_with_what_they_close_over():
    assert key(js.drive_gait) == key(js.drive_gait) != key(js.park_gait)
    assert key(functools.partial(np.add, 1)) != key(functools.partial(np.add, 2))


def test_jitted_functions_of_the_package_are_named_by_what_they_wrap():
    from jaxsnake import mechanics

    system = js.systems.Landau(B=2.0, k=1.0)
    q, qdot = system.initial_state()
    g = mechanics.guler_system(system.lagrangian, q, qdot)  # holds `eqx.filter_jit` functions
    assert key(g) == key(mechanics.guler_system(system.lagrangian, q, qdot))
    assert key(g) != key(
        mechanics.guler_system(js.systems.Gauge().lagrangian, *js.systems.Gauge().initial_state())
    )


def test_arrays_a_function_closes_over_enter_the_key_by_value():
    """A closed-over array is a constant of the trace (`jax.tree.flatten` does not reach
    it): Landau's B lives in the closures of its Güler system."""
    from jaxsnake import mechanics

    def guler(B):
        system = js.systems.Landau(B=B, k=1.0)
        return mechanics.guler_system(system.lagrangian, *system.initial_state())

    assert key(guler(2.0)) == key(guler(2.0)) != key(guler(3.0))
    a = jnp.arange(3.0)
    assert key(a) == key(a + 1.0)  # an argument: by shape
    assert key(functools.partial(np.add, a)) != key(
        functools.partial(np.add, a + 1.0)
    )  # a constant: by value


def test_a_kept_program_gives_what_the_trace_gives_for_each_closed_over_value(monkeypatch):
    """Oracle: `integrate_guler` with the program cache off (traced afresh). The suite
    runs with the compilation cache on, so each call below goes through `_programs`."""
    from jaxsnake import mechanics
    from jaxsnake.simulation import integrate_guler

    def run(B):
        system = js.systems.Landau(B=B, k=1.0)
        q, qdot = system.initial_state()
        g = mechanics.guler_system(system.lagrangian, q, qdot)
        return np.asarray(integrate_guler(g, q, t1=0.5, ts=jnp.linspace(0.0, 0.5, 3), times=system.times).q)

    kept = [run(B) for B in (2.0, 3.0)]
    monkeypatch.setenv(_programs.ENV_VAR, "off")
    traced = [run(B) for B in (2.0, 3.0)]
    assert np.abs(kept[0] - kept[1]).max() > 1e-3  # B changes the motion
    for a, b in zip(kept, traced, strict=True):
        np.testing.assert_array_equal(a, b)


def test_tree_structures_enter_the_key_with_their_static_values():
    import jax

    board = js.Snakeboard(js.SnakeboardParams.realistic())
    structure = jax.tree.structure
    assert key(structure(js.drive_gait())) == key(structure(js.rotate_gait()))  # same tree
    assert key(structure(js.drive_gait())) != key(structure(board))
    options = dict(t1=1.0, rtol=1e-8, atol=1e-8)
    assert key(structure(SimulationOptions(**options))) != key(
        structure(SimulationOptions(**options, max_steps=10))  # a static field
    )


def test_a_solve_with_host_callbacks_goes_the_ordinary_way():
    """Oracle: the same solve without a progress meter (the meter's host callbacks do not
    change the integration). A program with host callbacks cannot be exported: the call is
    traced as without a cache, and the refusal is remembered."""
    import diffrax

    state = jnp.array([0.1, 0.2, 0.0]), jnp.array([0.3, -0.2, 0.0])
    options = dict(t1=0.5, ts=jnp.linspace(0.0, 0.5, 3), rtol=1e-8, atol=1e-8)
    plain = js.simulate(js.Heisenberg(), *state, **options)
    refused = set(_programs._refused)
    metered = js.simulate(js.Heisenberg(), *state, progress_meter=diffrax.TextProgressMeter(), **options)
    np.testing.assert_allclose(metered.q, plain.q, rtol=0, atol=1e-12)
    assert len(_programs._refused - refused) == 1 or _programs.program_directory() is None


def test_a_kept_program_compiles_once_for_committed_and_uncommitted_arguments():
    """Oracle: JAX's compile events, and the first call's outputs bit for bit. jit keys its
    compilations on whether each argument is committed to a device; an optimiser's later
    rounds pass the committed outputs of earlier ones, and its round was compiled three
    times. A kept program places every argument on the default device: one compilation."""
    import jax
    from jax import monitoring

    if _programs.program_directory() is None:
        pytest.skip("the program cache is off (JAXSNAKE_CACHE_DIR=off)")
    compiles = []

    def listen(event, _, **kw):
        name = kw.get("fun_name", "")
        if event.endswith("backend_compile_duration") and "solve_initial_value_problem" in name:
            compiles.append(name)

    monitoring.register_event_duration_secs_listener(listen)
    q0, qdot0 = jnp.array([0.1, 0.2, 0.0]), jnp.array([0.3, -0.2, 0.0])
    options = dict(t1=0.7, ts=jnp.linspace(0.0, 0.7, 7), rtol=1e-8, atol=1e-8)  # shapes of this test only
    put = functools.partial(jax.device_put, device=jax.devices()[0])
    try:
        runs = [
            js.simulate(js.Heisenberg(), q0, qdot0, **options),  # uncommitted
            js.simulate(js.Heisenberg(), put(q0), put(qdot0), **options),
            js.simulate(js.Heisenberg(), jax.jit(lambda q: q + 0.0)(q0), qdot0, **options),
        ]
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert len(compiles) == 1, compiles
    for run in runs[1:]:
        np.testing.assert_array_equal(run.q, runs[0].q)
