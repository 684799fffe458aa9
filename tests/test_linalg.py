"""The Schur-complement and the elementwise pivoted saddle-point solves
(`mechanics._linalg`) and the `linear_solver="schur"` and `"pivoted"` options of the
equations of motion."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import jaxsnake as js
from jaxsnake.mechanics._linalg import (
    block_det,
    block_solve,
    pivoted_det,
    pivoted_lu,
    pivoted_lu_solve,
    pivoted_solve,
    schur_solve,
    solve_pivoted,
)
from jaxsnake.simulation import Dynamics, singularity_indicators, system_matrix


def thesis_matrix(theta, phi, m=3.0, r=0.5, J0=1.0, J1=1.0):
    """The thesis's aᵢⱼ (2.27), typed from the text."""
    sa, ca, sb, cb = np.sin(theta + phi), np.cos(theta + phi), np.sin(theta - phi), np.cos(theta - phi)
    c = np.cos(phi)
    return np.array(
        [
            [m, 0, 0, 0, 0, -sa, -sb],
            [0, m, 0, 0, 0, ca, cb],
            [0, 0, m * r * r, J0, 0, -r * c, r * c],
            [0, 0, J0, J0, 0, 0, 0],
            [0, 0, 0, 0, 2 * J1, 0, 0],
            [-sa, ca, -r * c, 0, 0, 0, 0],
            [-sb, cb, r * c, 0, 0, 0, 0],
        ]
    )


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_schur_solve_matches_dense_lu_on_random_saddle_systems(sign):
    """Oracle: NumPy's LAPACK solve and det of the assembled [[M, ±Aᵀ], [A, 0]]
    (random positive definite M 5 × 5, A 2 × 5): relative error ≤ 1e-12."""
    rng = np.random.default_rng(3)
    for _ in range(5):
        G = rng.normal(size=(5, 5))
        M = G @ G.T + 5 * np.eye(5)
        A = rng.normal(size=(2, 5))
        f, b = rng.normal(size=5), rng.normal(size=2)
        K = np.block([[M, sign * A.T], [A, np.zeros((2, 2))]])
        expected = np.linalg.solve(K, np.concatenate([f, b]))
        x, mu, det = schur_solve(jnp.asarray(M), jnp.asarray(sign * A.T), jnp.asarray(A), f, b)
        np.testing.assert_allclose(np.concatenate([x, mu]), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(float(det), np.linalg.det(K), rtol=1e-12)


def test_pivoted_small_solve_needs_and_takes_a_row_swap():
    """Oracle: the closed-form inverse of [[0, 2], [3, 1]] (a zero leading pivot):
    x = (b₀/2 − ..., ...) and det = −6."""
    A = jnp.array([[0.0, 2.0], [3.0, 1.0]])
    b = jnp.array([4.0, 5.0])
    x, det = solve_pivoted(A, b)
    # 2 x₁ = 4 → x₁ = 2; 3 x₀ + x₁ = 5 → x₀ = 1
    np.testing.assert_allclose(np.asarray(x), [1.0, 2.0], atol=1e-15)
    assert float(det) == pytest.approx(-6.0, abs=1e-14)


def test_pivoted_lu_takes_lapacks_pivots_and_solves_both_ways():
    """Oracle: LAPACK through SciPy and NumPy on random 7 × 7 matrices, one with a zero
    leading entry and one with a zero leading 2 × 2 minor (where the unpivoted Schur
    elimination fails): the same pivot rows and U as `scipy.linalg.lu_factor` (to
    round-off), A⁻¹b, A⁻ᵀb and det A to 1e-12 relative."""
    rng = np.random.default_rng(7)
    cases = [rng.normal(size=(7, 7)) for _ in range(3)]
    cases[1][0, 0] = 0.0
    cases[2][:2, :2] = [[1.0, 2.0], [2.0, 4.0]]
    solve, solve_t, factor = (
        jax.jit(pivoted_solve),
        jax.jit(lambda A, b: pivoted_lu_solve(pivoted_lu(A), b, True)),
        jax.jit(pivoted_lu),
    )
    for A in cases:
        b = rng.normal(size=7)
        lu, piv = scipy.linalg.lu_factor(A)
        rows, swaps, _, det = factor(A)
        assert [j + int(np.argmax(np.asarray(s))) for j, s in enumerate(swaps)] == list(piv)
        for j, row in enumerate(rows):
            np.testing.assert_allclose(np.asarray(row), lu[j, j:], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(solve(A, b)), np.linalg.solve(A, b), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.asarray(solve_t(A, b)), np.linalg.solve(A.T, b), rtol=1e-12, atol=1e-12)
        assert float(det) == pytest.approx(np.linalg.det(A), rel=1e-12)
        assert float(jax.jit(pivoted_det)(A)) == pytest.approx(np.linalg.det(A), rel=1e-12)


def test_block_det_of_the_thesis_matrix():
    """Oracle: NumPy's det of (2.27) typed from the thesis at random (θ, φ), and the
    closed-form facts det = 6 at φ = 0 and det = 0 at φ = π/3 (where 4 m r² = 4 J₀
    sin²φ, the denominator of (2.44))."""
    board = js.Snakeboard(js.SnakeboardParams.thesis())
    rng = np.random.default_rng(0)
    for theta, phi in rng.uniform(-1.2, 1.2, size=(5, 2)):
        q = jnp.array([0.3, -0.2, theta, 0.1, phi, 0.0, 0.0])
        K = system_matrix(board, q)
        np.testing.assert_allclose(np.asarray(K), thesis_matrix(theta, phi), atol=1e-15)
        assert float(block_det(K, 5)) == pytest.approx(np.linalg.det(thesis_matrix(theta, phi)), rel=1e-12)
        rhs = rng.normal(size=7)
        np.testing.assert_allclose(
            np.asarray(block_solve(K, rhs, 5)), np.linalg.solve(thesis_matrix(theta, phi), rhs), rtol=1e-11
        )
    assert float(block_det(system_matrix(board, jnp.zeros(7)), 5)) == pytest.approx(6.0, rel=1e-13)
    at_60 = jnp.zeros(7).at[4].set(jnp.pi / 3)
    assert abs(float(block_det(system_matrix(board, at_60), 5))) < 1e-13
    # the event indicator (det K / Π‖Kᵢ‖) agrees between the two solvers
    q = jnp.array([0.0, 0.0, 0.4, 0.0, 0.7, 0.0, 0.0])
    lu = singularity_indicators(board, q, "lu")
    for solver in ("schur", "pivoted"):
        np.testing.assert_allclose(
            np.asarray(singularity_indicators(board, q, solver)), np.asarray(lu), rtol=1e-12
        )


def _right_hand_sides(system, inputs, model, formulation, y):
    values = []
    for solver in ("lu", "schur", "pivoted"):
        dyn = Dynamics(model, formulation, solver)
        values.append(np.asarray(jax.jit(dyn)(0.7, y, (system, inputs, jnp.asarray(1.0)))))
    return values


def test_schur_and_pivoted_options_give_the_lu_equations_of_motion():
    """Oracle: the default LU path. The right-hand sides of the extended model (free,
    with torques, with a prescribed shape; Lagrangian and Hamiltonian) and of the
    nonholonomic model with a prescribed shape agree to 1e-12 at a random state, with
    `linear_solver="schur"` and with `"pivoted"`."""
    rng = np.random.default_rng(1)
    thesis = js.Snakeboard(js.SnakeboardParams.thesis())
    gait = js.drive_gait()
    board = js.Snakeboard(js.SnakeboardParams.gait_study())
    y7 = jnp.asarray(rng.normal(size=14) * 0.4)
    cases = [
        (thesis, None, "extended", "lagrangian", y7),
        (thesis, None, "extended", "hamiltonian", y7),
        (thesis, js.Torque(gait), "extended", "lagrangian", y7),
        (thesis, js.PrescribedShape(gait), "extended", "lagrangian", y7),
        (
            board,
            js.PrescribedShape(gait),
            "nonholonomic",
            "lagrangian",
            jnp.asarray(rng.normal(size=10) * 0.4),
        ),
    ]
    for system, inputs, model, formulation, y in cases:
        lu, *others = _right_hand_sides(system, inputs, model, formulation, y)
        for other in others:
            np.testing.assert_allclose(
                other, lu, rtol=1e-12, atol=1e-12, err_msg=f"{model} {formulation} {inputs}"
            )


def test_unknown_linear_solver_is_rejected():
    """Oracle: the documented ValueError naming the option."""
    q, qdot, _ = js.initial_state_from_momenta()
    with pytest.raises(ValueError, match="linear_solver"):
        js.simulate(js.SnakeboardParams.thesis(), q, qdot, t1=1.0, linear_solver="qr")


def test_lu_solve_equals_lapacks_solve_and_its_derivatives():
    """`mechanics.lu_solve` (LAPACK's LU of [A | b], no permutation) against
    `jnp.linalg.solve` on a saddle-point matrix, rows reversed (the pivots reorder rows):
    the solution to 1e-13 relative, and the Jacobians in A and b (reverse mode, through
    `custom_linear_solve`'s transposed solve) to 1e-12 relative."""
    rng = np.random.default_rng(3)
    M = rng.normal(size=(5, 5))
    W = rng.normal(size=(2, 5))
    K = jnp.asarray(np.block([[M @ M.T + np.eye(5), W.T], [W, np.zeros((2, 2))]])[::-1])
    b = jnp.asarray(rng.normal(size=7))
    x, reference = js.mechanics.lu_solve(K, b), jnp.linalg.solve(K, b)
    np.testing.assert_allclose(np.asarray(x), np.asarray(reference), rtol=1e-13, atol=0)
    ours = jax.jacrev(js.mechanics.lu_solve, argnums=(0, 1))(K, b)
    lapack = jax.jacrev(jnp.linalg.solve, argnums=(0, 1))(K, b)
    for a, r in zip(ours, lapack, strict=True):
        scale = np.max(np.abs(np.asarray(r)))
        np.testing.assert_allclose(np.asarray(a), np.asarray(r), rtol=0, atol=1e-12 * scale)
