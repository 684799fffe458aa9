"""`LoopTime`: a single run integrated in unit time s = (t − t₀)/(t₁ − t₀) ∈ [0, 1].

Oracles: the same run integrated in t itself (a controller wrapped in diffrax's
`ClipStepSizeController`, whose times `LoopTime` does not map, keeps a run in t): the same
accepted steps, the same states to round-off, the same stop time; the closed-form stop
of the thesis board at φ = π/3; the end at t₁ exactly; and
d q(t₁)/dt₁ = q̇(t₁). The compiled solve holds none of diffrax's chained `prevbefore`s
of t₁, which the run in t holds (1,504 instructions on the thesis board).
"""

import re

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxsnake as js

TOL = 1e-10
PARAMS = js.SnakeboardParams.thesis()
TS = jnp.linspace(0.0, 3.0, 7)


def _problem(controller=None, phi=0.2, phidot=None, t1=3.0, tol=TOL):
    extra = {} if phidot is None else dict(phidot=phidot, c1=0.0, c2=0.0, c4=0.0, c6=0.0, c7=0.0)
    q0, qdot0, _ = js.initial_state_from_momenta(PARAMS, phi=phi, **extra)
    if controller is None:
        tol = jnp.asarray(tol)  # an array: every tolerance shares one compiled solve
        options = js.SimulationOptions(t1=t1, ts=TS * (t1 / 3.0), rtol=tol, atol=tol)
    else:
        options = js.SimulationOptions(t1=t1, ts=TS * (t1 / 3.0), stepsize_controller=controller)
    return js.simulation.make_problem(PARAMS, q0, qdot0, options=options)


def _in_t():
    """The default controller, kept in t by the wrapper (no step or jump times)."""
    tol = jnp.asarray(TOL)
    return diffrax.ClipStepSizeController(js.PredictiveController(rtol=tol, atol=tol))


def _nextafter_instructions(compiled) -> int:
    """Instructions of the optimised program (an `eqx` compiled function) that come
    from `nextafter` (diffrax's `prevbefore` chain of t₁)."""
    lines = compiled.compiled.as_text().splitlines()
    return sum(
        1 for line in lines if re.match(r"^\s+\S+ = ", line) and re.search(r'op_name="[^"]*nextafter"', line)
    )


def test_unit_time_takes_the_steps_of_the_run_in_t_without_the_chain_of_t1():
    """Oracle: the run in t. Over 3 s of the thesis board: the same accepted steps, q to
    1e-12, and both end at t₁ = 3 exactly; at φ(0) = 0.9, φ̇ = 0.5 both stop at
    the same time, that of φ = π/3, (π/3 − 0.9)/0.5, to 1e-6 (the stop lies just short of
    the singular set). The unit-time program has no `nextafter` instruction; the one in t
    has the chain (at least 100)."""
    compiled = {}
    for name, controller in (("unit", None), ("t", _in_t())):
        compiled[name] = eqx.filter_jit(js.simulation.integrate).lower(_problem(controller)).compile()
    assert _nextafter_instructions(compiled["unit"]) == 0
    assert _nextafter_instructions(compiled["t"]) >= 100

    def run(name, **kw):  # the compiled programs, on problems of the same structure
        return compiled[name](_problem(_in_t() if name == "t" else None, **kw))

    unit, in_t = run("unit"), run("t")
    assert int(unit.num_steps) == int(in_t.num_steps) > 50
    np.testing.assert_allclose(np.asarray(unit.q), np.asarray(in_t.q), rtol=0, atol=1e-12)
    assert float(unit.t_stop) == float(in_t.t_stop) == 3.0  # t₁ exactly

    unit, in_t = run("unit", phi=0.9, phidot=0.5, t1=1.0), run("t", phi=0.9, phidot=0.5, t1=1.0)
    assert unit.status_name == in_t.status_name == "singular_mass_matrix"
    np.testing.assert_allclose(float(unit.t_stop), float(in_t.t_stop), rtol=0, atol=1e-12)
    np.testing.assert_allclose(float(unit.t_stop), (np.pi / 3 - 0.9) / 0.5, atol=1e-6)


SLEIGH = js.ChaplyginSleigh(m=2.0, I=0.3, a=0.4)
SLEIGH_Q0, SLEIGH_QDOT0 = jnp.zeros(3), jnp.array([0.5, 0.4, 1.0])  # ẏ = a θ̇: the edge at rest


def _sleigh(t1, controller):
    options = js.SimulationOptions(
        t1=t1, ts=jnp.linspace(0.0, t1, 3), model="nonholonomic", stepsize_controller=controller, dt0=0.01
    )
    return js.simulation.make_problem(SLEIGH, SLEIGH_Q0, SLEIGH_QDOT0, options=options)


def test_step_bounds_are_times():
    """`PIDController(dtmax=0.05)` over 2 s, loose tolerances: in unit time its bound is
    mapped, so it takes the steps of the same controller kept in t (the same count, at
    least 2 / 0.05 = 40), and the states agree to 1e-12."""
    pid = diffrax.PIDController(rtol=1e-4, atol=1e-4, dtmax=0.05)
    unit = js.simulation.integrate(_sleigh(2.0, pid))
    in_t = js.simulation.integrate(_sleigh(2.0, diffrax.ClipStepSizeController(pid)))
    assert int(unit.num_steps) == int(in_t.num_steps) >= 40
    np.testing.assert_allclose(np.asarray(unit.q), np.asarray(in_t.q), rtol=0, atol=1e-12)


@eqx.filter_jit
def _with_respect_to_t1(problem):
    """(d t_stop/dt₁, d q_final/dt₁) by reverse mode through the unit time's map, and
    (q̇_final, status) of the run: one compilation for both tests below (the same
    problem structure)."""

    def end(t1):
        trajectory = js.simulation.integrate(eqx.tree_at(lambda p: p.options.t1, problem, t1))
        return (trajectory.t_stop, trajectory.q_final), (trajectory.qdot_final, trajectory.status)

    return jax.jacrev(end, has_aux=True)(jnp.asarray(problem.options.t1, float))


def test_the_end_state_moves_with_t1_at_its_velocity():
    """A run that reaches t₁ (the thesis board over 1 s, rtol = atol = 1e-12):
    d q(t₁)/dt₁ = q̇(t₁) (the definition of q̇) to 1e-9, and d t_stop/dt₁ = 1 (it ends at
    t₁ exactly)."""
    (dt_stop, dq_final), (velocity, status) = _with_respect_to_t1(_problem(phi=0.2, t1=1.0, tol=1e-12))
    assert js.STATUS_NAMES[int(status)] == "success"
    np.testing.assert_allclose(float(dt_stop), 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.asarray(dq_final), np.asarray(velocity), rtol=0, atol=1e-9)


def test_the_hamilton_jacobi_solve_takes_the_steps_of_the_solve_in_t():
    """`integrate_guler`'s solve in unit time (Landau, rtol = atol = 1e-6 over 2 s). Oracle:
    the same solve kept in t (its `PIDController` wrapped, as above), with the same first
    step: the same accepted steps, the states to 1e-12, the outputs at the given times
    exactly. The unit-time program has no `nextafter` instruction; the one in t has the chain."""
    from jaxsnake.simulation import _hamilton_jacobi as hj

    system = js.systems.Landau(B=2.0, k=1.0)
    q, qdot = system.initial_state()
    g = js.mechanics.guler_system(system.lagrangian, q, qdot)
    y0 = jnp.concatenate([q, g.reference[g.n :], jnp.zeros(1)])
    ts = jnp.linspace(0.0, 2.0, 5)
    pid = diffrax.PIDController(rtol=1e-6, atol=1e-6)  # loose: a first step not mapped shows
    runs, counts = {}, {}
    for name, controller in (("unit", pid), ("t", diffrax.ClipStepSizeController(pid))):
        args = (hj._Field(g, system.times), y0, jnp.asarray(0.0), jnp.asarray(2.0), ts)
        args += (diffrax.Tsit5(), controller, 4096, "off")
        compiled = hj._solve.lower(*args).compile()
        counts[name], runs[name] = _nextafter_instructions(compiled), compiled(*args)
    assert counts["unit"] == 0
    assert counts["t"] >= 100
    (saved, ys, *_, steps), (saved_t, ys_t, *_, steps_t) = runs["unit"], runs["t"]
    assert int(steps) == int(steps_t) >= 5
    np.testing.assert_allclose(np.asarray(ys), np.asarray(ys_t), rtol=0, atol=1e-12)
    for times in (saved, saved_t):
        np.testing.assert_array_equal(np.asarray(times), np.asarray(ts))


def test_a_run_that_stopped_does_not_move_with_t1():
    """Oracle: a run that stops at the singular set (φ(0) = 0.9, φ̇ = 0.5: at
    (π/3 − 0.9)/0.5 s, before t₁ = 1 s) stops there whatever t₁, so d t_stop/dt₁ = 0 and
    d q(t_stop)/dt₁ = 0 (to 1e-9, by reverse mode). The saves never made are inf; their
    map back to t must not give a NaN derivative (0 · inf)."""
    problem = _problem(phi=0.9, phidot=0.5, t1=1.0, tol=1e-12)
    (dt_stop, dq_final), (_, status) = _with_respect_to_t1(problem)
    assert js.STATUS_NAMES[int(status)] == "singular_mass_matrix"
    np.testing.assert_allclose(float(dt_stop), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.asarray(dq_final), 0.0, atol=1e-9)
