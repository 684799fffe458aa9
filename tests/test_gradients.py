"""Gradients through trajectories (reverse and forward mode) against central finite differences.

Oracle throughout: central differences (f(x + h e) − f(x − h e)) / 2h of the same scalar
loss, evaluated by forward simulation at tight tolerances (rtol = atol = 1e-12, so the
difference quotient's noise ~1e-12/h stays far below the 1e-5 tolerance).
"""

import dataclasses

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxsnake as js
from jaxsnake import UnrolledRungeKutta
from jaxsnake.optimize import (
    Displacement,
    EarlyStopPenalty,
    GaitProblem,
    NetRotation,
    ShapeEffort,
    TargetPose,
    TorqueEffort,
)

TOL = 1e-12
H = 1e-4
NUM_OUTPUTS = 17


def _objective(torques: bool):
    effort = TorqueEffort() if torques else ShapeEffort()
    return (
        -Displacement((1.0, 0.3))
        + 0.7 * NetRotation()
        + TargetPose([0.1, -0.1, 0.2], weights=[1.0, 2.0, 0.5])
        + 0.05 * effort
        + EarlyStopPenalty()
    )


def _loss(problem, objective, x):
    gait, params, q0, qdot0 = x
    traj = problem.simulate(gait, system=js.Snakeboard(params), q0=q0, qdot0=qdot0)
    return objective(traj), traj


@eqx.filter_jit
def _evaluate(problem, objective, x):
    """((loss, trajectory), gradient): one compilation per case serves every check."""
    return jax.value_and_grad(lambda x_: _loss(problem, objective, x_), has_aux=True)(x)


def _value(problem, objective):
    return lambda x: _evaluate(problem, objective, x)[0][0]


def central_differences(f, x, h=H):
    """∂f/∂x by central differences on the flattened PyTree x (relative step h·max(1, |xᵢ|))."""
    flat, unravel = ravel_pytree(x)
    grad = np.zeros(flat.shape[0])
    for i in range(flat.shape[0]):
        step = h * max(1.0, abs(float(flat[i])))
        e = jnp.zeros_like(flat).at[i].set(step)
        grad[i] = (float(f(unravel(flat + e))) - float(f(unravel(flat - e)))) / (2 * step)
    return grad


def _assert_close(ad, fd, tol=1e-5):
    ad, fd = np.asarray(ad), np.asarray(fd)
    err = np.linalg.norm(ad - fd) / np.linalg.norm(fd)
    assert err <= tol, f"relative error {err:.3g}\nAD {ad}\nFD {fd}"
    # elementwise, relative to the gradient's size
    np.testing.assert_allclose(ad, fd, rtol=tol, atol=tol * np.linalg.norm(fd))


def _nonholonomic_shape_case():
    params = js.SnakeboardParams.gait_study()
    problem = GaitProblem(
        params, jnp.zeros(5), jnp.zeros(5), t1=2.0, ts=jnp.linspace(0, 2.0, NUM_OUTPUTS), rtol=TOL, atol=TOL
    )
    gait = js.SinusoidalGait([1.2, 0.6], [1.1, 0.9], [0.2, 0.7])
    q0 = jnp.array([0.3, -0.2, 0.4, 0.0, 0.0])
    return problem, gait, params, q0, jnp.zeros(5)


def _nonholonomic_torque_case(t1=1.5):
    params = js.SnakeboardParams.gait_study()
    ts = jnp.linspace(0, t1, NUM_OUTPUTS)
    q0 = jnp.array([0.1, 0.2, 0.3, 0.1, 0.2])
    # max_steps bounds the checkpointed adjoint's memory; 1.5 s needs far fewer steps.
    problem = GaitProblem(
        params, q0, jnp.zeros(5), t1=t1, ts=ts, control="torque", rtol=TOL, atol=TOL, max_steps=256
    )
    gait = js.SinusoidalGait([0.4, 0.1], [2.0, 1.5], [0.3, 0.6])
    return problem, gait, params, q0, jnp.zeros(5)


def _extended_torque_case():
    params = js.SnakeboardParams.thesis()
    q0, qdot0, _ = js.initial_state_from_momenta(params)
    problem = GaitProblem(
        params,
        q0,
        qdot0,
        t1=1.0,
        ts=jnp.linspace(0, 1.0, NUM_OUTPUTS),
        model="extended",
        control="torque",
        rtol=TOL,
        atol=TOL,
    )
    gait = js.SinusoidalGait([0.5, 0.2], [1.3, 0.8], [0.1, 0.4])
    return problem, gait, params, q0, qdot0


def _nonholonomic_shape_schur_case():
    """The shape case with the Schur solve, whose reverse mode is the adjoint rule of the
    Lagrange–d'Alembert solve (`Dynamics.reverse_rule`), not autodiff of its arithmetic."""
    problem, *rest = _nonholonomic_shape_case()
    return (dataclasses.replace(problem, linear_solver="schur"), *rest)


def _nonholonomic_shape_lu_case():
    """The shape case with LAPACK's LU (`simulate`'s default), differentiated by autodiff
    through LAPACK's solve. (`GaitProblem`'s default, the elementwise pivoted LU of the
    plain shape case, is differentiated by the adjoint rule, which transposes its own
    factors.)"""
    problem, *rest = _nonholonomic_shape_case()
    return (dataclasses.replace(problem, linear_solver="lu"), *rest)


CASES = {
    "nonholonomic-shape": (_nonholonomic_shape_case, False),
    "nonholonomic-shape-schur": (_nonholonomic_shape_schur_case, False),
    "nonholonomic-shape-lu": (_nonholonomic_shape_lu_case, False),
    "nonholonomic-torque": (_nonholonomic_torque_case, True),
    "extended-torque": (_extended_torque_case, True),
}


@pytest.mark.parametrize("name", list(CASES))
def test_reverse_mode_matches_finite_differences(name):
    """Reverse-mode gradient (checkpointed adjoint) of a composite objective with respect to
    the gait parameters, the physical parameters (SnakeboardParams leaves) and the initial
    state, all at once. Oracle: central finite differences, relative error ≤ 1e-5."""
    make, torques = CASES[name]
    problem, gait, params, q0, qdot0 = make()
    objective = _objective(torques)
    x = (gait, params, q0, qdot0)
    (value, traj), grad = _evaluate(problem, objective, x)
    assert np.isfinite(float(value)) and traj.status_name == "success"
    fd = central_differences(_value(problem, objective), x)
    ad, _ = ravel_pytree(grad)
    # The loss is invariant under none of these: every block must carry signal.
    assert np.linalg.norm(fd) > 1e-2
    _assert_close(ad, fd)


@pytest.mark.parametrize("linear_solver", ["lu", "schur"])
def test_forward_mode_matches_finite_differences(linear_solver):
    """Forward mode (`jax.jacfwd` through `diffrax.ForwardMode`), the cheaper route for few
    parameters, on the gait's six parameters of the nonholonomic shape case, with either
    saddle-point solve (`GaitProblem(linear_solver=)`; "schur" leaves no LAPACK call in the
    loop), and again at a gait whose trajectory stops at a singular configuration.
    Oracle: central finite differences, relative error ≤ 1e-5."""
    problem, gait, _, _, _ = _nonholonomic_shape_case()
    forward = GaitProblem(
        problem.system,
        problem.q0,
        problem.qdot0,
        t1=problem.t1,
        ts=problem.ts,
        rtol=TOL,
        atol=TOL,
        mode="forward",
        linear_solver=linear_solver,
    )
    assert forward.linear_solver == linear_solver
    objective = _objective(False)
    flat, unravel = ravel_pytree(gait)

    @jax.jit
    def loss(v):
        return objective(forward.simulate(unravel(v)))

    jacobian = jax.jit(jax.jacfwd(loss))
    fd = central_differences(lambda g: loss(ravel_pytree(g)[0]), gait)
    _assert_close(jacobian(flat), fd)
    # The same compiled programs where the trajectory stops at the rank loss φ = π/2: the
    # stop time's derivative (forward mode through `with_stop_time_derivative`) is in both.
    stopping = js.SinusoidalGait([1.2, 2.0], [1.1, 0.9], [0.2, 0.7])
    assert forward.simulate(stopping).status_name == "constraint_rank_loss"
    fd = central_differences(lambda g: loss(ravel_pytree(g)[0]), stopping)
    _assert_close(jacobian(ravel_pytree(stopping)[0]), fd)


def test_singular_stop_gives_finite_masked_loss_and_gradient():
    """A prescribed wheel angle φ = 2 sin(0.9 t + 0.7) crosses the rank-loss set φ = π/2, so
    the trajectory stops early (status constraint_rank_loss) with NaN rows. The loss reads
    only q_final, valid rows and t_stop: finite, with finite gradients. Oracles: the stop
    time against the closed-form crossing (2 sin(0.9 t + 0.7) = π/2 ⇒ t = (asin(π/4) − 0.7)/0.9;
    the stop comes up to ~1e-4 s early, where the doubly vanishing det K meets its margin),
    the early-stop penalty (t1 − t_stop)/t1 against it, and the gradient with respect to the
    gait, which carries the stop time's derivative (dt*/dδ_φ = −1/ω_φ through the penalty),
    against central finite differences (relative error ≤ 1e-5). (With respect to the initial
    velocities the two differ by 2% here: at φ → π/2 the board's ẋ, ẏ grow like 1/cos φ, and
    with the step sizes held fixed in the reverse pass, as adaptive solvers do, the state's
    sensitivity near the stop is not resolved to that precision; with constant steps the two
    agree to 1e-8, README.)"""
    problem, _, params, q0, qdot0 = _nonholonomic_shape_case()
    gait = js.SinusoidalGait([1.2, 2.0], [1.1, 0.9], [0.2, 0.7])
    objective = _objective(False)
    x = (gait, params, q0, qdot0)
    (value, traj), grad = _evaluate(problem, objective, x)
    assert traj.status_name == "constraint_rank_loss"
    assert np.isnan(np.asarray(traj.q)).any()
    t_cross = (np.arcsin(np.pi / 4) - 0.7) / 0.9
    assert 0.0 <= t_cross - float(traj.t_stop) < 1e-4
    flat, _ = ravel_pytree(grad)
    assert np.isfinite(float(value)) and np.all(np.isfinite(np.asarray(flat)))
    np.testing.assert_allclose(float(EarlyStopPenalty()(traj)), (2.0 - t_cross) / 2.0, atol=1e-4)
    value_of_gait = _value(problem, objective)
    fd = central_differences(lambda g: value_of_gait((g, params, q0, qdot0)), gait)
    _assert_close(ravel_pytree(grad[0])[0], fd)


def test_stop_time_derivative_in_the_hamiltonian_formulation_is_the_closed_form():
    """Oracle: the thesis board (2.25) with all c's = 0 and θ̇₀ = 0 keeps φ = φ₀ + φ̇₀ t
    exactly and stops where det a = 0, at φ = 60° (2.27): t* = (π/3 − φ₀)/φ̇₀, so
    dt*/dφ₀ = −1/φ̇₀, dt*/dφ̇₀ = −t*/φ̇₀, and φ(t*) = π/3 moves with neither (its
    derivatives 0). Reverse mode through the Hamiltonian formulation, whose state is (q, p):
    the stop time's derivative carries the momenta's velocity ṗ (`with_stop_time_derivative`).
    Tolerance 1e-6 (the stop lies at the det margin, just short of 60°: dt*/dφ̇₀ is 9e-8
    from the closed form here)."""
    params = js.SnakeboardParams.thesis()
    zero = dict(c1=0.0, c2=0.0, c4=0.0, c6=0.0, c7=0.0)
    ts = jnp.linspace(0.0, 1.0, 11)

    def stop(x):
        q0, _, p0 = js.initial_state_from_momenta(params, phi=x[0], phidot=x[1], **zero)
        traj = js.simulate(params, q0, p0=p0, t1=1.0, ts=ts, formulation="hamiltonian", rtol=TOL, atol=TOL)
        return jnp.stack([traj.t_stop, traj.q_final[4]]), traj.status

    x = jnp.array([0.9, 0.5])
    jacobian, status = jax.jit(jax.jacrev(stop, has_aux=True))(x)
    assert int(status) == js.STATUS_NAMES.index("singular_mass_matrix")
    t_star = (np.pi / 3 - 0.9) / 0.5
    np.testing.assert_allclose(jacobian, [[-1 / 0.5, -t_star / 0.5], [0.0, 0.0]], atol=1e-6)


def test_step_limit_gives_finite_masked_loss_and_gradient():
    """Over t1 = 40 s, small torques at 5 rad/s, the torque case runs out of its 256 steps
    (status max_steps_reached, NaN rows); the loss and its gradient stay finite. Oracles:
    the early-stop penalty
    equals (t1 − t_stop)/t1, and the state at the stop equals a complete integration of the
    same gait to t_stop (agreement to 1e-7)."""
    problem, _, params, q0, qdot0 = _nonholonomic_torque_case(t1=40.0)
    # small fast torques: the wheels stay far from φ = ±π/2, only the step budget ends it
    gait = js.SinusoidalGait([0.05, 0.02], [5.0, 5.0], [0.0, 0.3])
    objective = _objective(True)
    (value, traj), grad = _evaluate(problem, objective, (gait, params, q0, qdot0))
    assert traj.status_name == "max_steps_reached"
    assert np.isnan(np.asarray(traj.q)).any() and not np.isnan(np.asarray(traj.q_final)).any()
    flat, _ = ravel_pytree(grad)
    assert np.isfinite(float(value)) and np.all(np.isfinite(np.asarray(flat)))
    t_stop = float(traj.t_stop)
    assert 0.0 < t_stop < 40.0
    np.testing.assert_allclose(float(EarlyStopPenalty()(traj)), (40.0 - t_stop) / 40.0, rtol=1e-12)
    # the reference's own budget: in unit time (`LoopTime`) its steps are those of the
    # 40 s run scaled, so it may end with one more, of round-off size
    reference = dataclasses.replace(_nonholonomic_torque_case(t1=t_stop)[0], max_steps=512)
    # forward only: a reference needs no gradient (a third of the program to compile)
    full = reference.simulate(gait, system=js.Snakeboard(params), q0=q0, qdot0=qdot0)
    assert full.status_name == "success"
    np.testing.assert_allclose(np.asarray(traj.q_final), np.asarray(full.q_final), atol=1e-7)


@pytest.mark.parametrize("method", ["Tsit5", "Dopri8"])
def test_unrolled_runge_kutta_reproduces_the_diffrax_solver(method):
    """`UnrolledRungeKutta(method)` (the cheaper gradient of `GaitProblem(solver=...)`) and
    `GaitProblem`'s default `LoopedRungeKutta(Tsit5())` only reorganise the computation of
    diffrax's solver: same tableau, error estimate and dense output. Oracle: diffrax's own
    `method` on the same problem: the same number of accepted steps, outputs and final state
    to round-off (1e-12), and for Tsit5 (FSAL; Dopri8 covers the non-FSAL path) the same
    reverse-mode gradient to 1e-9. The reference and the unrolled solver solve with LAPACK's
    LU (smaller programs to compile); the default's "pivoted" solve agrees with it to
    round-off."""
    problem, gait, params, q0, qdot0 = _nonholonomic_shape_case()
    assert problem.solver == js.LoopedRungeKutta(diffrax.Tsit5())
    stock = diffrax.Tsit5() if method == "Tsit5" else diffrax.Dopri8()
    reference = dataclasses.replace(problem, solver=stock, linear_solver="lu")
    candidates = [dataclasses.replace(problem, solver=UnrolledRungeKutta(stock), linear_solver="lu")]
    objective = _objective(False)
    x = (gait, params, q0, qdot0)
    if method == "Tsit5":
        candidates.append(problem)  # its gradient is compiled for the finite-difference case too
        (value_ref, traj_ref), grad_ref = _evaluate(reference, objective, x)
        results = []
        for candidate in candidates:
            (value, traj), grad = _evaluate(candidate, objective, x)
            np.testing.assert_allclose(float(value), float(value_ref), rtol=1e-12)
            flat, flat_ref = ravel_pytree(grad)[0], ravel_pytree(grad_ref)[0]
            np.testing.assert_allclose(flat, flat_ref, rtol=1e-9, atol=1e-12)
            results.append(traj)
    else:
        run = eqx.filter_jit(lambda p, g: p.simulate(g))
        traj_ref = run(reference, gait)
        results = [run(candidate, gait) for candidate in candidates]
    for traj in results:
        assert traj.status_name == traj_ref.status_name == "success"
        assert int(traj.num_steps) == int(traj_ref.num_steps)
        np.testing.assert_allclose(np.asarray(traj.q), np.asarray(traj_ref.q), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            np.asarray(traj.q_final), np.asarray(traj_ref.q_final), rtol=1e-12, atol=1e-12
        )
