"""`simulate` integrates first without locating the singularity event's stop, and again,
with it located, only where the run stopped (`simulation._simulate.defers_the_stop`).

Oracles: the located program itself (`locate=True`, what `simulate` ran before), bit for
bit, on a run that does not stop and on one that does; the closed-form stop of the thesis
board at φ = π/3; and which programs each call runs.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake.simulation import _simulate
from jaxsnake.simulation._events import singularity_event
from jaxsnake.simulation._options import checks_key

PARAMS = js.SnakeboardParams.thesis()
OPTIONS = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 5), rtol=1e-10, atol=1e-10)
FREE = dict(c1=0.0, c2=0.0, c4=0.0, c6=0.0, c7=0.0)  # φ = φ₀ + φ̇₀ t exactly
SOLVE = _simulate.cached_solve_initial_value_problem  # the solve simulate calls


def _state(stops: bool):
    if stops:  # φ(0) = 0.9, φ̇ = 0.5: det a = 0 at φ = 60°, at (π/3 − 0.9)/0.5 s < 1 s
        q0, qdot0, _ = js.initial_state_from_momenta(PARAMS, phi=0.9, phidot=0.5, **FREE)
    else:
        q0, qdot0, _ = js.initial_state_from_momenta(PARAMS, phi=0.2)
    return q0, qdot0


@pytest.fixture
def calls(monkeypatch):
    """The `locate` argument of each solve `simulate` runs."""
    seen = []

    def spy(*args):
        seen.append(args[-1])
        return SOLVE(*args)

    monkeypatch.setattr(_simulate, "cached_solve_initial_value_problem", spy)
    return seen


def _located(q0, qdot0):
    """The run with its stop located from the start: the program `simulate` ran before."""
    options = js.SimulationOptions(**OPTIONS)
    system = js.Snakeboard(PARAMS)
    key = checks_key(options.times_checked)
    trajectory, _ = SOLVE(system, None, q0, qdot0, None, options, key, True)
    return trajectory


def _assert_bitwise_equal(a, b):
    for name in ("ts", "q", "qdot", "p", "multipliers", "t_stop", "q_final", "status", "num_steps"):
        x, y = np.asarray(getattr(a, name)), np.asarray(getattr(b, name))
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name


@pytest.mark.parametrize("stops", [False, True])
def test_the_stop_is_located_only_where_the_run_stopped(stops, calls):
    """A run that does not stop is the unlocated program's alone; one that stops is run
    again with its stop located. Oracle: the located program, bit for bit, and for the
    stop the closed form t* = (π/3 − 0.9)/0.5 to 1e-6 with status singular_mass_matrix."""
    q0, qdot0 = _state(stops)
    trajectory = js.simulate(PARAMS, q0, qdot0, **OPTIONS)
    assert calls == ([False, True] if stops else [False])
    _assert_bitwise_equal(trajectory, _located(q0, qdot0))
    if stops:
        assert trajectory.status_name == "singular_mass_matrix"
        np.testing.assert_allclose(float(trajectory.t_stop), (np.pi / 3 - 0.9) / 0.5, atol=1e-6)
    else:
        assert trajectory.status_name == "success" and float(trajectory.t_stop) == 1.0


def test_the_unlocated_event_has_no_root_find_and_what_cannot_wait_is_located():
    """The unlocated event is diffrax's event without a root finder (it ends at the end of
    the step in which the condition changed sign). The stop is located from the start
    where the status cannot be read before returning (an argument is a tracer: a
    caller's `jit`, `vmap` or `grad`), where a progress meter would show the run twice,
    and where there is no event."""
    signs = jnp.ones(2)
    assert singularity_event(7, signs, locate=False).root_finder is None
    assert singularity_event(7, signs).root_finder is not None
    q0, qdot0 = _state(False)
    system = js.Snakeboard(PARAMS)
    options = js.SimulationOptions(**OPTIONS)
    assert _simulate.defers_the_stop(options, system, None, q0, qdot0, None)
    seen = []

    def traced(q):
        seen.append(_simulate.defers_the_stop(options, system, None, q, qdot0, None))
        return q

    jax.make_jaxpr(traced)(q0)
    assert seen == [False]
    meter = js.SimulationOptions(**OPTIONS, progress_meter=diffrax.TextProgressMeter())
    assert not _simulate.defers_the_stop(meter, system, None, q0, qdot0, None)
    no_event = js.SimulationOptions(**OPTIONS, stop_at_singularity=False)
    assert not _simulate.defers_the_stop(no_event, system, None, q0, qdot0, None)


def test_inside_a_callers_trace_of_concrete_arguments_the_stop_is_located():
    """A caller's `jit` around a `simulate` of arrays it closes over: the state is
    concrete, the run is traced (its options are made inside the trace), so its status
    cannot be read before returning; the stop is located all the same. Oracle: the
    closed-form stop (π/3 − 0.9)/0.5 to 1e-6 (an unlocated run would end at the end of a
    step, a whole step past it)."""
    q0, qdot0 = _state(True)
    t_stop = jax.jit(lambda: js.simulate(PARAMS, q0, qdot0, **OPTIONS).t_stop)()
    np.testing.assert_allclose(float(t_stop), (np.pi / 3 - 0.9) / 0.5, atol=1e-6)
