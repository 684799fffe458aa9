"""`LoopedRungeKutta`: an explicit Runge–Kutta method with its stages in a loop and each
stage input unrolled over the nonzero coefficients of its tableau.

Oracles: diffrax's own solver of the same tableau (one step: the solution, the error
estimate and the dense output to round-off; whole solves: the same accepted steps),
`UnrolledRungeKutta` (the same stages, computed another way), and `simulate` against
`simulate_batch` element by element to 1e-12.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js

METHODS = [diffrax.Dopri8(), diffrax.Tsit5(), diffrax.Dopri5(), diffrax.Bosh3(), diffrax.Heun()]


def _pendulum(t, y, args):
    """A PyTree state: a forced pendulum, θ̈ = −ω² sin θ + cos t."""
    return {"theta": y["omega"], "omega": -args * jnp.sin(y["theta"]) + jnp.cos(t)}


@pytest.mark.parametrize("method", METHODS, ids=lambda m: type(m).__name__)
def test_one_step_equals_diffrax_and_the_unrolled_stages(method):
    """Oracle: diffrax's `method` and `UnrolledRungeKutta(method)` on one step of a PyTree
    ODE (FSAL and non-FSAL tableaus): y1, the error estimate and the dense output at two
    interior times agree to 1e-15, and the carried first stage equals f(t1, y1)."""
    term = diffrax.ODETerm(_pendulum)
    y0 = {"theta": jnp.asarray(0.7), "omega": jnp.asarray(-0.4)}
    t0, t1, args = 0.2, 0.45, 2.5
    results = {}
    for name, solver in (("diffrax", method), ("looped", js.LoopedRungeKutta(method)),
                         ("unrolled", js.UnrolledRungeKutta(method))):  # fmt: skip
        state = solver.init(term, t0, t1, y0, args)

        def step(y0, state, solver=solver):
            y1, err, dense, new_state, result = solver.step(term, t0, t1, y0, args, state, False)
            interp = solver.interpolation_cls(t0=t0, t1=t1, **dense)
            return y1, err, [interp.evaluate(t0 + f * (t1 - t0)) for f in (0.3, 0.8)], new_state, result

        results[name] = jax.jit(step)(y0, state)
    y1, err, dense, state, result = results["looped"]
    assert result == diffrax.RESULTS.successful
    for other in ("diffrax", "unrolled"):
        want = results[other]
        pairs = zip(jax.tree.leaves((y1, err, dense)), jax.tree.leaves(want[:3]), strict=True)
        for got_leaf, want_leaf in pairs:
            np.testing.assert_allclose(np.asarray(got_leaf), np.asarray(want_leaf), rtol=1e-15, atol=1e-15)
    if method.tableau.fsal:
        f1 = _pendulum(t1, y1, args)
        for got_leaf, want_leaf in zip(jax.tree.leaves(state), jax.tree.leaves(f1), strict=True):
            np.testing.assert_allclose(float(got_leaf), float(want_leaf), rtol=1e-15, atol=1e-15)


def test_the_gradient_of_a_step_equals_the_unrolled_stages():
    """Oracle: reverse mode through `UnrolledRungeKutta(Dopri8)`'s step (the same stages in
    straight-line code), to 1e-12, of a scalar of y1 and the error estimate with respect to
    y0 and the parameter; and central finite differences of the same scalar (1e-7)."""
    term = diffrax.ODETerm(_pendulum)
    method = diffrax.Dopri8()

    def value(solver, y0, args):
        f0 = _pendulum(0.2, y0, args)
        y1, err, _, _, _ = solver.step(term, 0.2, 0.45, y0, args, f0, False)
        return jnp.sin(y1["theta"]) * y1["omega"] + 1e3 * err["omega"]

    y0 = {"theta": jnp.asarray(0.7), "omega": jnp.asarray(-0.4)}
    grads = [
        jax.jit(jax.grad(lambda y, a, s=s: value(s, y, a), argnums=(0, 1)))(y0, 2.5)
        for s in (js.LoopedRungeKutta(method), js.UnrolledRungeKutta(method))
    ]
    for g, w in zip(jax.tree.leaves(grads[0]), jax.tree.leaves(grads[1]), strict=True):
        np.testing.assert_allclose(float(g), float(w), rtol=1e-12, atol=1e-15)
    h = 1e-5
    looped = js.LoopedRungeKutta(method)
    fd = (value(looped, y0, 2.5 + h) - value(looped, y0, 2.5 - h)) / (2 * h)
    np.testing.assert_allclose(float(grads[0][1]), float(fd), rtol=1e-7)


def test_a_solve_takes_diffrax_s_steps_and_the_batch_equals_simulate():
    """Oracles, on three thesis boards with the scalar right-hand side (as the batch
    benchmark runs them): `simulate` with diffrax's Dopri8 against
    `LoopedRungeKutta(Dopri8)` (the same accepted steps, outputs to 1e-10); and
    `simulate_batch` with `LoopedRungeKutta(Tsit5)` against `simulate` with the same
    settings, element by element to 1e-12. (With Dopri8's four or five steps over t ∈ [0, 1]
    the batch and `simulate` part by up to 5e-11 with diffrax's own Dopri8 too: the step
    sizes carry the round-off of the error estimate times 1/tol.)"""
    params = js.SnakeboardParams.thesis()
    states = jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2])
    q0, qdot0 = states(jnp.array([0.2, -0.3, 0.35]), jnp.array([0.0, 0.15, -0.2]))
    kw = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 5), rtol=1e-8, atol=1e-8)
    kw |= dict(linear_solver="schur", scalarize=True)
    looped = dict(kw, solver=js.LoopedRungeKutta(diffrax.Dopri8()))
    tsit5 = dict(kw, solver=js.LoopedRungeKutta(diffrax.Tsit5()))
    batch = js.simulate_batch(params, q0, qdot0, lanes=1, progress=False, **tsit5)
    for i in range(3):
        single = js.simulate(params, q0[i], qdot0[i], **looped)
        stock = js.simulate(params, q0[i], qdot0[i], **dict(kw, solver=diffrax.Dopri8()))
        assert int(single.status) == int(stock.status) == 0
        assert int(single.num_steps) == int(stock.num_steps)
        np.testing.assert_allclose(np.asarray(single.q), np.asarray(stock.q), rtol=0, atol=1e-10)
        single = js.simulate(params, q0[i], qdot0[i], **tsit5)
        assert int(batch.status[i]) == 0 and int(batch.num_steps[i]) == int(single.num_steps)
        np.testing.assert_allclose(np.asarray(batch.q[i]), np.asarray(single.q), rtol=0, atol=1e-12)
        np.testing.assert_allclose(np.asarray(batch.qdot[i]), np.asarray(single.qdot), rtol=0, atol=1e-12)


def test_an_implicit_method_is_refused():
    """Oracle: the documented ValueError, naming the class."""
    with pytest.raises(ValueError, match="LoopedRungeKutta needs an explicit Runge–Kutta method"):
        js.LoopedRungeKutta(diffrax.Kvaerno5())


def test_the_first_solver_state_given_outside_the_loop_is_diffrax_s_own():
    """Oracle: diffrax's `solver.init` on the loop's own vector field. The first state
    that `simulate` gives `diffeqsolve` for the elementwise solves (f(t0, y0) of an FSAL
    tableau, evaluated by LAPACK: `Dynamics.solved_by_lapack`) equals the state of the
    loop's elementwise right-hand side to 1e-12 and f(t0, y0) itself; where the adjoint
    does not differentiate a given state (`BacksolveAdjoint`), or no first step is known,
    none is given."""
    from jaxsnake.simulation import Dynamics, initial_solver_state

    params = js.SnakeboardParams.thesis()
    q0, qdot0, _ = js.initial_state_from_momenta(params, phi=0.3)
    y0 = jnp.concatenate([q0, qdot0])
    args = (js.Snakeboard(params), None, 0.0)
    pivoted = Dynamics("extended", "lagrangian", linear_solver="pivoted")
    once = pivoted.solved_by_lapack()
    assert once.linear_solver == "lu" and pivoted.solved_by_lapack() == once
    solver, adjoint = js.LoopedRungeKutta(diffrax.Tsit5()), diffrax.RecursiveCheckpointAdjoint()
    given = initial_solver_state(once, solver, adjoint, 0.0, 1.0, y0, args, 0.01)
    own = solver.init(diffrax.ODETerm(pivoted), 0.0, 0.01, y0, args)
    np.testing.assert_allclose(given, own, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(given, pivoted(0.0, y0, args), rtol=1e-12, atol=1e-12)
    assert initial_solver_state(once, solver, diffrax.BacksolveAdjoint(), 0.0, 1.0, y0, args, 0.01) is None
    assert initial_solver_state(once, solver, adjoint, 0.0, 1.0, y0, args, None) is None
