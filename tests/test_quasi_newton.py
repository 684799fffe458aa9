"""`ProjectedLBFGS` (bound-aware quasi-Newton), batched multi-start runs, and the drive and
park tasks solved to their optimum.

Oracles: SciPy's L-BFGS-B (its own Fortran-derived implementation) on the same functions;
for the simulated tasks, SciPy's L-BFGS-B on x(4π) simulated at rtol = 1e-10 with
central-difference gradients (no autodiff), the KKT conditions checked by central finite
differences at tight tolerance, and re-simulation at rtol = 1e-10.
"""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.optimize

import jaxsnake as js
from jaxsnake import optimize as opt
from jaxsnake.optimize import _tasks as tasks

NUM_OUTPUTS = 33  # as tests/test_optimize.py: the compiled rounds are shared in one session
X_STAR_ISSUE = 8.32544  # issue 12's figure (5 digits), checked below against SciPy


@eqx.filter_jit
def _x_final(problem, a):
    return problem.simulate(tasks.drive_task_gait(a[0], a[1], a[2])).q_final[0]


@eqx.filter_jit
def _residual(problem, gait):
    return opt.TargetPose(tasks.PARK_TARGET).residual(problem.simulate(gait))


@pytest.fixture(scope="module")
def problem():
    return tasks.task_problem(NUM_OUTPUTS)


@pytest.fixture(scope="module")
def tight():
    """The task board at rtol = atol = 1e-10 (the re-simulation oracle)."""
    return tasks.task_problem(NUM_OUTPUTS, rtol=1e-10)


def _rosenbrock(g):
    a = g.amplitude
    return (1 - a[0]) ** 2 + 100 * (a[1] - a[0] ** 2) ** 2 + (g.phase[1] - 2.0) ** 2 + 0.5 * a[0] * g.phase[1]


def _rosenbrock_np(v):
    return (1 - v[0]) ** 2 + 100 * (v[1] - v[0] ** 2) ** 2 + (v[2] - 2.0) ** 2 + 0.5 * v[0] * v[2]


def _rosenbrock_grad(v):
    a, b, d = v
    return np.array(
        [-2 * (1 - a) - 400 * a * (b - a**2) + 0.5 * d, 200 * (b - a**2), 2 * (d - 2.0) + 0.5 * a]
    )


BOX = ([-2.0, -2.0], [0.8, 0.2])
STARTS = [(0.0, 0.0, 0.0), (-1.5, 0.1, 3.0), (0.8, -2.0, -1.0)]  # the last on two bounds


def test_batched_starts_match_scipy_lbfgsb_on_a_bounded_problem():
    """Three starts in one batched run on a bounded Rosenbrock-like function of
    (a_ψ, a_φ, δ) with the a_φ bound active at the solution. Oracle: SciPy's L-BFGS-B
    from each start (tight tolerances): the same minimiser to 1e-6, the same value to
    1e-10; every run stops on its projected-gradient norm ≤ 1e-8; all starts share
    one batched call per round (rounds < the sum of the evaluations)."""
    gaits = [js.SinusoidalGait([a, b], [1.0, 1.0], [0.0, d]) for a, b, d in STARTS]
    box = opt.Box.around(gaits[0], {"amplitude": BOX}, method="project")
    ms = opt.optimize_gait_multistart(
        None, _rosenbrock, gaits, bounds=box, trainable=tasks.drive_trainable(), gtol=1e-8,
        max_iters=300, progress=False,
    )  # fmt: skip
    bounds = [(BOX[0][0], BOX[1][0]), (BOX[0][1], BOX[1][1]), (None, None)]
    for start, res in zip(STARTS, ms.results, strict=True):
        ref = scipy.optimize.minimize(
            _rosenbrock_np, start, jac=_rosenbrock_grad, method="L-BFGS-B", bounds=bounds,
            options=dict(ftol=0.0, gtol=1e-10, maxiter=1000),
        )  # fmt: skip
        got = [float(res.gait.amplitude[0]), float(res.gait.amplitude[1]), float(res.gait.phase[1])]
        np.testing.assert_allclose(got, ref.x, atol=1e-6)
        np.testing.assert_allclose(float(res.loss), ref.fun, rtol=1e-10, atol=1e-12)
        assert res.stop_reason == "gtol" and res.converged and res.projected_grad_norm <= 1e-8
        assert float(res.gait.amplitude[1]) == BOX[1][1]  # on the bound exactly
    assert ms.rounds < sum(r.num_evaluations for r in ms.results)
    assert ms.best_index == int(np.argmin(ms.losses))


def test_bad_input_raises_clear_errors():
    """No starts, a start outside the bounds, bounds with lower > upper, a non-finite
    objective at the start: ValueError naming the problem. An iteration limit is
    reported as such and never as converged (oracle: SciPy's L-BFGS-B needs more than
    2 iterations from this start)."""
    gait = js.SinusoidalGait([0.0, 0.0], [1.0, 1.0], [0.0, 0.0])
    box = opt.Box.around(gait, {"amplitude": BOX}, method="project")
    kw = dict(trainable=tasks.drive_trainable(), progress=False)
    with pytest.raises(ValueError, match="at least one start"):
        opt.optimize_gait_multistart(None, _rosenbrock, [], bounds=box, **kw)
    outside = js.SinusoidalGait([0.0, 0.9], [1.0, 1.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="start 1 lies outside the bounds"):
        opt.optimize_gait_multistart(None, _rosenbrock, [gait, outside], bounds=box, **kw)
    with pytest.raises(ValueError, match="lower bound exceeds upper bound"):
        opt.Box.around(gait, {"amplitude": ([1.0, 0.0], [-1.0, 1.0])}, method="project")
    with pytest.raises(ValueError, match="lower bound exceeds upper bound"):
        opt.Box(box.upper, box.lower, "project")
    with pytest.raises(ValueError, match="not finite at start 0"):
        opt.optimize_gait(None, lambda g: jnp.log(g.amplitude[0] - 1.0), gait, **kw)
    with pytest.raises(ValueError, match="max_iters"):
        opt.optimize_gait(None, _rosenbrock, gait, max_iters=0, **kw)
    ref = scipy.optimize.minimize(_rosenbrock_np, [0.0, 0.0, 0.0], method="L-BFGS-B")
    assert ref.nit > 2
    res = opt.optimize_gait(None, _rosenbrock, gait, bounds=box, max_iters=2, **kw)
    assert res.stop_reason == "max_iters" and not res.converged and res.num_iterations == 2


def _scipy_drive_optimum(tight, start, h=1e-5):
    """SciPy L-BFGS-B on −x(4π) at rtol 1e-10 with central-difference gradients."""

    def f(a):
        return -float(_x_final(tight, jnp.asarray(a)))

    def jac(a):
        e = np.eye(3) * h
        return np.array([(f(a + e[i]) - f(a - e[i])) / (2 * h) for i in range(3)])

    bounds = [(-1.5, 1.5), (-1.0, 1.0), (None, None)]
    res = scipy.optimize.minimize(f, start, jac=jac, method="L-BFGS-B", bounds=bounds)
    return -res.fun, res.x


def _kkt_at_bound(tight, a, h=1e-4):
    """Central differences of x(4π) at a: (∂x/∂a_ψ, ∂x/∂a_φ, ∂x/∂δ) and the 2×2 Hessian
    in the free (a_φ, δ)."""
    a = np.asarray(a, float)

    def x(v):
        return float(_x_final(tight, jnp.asarray(v)))

    e = np.eye(3) * h
    g = np.array([(x(a + e[i]) - x(a - e[i])) / (2 * h) for i in range(3)])
    # the a_ψ derivative one-sided, inwards from the bound
    s = np.sign(a[0])
    g[0] = s * (3 * x(a) - 4 * x(a - s * e[0]) + x(a - 2 * s * e[0])) / (2 * h)
    H = np.empty((2, 2))
    for i, j in ((1, 1), (2, 2), (1, 2)):
        H[i - 1, j - 1] = H[j - 1, i - 1] = (
            x(a + e[i] + e[j]) - x(a + e[i] - e[j]) - x(a - e[i] + e[j]) + x(a - e[i] - e[j])
        ) / (4 * h * h)
    return g, H


def test_drive_reaches_the_optimum_from_the_shipped_start(problem, tight):
    """Drive from the shipped initial gait with the default `ProjectedLBFGS`. Oracles:
    (1) SciPy's L-BFGS-B on x(4π) simulated at rtol 1e-10 with central-difference
    gradients, from the same start, agrees with issue 12's x* = 8.32544 to 1e-6
    relative; (2) our gait re-simulated at rtol 1e-10 is within 1e-5·x* of SciPy's
    optimum; (3) KKT by central differences at rtol 1e-10: |a_ψ| = 1.5 with the
    derivative pointing out of the box, ∂x/∂a_φ and ∂x/∂δ ≈ 0, a negative definite
    Hessian in (a_φ, δ)."""
    res = tasks.solve_drive(problem, progress=False)
    x_ref, _ = _scipy_drive_optimum(tight, np.array([1.0, 0.5, np.pi / 2]))
    assert abs(x_ref - X_STAR_ISSUE) <= 1e-6 * X_STAR_ISSUE, x_ref
    a = np.array([float(res.gait.amplitude[0]), float(res.gait.amplitude[1]), float(res.gait.phase[1])])
    x = float(_x_final(tight, jnp.asarray(a)))
    assert abs(x - x_ref) <= 1e-5 * x_ref, (x, x_ref)
    assert res.stop_reason == "gtol" and res.converged and res.projected_grad_norm <= 1e-6
    assert abs(a[0]) == 1.5
    g, H = _kkt_at_bound(tight, a)
    assert np.sign(a[0]) * g[0] > 0.1  # pushing against the bound: the bound is active
    assert np.max(np.abs(g[1:])) <= 1e-5, g
    assert np.all(np.linalg.eigvalsh(H) < 0), H
    assert res.num_evaluations <= 30


@pytest.mark.slow
def test_drive_reaches_the_optimum_from_five_starts(problem, tight):
    """Five starts (the shipped one and four seeded random ones) in one batched run.
    Oracle: SciPy's L-BFGS-B with central-difference gradients at rtol 1e-10 from a
    3 × 3 × 4 grid of starts over the box; its best is x*; every start's gait,
    re-simulated at rtol 1e-10, is within 1e-5·x* of it."""
    ms = opt.optimize_gait_multistart(
        problem, tasks.drive_objective(), tasks.drive_starts(5), bounds=tasks.drive_bounds(),
        trainable=tasks.drive_trainable(), progress=False,
    )  # fmt: skip
    grid = [
        np.array([p, q, d])
        for p in (-1.0, 0.2, 1.4)
        for q in (-0.8, 0.1, 0.9)
        for d in (-2.5, -0.8, 0.8, 2.5)
    ]
    x_star = max(_scipy_drive_optimum(tight, s)[0] for s in grid)
    assert abs(x_star - X_STAR_ISSUE) <= 1e-6 * X_STAR_ISSUE
    for r in ms.results:
        a = jnp.stack([r.gait.amplitude[0], r.gait.amplitude[1], r.gait.phase[1]])
        x = float(_x_final(tight, a))
        assert abs(x - x_star) <= 1e-5 * x_star, (x, x_star)
        assert r.converged


def _effort_gradient(gait):
    """∇ of ∫₀^T |ṡ|² dt for s = Σₖ cₖ cos kωt + sₖ sin kωt over whole periods
    (T = 4π, ω = 0.5): T (kω)² times each coefficient (orthogonality; closed form)."""
    k = np.arange(1, tasks.PARK_HARMONICS + 1) * float(gait.omega)
    w = tasks.HORIZON * k**2
    return np.concatenate([(np.asarray(gait.cos) * w).ravel(), (np.asarray(gait.sin) * w).ravel()])


def _kkt_park(tight, gait, h=1e-5):
    """Central-difference Jacobian (3 × 12) of the final-pose residual at rtol 1e-10,
    the closed-form effort gradient, least-squares multipliers and the norm of the
    gradient of the Lagrangian with them."""
    v0 = np.concatenate([np.asarray(gait.cos).ravel(), np.asarray(gait.sin).ravel()])

    def c(v):
        g = js.FourierGait(gait.omega, jnp.asarray(v[:6].reshape(2, 3)), jnp.asarray(v[6:].reshape(2, 3)))
        return np.asarray(_residual(tight, g))

    J = np.stack([(c(v0 + h * e) - c(v0 - h * e)) / (2 * h) for e in np.eye(12)], axis=1)
    gE = _effort_gradient(gait)
    lam = -np.linalg.lstsq(J.T, gE, rcond=None)[0]
    return lam, np.linalg.norm(gE + J.T @ lam), c(v0)


def test_park_is_a_kkt_point(problem, tight):
    """Park from the shipped start by the method of multipliers around `ProjectedLBFGS`.
    Oracles: re-simulation at rtol 1e-10 ends within 1e-3 of the target; the effort is
    the closed form (T/2)Σ(kω)²(cₖ² + sₖ²); the KKT conditions by central differences
    at rtol 1e-10: with least-squares multipliers the gradient of the Lagrangian is below
    1e-4 (the finite-difference noise floor), and those multipliers agree with the
    reported ones to 1e-3 relative. The reported norm of the gradient of the Lagrangian
    is ≤ 1e-6."""
    res, residual = tasks.solve_park(problem, progress=False)
    assert res.stop_reason == "constraint_tol" and res.converged
    assert res.projected_grad_norm <= 1e-6
    lam, kkt, c = _kkt_park(tight, res.gait)
    assert np.max(np.abs(c)) <= 1e-3
    k = np.arange(1, 4) * 0.5
    squares = np.asarray(res.gait.cos) ** 2 + np.asarray(res.gait.sin) ** 2
    effort = 0.5 * tasks.HORIZON * np.sum(k**2 * squares)
    np.testing.assert_allclose(float(res.loss), effort, rtol=1e-9)
    assert kkt <= 1e-4, kkt
    np.testing.assert_allclose(np.asarray(res.multipliers), lam, rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(np.asarray(residual), np.asarray(res.residual))


@pytest.mark.slow
def test_park_from_several_starts(problem, tight):
    """Three park starts in one batched method of multipliers. Oracles as in
    `test_park_is_a_kkt_point` for each converged start (residual by re-simulation,
    KKT by central differences); the best start's effort is at most the shipped start's."""
    ms = opt.optimize_gait_constrained_multistart(
        problem, tasks.park_cost(), tasks.park_constraint(), tasks.park_starts(3), tol=1e-4,
        penalty=tasks.PARK_PENALTY, max_outer=8, max_iters=100, trainable=tasks.park_trainable(),
        progress=False,
    )  # fmt: skip
    assert sum(r.converged for r in ms.results) >= 2
    for r in ms.results:
        if r.converged:
            lam, kkt, c = _kkt_park(tight, r.gait)
            assert np.max(np.abs(c)) <= 1e-3 and kkt <= 1e-4
    assert float(ms.best.loss) <= float(ms.results[0].loss) + 1e-9
