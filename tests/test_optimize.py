"""Objectives, bounds, `optimize_gait` and the two reference tasks at small settings."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import jaxsnake as js
from jaxsnake import optimize as opt
from jaxsnake.optimize import _tasks as tasks

NUM_OUTPUTS = 33  # the tasks at small settings; shared by the CLI and notebook tests


@eqx.filter_jit
def _simulate(problem, gait):
    return problem.simulate(gait)


@pytest.fixture(scope="module")
def problem():
    return tasks.task_problem(NUM_OUTPUTS)


def test_trapezoid_weights_match_numpy_and_mask():
    """Oracle: numpy's trapezoidal rule over all rows, and over the valid prefix only."""
    ts = jnp.sort(jax.random.uniform(jax.random.PRNGKey(0), (11,))) * 3.0
    f = jnp.sin(ts) ** 2
    w = opt.trapezoid_weights(ts, jnp.ones(11, bool))
    np.testing.assert_allclose(float(w @ f), np.trapezoid(np.asarray(f), np.asarray(ts)), rtol=1e-14)
    valid = jnp.arange(11) < 6
    w = opt.trapezoid_weights(ts, valid)
    np.testing.assert_allclose(float(w @ f), np.trapezoid(np.asarray(f[:6]), np.asarray(ts[:6])), rtol=1e-14)


def test_objective_pieces_against_closed_forms(problem):
    """Oracles: ∫(ψ̇² + φ̇²) dt of ψ = a sin t, φ = b sin(t + δ) over [0, 4π] is 2π(a² + b²)
    (the trapezoidal rule is exact for this trigonometric polynomial); Displacement along
    (1, 1) is (x + y)/√2 of the final state; TargetPose is the weighted squared distance;
    TorqueEffort is numpy's trapezoid of the solved torques; sums combine linearly."""
    a, b = 1.2, 0.7
    traj = _simulate(problem, tasks.drive_task_gait(a, b, 0.4))
    assert traj.status_name == "success"
    np.testing.assert_allclose(float(opt.ShapeEffort()(traj)), 2 * np.pi * (a**2 + b**2), rtol=1e-12)
    x, y, theta = (float(v) for v in traj.q_final[:3])
    np.testing.assert_allclose(float(opt.Displacement((1.0, 1.0))(traj)), (x + y) / np.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(float(opt.NetRotation()(traj)), theta, rtol=1e-12)
    pose = opt.TargetPose([1.0, -2.0, 0.5], weights=[1.0, 2.0, 3.0])
    expected = (x - 1) ** 2 + 2 * (y + 2) ** 2 + 3 * (theta - 0.5) ** 2
    np.testing.assert_allclose(float(pose(traj)), expected, rtol=1e-12)
    u = np.asarray(traj.torques)
    np.testing.assert_allclose(
        float(opt.TorqueEffort()(traj)), np.trapezoid((u**2).sum(1), np.asarray(traj.ts)), rtol=1e-12
    )
    combo = 2.0 * opt.NetRotation() - opt.Displacement((0.0, 1.0)) + pose
    np.testing.assert_allclose(float(combo(traj)), 2 * theta - y + expected, rtol=1e-12)
    assert float(opt.EarlyStopPenalty()(traj)) == 0.0


def test_box_tanh_round_trip_and_projection():
    """Oracles: tanh reparametrisation inverts exactly inside the box and maps any real
    number into it; projection is elementwise clipping; bad boxes raise."""
    gait = js.SinusoidalGait([1.0, -0.5], [1.0, 1.0], [0.0, 3.0])
    box = opt.Box.around(gait, {"amplitude": ([-1.5, -1.0], [1.5, 1.0])}, method="tanh")
    back = box.from_raw(box.to_raw(gait))
    np.testing.assert_allclose(np.asarray(back.amplitude), [1.0, -0.5], rtol=1e-12)
    np.testing.assert_allclose(np.asarray(back.phase), [0.0, 3.0], rtol=0, atol=0)
    far = box.from_raw(js.SinusoidalGait([50.0, -50.0], [1.0, 1.0], [0.0, 3.0]))
    np.testing.assert_allclose(np.asarray(far.amplitude), [1.5, -1.0], rtol=1e-12)
    proj = opt.Box.around(gait, {"amplitude": ([-1.5, -1.0], [1.5, 1.0])}, method="project")
    clipped = proj.project(js.SinusoidalGait([2.0, 0.3], [1.0, 1.0], [9.0, 3.0]))
    np.testing.assert_allclose(np.asarray(clipped.amplitude), [1.5, 0.3])
    np.testing.assert_allclose(np.asarray(clipped.phase), [9.0, 3.0])
    with pytest.raises(ValueError, match="method"):
        opt.Box.around(gait, {"amplitude": (-1.0, 1.0)}, method="sigmoid")
    with pytest.raises(ValueError, match="lower bound exceeds"):
        opt.Box.around(gait, {"amplitude": (1.0, -1.0)})
    with pytest.raises(ValueError, match="no field"):
        opt.Box.around(gait, {"cos": (1.0, -1.0)})


def _quadratic(g):
    """(a − (1, −2))ᵀ diag(1, 3)(a − (1, −2)) + (δ − 0.5)²: minimum 0 at a = (1, −2), δ = 0.5."""
    return (g.amplitude[0] - 1) ** 2 + 3 * (g.amplitude[1] + 2) ** 2 + (g.phase[1] - 0.5) ** 2


@pytest.mark.parametrize("name", ["adam", "lbfgs"])
def test_optimize_gait_minimises_a_known_quadratic(name):
    """Oracle: the closed-form minimiser of a quadratic in the gait parameters; frozen
    entries (ω, ψ phase) stay exactly where they started; L-BFGS stops early by gtol."""
    gait = js.SinusoidalGait([0.0, 0.0], [1.0, 2.0], [0.3, 0.0])
    optimizer = optax.adam(0.1) if name == "adam" else optax.lbfgs()
    res = opt.optimize_gait(
        None, _quadratic, gait, optimizer, trainable=tasks.drive_trainable(), max_iters=400, progress=False
    )
    np.testing.assert_allclose(np.asarray(res.gait.amplitude), [1.0, -2.0], atol=1e-4)
    np.testing.assert_allclose(float(res.gait.phase[1]), 0.5, atol=1e-4)
    np.testing.assert_array_equal(np.asarray(res.gait.omega), [1.0, 2.0])
    assert float(res.gait.phase[0]) == 0.3
    assert float(res.loss) < 1e-8 and float(res.initial_loss) == pytest.approx(1 + 12 + 0.25)
    assert len(res.history) == res.num_iterations + 1
    if name == "lbfgs":
        assert res.stop_reason == "gtol" and res.num_iterations < 30


def test_optimize_gait_projection_reaches_the_bound():
    """Oracle: the box-constrained minimiser of the quadratic with |a_ψ| ≤ 0.5, |a_φ| ≤ 1
    is the clipped unconstrained one, a = (0.5, −1), on the bound exactly."""
    gait = js.SinusoidalGait([0.0, 0.0], [1.0, 2.0], [0.3, 0.0])
    box = opt.Box.around(gait, {"amplitude": ([-0.5, -1.0], [0.5, 1.0])}, method="project")
    res = opt.optimize_gait(
        None,
        _quadratic,
        gait,
        optax.adam(0.05),
        bounds=box,
        trainable=tasks.drive_trainable(),
        max_iters=300,
        progress=False,
    )
    np.testing.assert_allclose(np.asarray(res.gait.amplitude), [0.5, -1.0], atol=1e-12)
    assert float(jnp.min(res.history.grad_norm)) < 1e-3  # the projected gradient vanishes there


def test_optimize_gait_rejects_bad_input(problem):
    """Bad input raises ValueError naming the problem."""
    gait = tasks.drive_initial_gait()
    with pytest.raises(ValueError, match="max_iters"):
        opt.optimize_gait(problem, tasks.drive_objective(), gait, max_iters=0)
    with pytest.raises(ValueError, match="outside the bounds"):
        opt.optimize_gait(
            problem,
            tasks.drive_objective(),
            tasks.drive_task_gait(2.0, 0.5, 0.0),
            bounds=tasks.drive_bounds(),
        )
    with pytest.raises(ValueError, match="AbstractObjective"):
        opt.optimize_gait(problem, _quadratic, gait)
    with pytest.raises(ValueError, match="control"):
        opt.GaitProblem(js.SnakeboardParams.gait_study(), jnp.zeros(5), jnp.zeros(5), t1=1.0, control="force")
    with pytest.raises(ValueError, match="extended"):
        opt.GaitProblem(js.SnakeboardParams.thesis(), jnp.zeros(7), jnp.zeros(7), t1=1.0, model="extended")
    board = js.SnakeboardParams.gait_study()
    with pytest.raises(ValueError, match="greater than t0"):
        opt.GaitProblem(board, jnp.zeros(5), jnp.zeros(5), t1=0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        opt.GaitProblem(board, jnp.zeros(5), jnp.zeros(5), t1=1.0, ts=jnp.array([0.0, 0.6, 0.3]))
    with pytest.raises(ValueError, match="linear_solver must be one of"):
        opt.GaitProblem(board, jnp.zeros(5), jnp.zeros(5), t1=1.0, linear_solver="cholesky")


def test_drive_matches_or_beats_grid_search(problem):
    """Drive task (small settings). Oracle: a grid search over the same box (9 × 9 × 24
    points, bounds included); Adam with projection must reach at least its best x(4π),
    with |a_ψ| on its bound 1.5 (where the grid's best lies) and |a_φ| ≤ 1."""
    res = tasks.solve_drive(problem, max_iters=80, progress=False)
    grid = tasks.drive_grid_search(problem, n_psi=9, n_phi=9, n_delta=24)
    x_opt = -float(res.loss)
    assert x_opt >= float(grid.value) - 1e-9, (x_opt, float(grid.value))
    assert abs(float(grid.best[0])) == 1.5
    assert abs(float(res.gait.amplitude[0])) == pytest.approx(1.5, abs=1e-12)
    assert abs(float(res.gait.amplitude[1])) <= 1.0
    # the reported loss is the simulated one
    np.testing.assert_allclose(float(_simulate(problem, res.gait).q_final[0]), x_opt, rtol=1e-12)


def test_park_reaches_the_target_with_less_effort(problem):
    """Park task (small settings). Oracles: an independent simulation of the result at
    tighter tolerance (rtol = 1e-10, other output times) ends within 1e-3 of
    (0, 0.25, 0) in each coordinate; the effort is below the closed-form effort
    2π(1.5² + 0.5²) = 15.71 of the 3 : 2 starting gait."""
    res, residual = tasks.solve_park(problem, max_iters=60, max_outer=6, tol=5e-4, progress=False)
    assert np.max(np.abs(np.asarray(residual))) <= 5e-4
    np.testing.assert_allclose(float(res.initial_loss), 2 * np.pi * (1.5**2 + 0.5**2), rtol=1e-10)
    assert float(res.loss) < 0.6 * float(res.initial_loss)
    check = tasks.task_problem(41, rtol=1e-10)
    traj = _simulate(check, res.gait)
    np.testing.assert_allclose(np.asarray(traj.q_final[:3]), tasks.PARK_TARGET, atol=1e-3)
    np.testing.assert_allclose(float(opt.ShapeEffort()(traj)), float(res.loss), rtol=1e-9)


def test_extended_model_with_torques_optimises():
    """optimize_gait on the thesis's extended model (2.8) with torque inputs: Adam on a
    target heading θ(1) = 0.1 plus a small torque effort. Oracles: the history's losses
    are the objective re-evaluated by independent simulation at the recorded gaits, and
    the final loss is below a tenth of the initial one."""
    params = js.SnakeboardParams.thesis()
    q0, qdot0, _ = js.initial_state_from_momenta(params)
    problem = opt.GaitProblem(
        params,
        q0,
        qdot0,
        t1=1.0,
        ts=jnp.linspace(0, 1.0, 9),
        model="extended",
        control="torque",
        rtol=1e-9,
        atol=1e-9,
    )
    objective = opt.TargetPose([0.1], names=("theta",)) + 1e-3 * opt.TorqueEffort()
    gait = js.SinusoidalGait([0.1, 0.1], [1.0, 1.0], [0.0, 0.0])
    res = opt.optimize_gait(problem, objective, gait, optax.adam(0.05), max_iters=40, progress=False)
    assert float(res.loss) < 0.1 * float(res.initial_loss)
    for i in (0, len(res.history) - 1):
        g = jax.tree_util.tree_map(lambda x: x[i], res.history.params)
        value = objective(_simulate(problem, g))
        np.testing.assert_allclose(float(value), float(res.history.loss[i]), rtol=1e-12)
