"""Singular Lagrangians in `jaxsnake.mechanics` (thesis §1.9): Hessian rank (1.78), split,
primary constraints (1.79), H₀ (1.81), Poisson and Dirac brackets, classes, Güler's
iteration and its errors. Each test names its oracle."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsnake import _run_once as run_once
from jaxsnake import analysis, mechanics, systems

B, K = 2.0, 1.0


@pytest.fixture(scope="module")
def landau():
    s = systems.Landau(B=B, k=K)
    q, qdot = s.initial_state()
    return s, mechanics.guler_system(s.lagrangian, q, qdot)


@pytest.fixture(scope="module")
def gauge():
    s = systems.Gauge()
    q, qdot = s.initial_state()
    return s, mechanics.guler_system(s.lagrangian, q, qdot)


def L1_state(phi, theta=0.3):
    q = jnp.array([0.1, -0.2, theta, 0.0, phi, 0.0, 0.0])
    return q, jnp.zeros(7)


def test_landau_rank_zero_and_primary_constraints_closed_form():
    """Oracle: REFERENCE §Singular Lagrangians: rank 0 and φ₁ = p_x + By/2, φ₂ = p_y − Bx/2,
    evaluated at a random phase-space point (≤ 1e-14)."""
    s = systems.Landau(B=B, k=K)
    q0, v0 = s.initial_state()
    hr = mechanics.hessian_rank(s.lagrangian, q0, v0)
    assert hr.rank == 0 and hr.nullity == 2
    split = mechanics.singular_split(s.lagrangian, q0, v0)
    assert split.singular == (0, 1) and split.regular == ()
    phi = jax.jit(mechanics.primary_constraints(s.lagrangian, split))
    q, p = jnp.array([0.7, -1.3]), jnp.array([0.4, 2.1])
    expected = np.array([p[0] + B * q[1] / 2, p[1] - B * q[0] / 2])
    np.testing.assert_allclose(phi(q, p), expected, atol=1e-14)
    H0 = jax.jit(mechanics.canonical_hamiltonian(s.lagrangian, split))
    assert float(H0(q, p)) == pytest.approx(K / 2 * float(q @ q), abs=1e-14)


def test_poisson_and_dirac_brackets_landau():
    """Oracles: canonical brackets {qᵢ, pⱼ} = δᵢⱼ; {φ₁, φ₂} = B (REFERENCE); the Dirac bracket
    derived by hand, {x, y}* = 0 − {x, φ₁}(C⁻¹)₁₂{φ₂, y} = −1/B (C = [[0, B], [−B, 0]]), which
    gives ẋ = {x, H₀}* = −(k/B) y, the Euler–Lagrange equation (≤ 1e-14)."""
    s = systems.Landau(B=B, k=K)
    q0, v0 = s.initial_state()
    split = mechanics.singular_split(s.lagrangian, q0, v0)
    phi = mechanics.primary_constraints(s.lagrangian, split)
    q, p = jnp.array([0.7, -1.3]), jnp.array([0.4, 2.1])
    Q = lambda q_, p_: q_  # noqa: E731
    P = lambda q_, p_: p_  # noqa: E731
    np.testing.assert_allclose(mechanics.poisson_bracket(Q, P, q, p), np.eye(2), atol=1e-14)
    C = jax.jit(lambda q_, p_: mechanics.poisson_bracket(phi, phi, q_, p_))(q, p)
    np.testing.assert_allclose(C, [[0.0, B], [-B, 0.0]], atol=1e-14)
    H0 = mechanics.canonical_hamiltonian(s.lagrangian, split)

    @jax.jit
    def brackets(q_, p_):
        x, y = (lambda a, b: a[0]), (lambda a, b: a[1])
        return mechanics.dirac_bracket(x, y, phi, q_, p_), mechanics.dirac_bracket(x, H0, phi, q_, p_)

    xy, xdot = brackets(q, p)
    assert float(xy) == pytest.approx(-1.0 / B, abs=1e-14)
    assert float(xdot) == pytest.approx(-(K / B) * float(q[1]), abs=1e-14)
    with pytest.raises(ValueError, match="not all second class"):
        mechanics.dirac_bracket(Q, P, lambda a, b: b[:1], q, p)


def test_landau_analysis(landau):
    """Oracle: REFERENCE — one generation of two second-class constraints, {φ₁, φ₂} = B
    (≤ 1e-12), both dt_μ fixed (no gauge)."""
    _, g = landau
    assert [len(x.indices) for x in g.generations] == [2]
    assert g.classes.classes == ("second", "second") and g.classes.rank == 2
    assert float(g.classes.matrix[0, 1]) == pytest.approx(B, abs=1e-12)
    assert g.fixed_times == (0, 1) and g.free_times == ()


def test_the_analysis_compiled_to_run_once_equals_the_optimised_one(landau, monkeypatch):
    """Oracle: the same analysis with its programs compiled with XLA's default options
    (LLVM's optimisations; `jaxsnake._run_once` compiles them without): the same
    generations, classes and fixed times, and every array equal to round-off (≤ 1e-13 of
    its scale)."""
    s, g = landau
    monkeypatch.setattr(run_once, "COMPILER_OPTIONS", {})
    q, qdot = s.initial_state()
    optimised = mechanics.guler_system(s.lagrangian, q, qdot)
    assert [x.indices for x in optimised.generations] == [x.indices for x in g.generations]
    assert optimised.classes.classes == g.classes.classes and optimised.fixed_times == g.fixed_times
    pairs = zip(jax.tree.leaves(g), jax.tree.leaves(optimised), strict=True)
    arrays = [(a, b) for a, b in pairs if eqx.is_array(a)]
    assert len(arrays) >= 5
    for a, b in arrays:
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13 * (1.0 + float(np.max(np.abs(b), initial=0.0))))


def test_gauge_canonical_hamiltonian_and_independence_of_qdot_mu():
    """Oracles: H₀ = ½p₁² + p₁q₂ derived by hand from L = ½(q̇₁ − q₂)² (≤ 1e-14), and its
    independence of q̇₂ by a finite difference (≤ 1e-12)."""
    s = systems.Gauge()
    q0, v0 = s.initial_state()
    split = mechanics.singular_split(s.lagrangian, q0, v0)
    assert split.singular == (1,) and split.automatic
    H0 = jax.jit(mechanics.canonical_hamiltonian(s.lagrangian, split))
    q, p = jnp.array([0.3, -0.8]), jnp.array([1.7, 0.0])
    assert float(H0(q, p)) == pytest.approx(0.5 * 1.7**2 + 1.7 * -0.8, abs=1e-14)
    for v in (-2.0, 0.5, 3.0):
        diff = float(H0(q, p, jnp.array([v + 1e-3])) - H0(q, p, jnp.array([v])))
        assert abs(diff) <= 1e-12


def test_disk_mu_H0_independent_of_multiplier_velocities():
    """Oracle: central finite differences of H₀(q, p, q̇_μ) in q̇_μ (1.81) at random q̇_μ for
    the variational disk (1.26): zero to ≤ 1e-10, while ∂H₀/∂p_a = q̇_a (Legendre) by
    comparison with the velocities of the state (≤ 1e-12)."""
    s = systems.DiskMu()
    q, qdot = s.initial_state()
    split = mechanics.singular_split(s.lagrangian, q, qdot)
    assert split.singular == (4, 5)
    p = mechanics.momenta(s.lagrangian, q, qdot)
    H0 = jax.jit(mechanics.canonical_hamiltonian(s.lagrangian, split))
    rng = np.random.default_rng(1)
    for _ in range(3):
        v = jnp.asarray(rng.standard_normal(2))
        for j in range(2):
            e = jnp.zeros(2).at[j].set(1e-4)
            fd = (H0(q, p, v + e) - H0(q, p, v - e)) / 2e-4
            assert abs(float(fd)) <= 1e-10
    dHdp = jax.grad(lambda p_: H0(q, p_))(p)
    np.testing.assert_allclose(dHdp[:4], qdot[:4], atol=1e-12)


def test_gauge_analysis(gauge):
    """Oracle: REFERENCE — p₂ ≈ 0 primary, then p₁ ≈ 0 secondary, both first class, and the
    time t₂ = q₂ left free (gauge). The secondary constraint's gradient is ∝ dp₁ (≤ 1e-9)."""
    _, g = gauge
    assert [len(x.indices) for x in g.generations] == [1, 1]
    assert g.classes.classes == ("first", "first") and g.classes.rank == 0
    assert g.free_times == (0,) and g.fixed_times == ()
    q, p = jnp.array([0.2, 0.5]), jnp.array([0.3, 0.0])
    jac = jax.jit(jax.jacfwd(lambda x: g.constraints(x[:2], x[2:])))
    grad = np.asarray(jac(jnp.concatenate([q, p])))[1]
    grad = grad / np.linalg.norm(grad)
    np.testing.assert_allclose(np.abs(grad), [0.0, 0.0, 1.0, 0.0], atol=1e-9)


def test_iteration_bound_names_the_generations():
    """Oracle: the gauge system needs two generations (REFERENCE), so a bound of one must
    fail with a ValueError that says so."""
    s = systems.Gauge()
    q, qdot = s.initial_state()
    with pytest.raises(ValueError, match="did not close within 1 generations"):
        mechanics.guler_system(s.lagrangian, q, qdot, max_generations=1)


def test_contradictory_conditions():
    """Oracle: L = ½q̇₁² + q₂ gives p₂ ≈ 0 and {p₂, H₀} = −∂H₀/∂q₂ = 1 by hand: no motion, a
    ValueError that prints the 1 = 0."""
    L = lambda q, v: 0.5 * v[0] ** 2 + q[1]  # noqa: E731
    with pytest.raises(ValueError, match="contradictory.*1 = 0"):
        mechanics.guler_system(L, jnp.zeros(2), jnp.zeros(2))


def test_bad_inputs():
    """Oracle: the issue's bad inputs — non-scalar L, non-finite state, a split of the wrong
    size, a split whose regular block is singular — each a ValueError naming it."""
    s = systems.Gauge()
    q, qdot = s.initial_state()
    with pytest.raises(ValueError, match="scalar"):
        mechanics.hessian_rank(lambda q_, v_: v_, q, qdot)
    with pytest.raises(ValueError, match="not finite"):
        mechanics.guler_system(s.lagrangian, jnp.array([jnp.nan, 0.0]), qdot)
    with pytest.raises(ValueError, match="does not match the Hessian's null space"):
        mechanics.singular_split(s.lagrangian, q, qdot, singular=(0, 1))
    with pytest.raises(ValueError, match="does not match the Hessian's null space"):
        mechanics.singular_split(s.lagrangian, q, qdot, singular=(0,))


def test_L1_singular_set_null_vector_and_form_rank():
    """Oracles: det a = 8J₀J₁cos²φ(mr² − J₀sin²φ) vanishes at φ = 60° for (2.25), and solving
    a v = 0 (2.27) by hand there gives v = (−r cot φ cos θ, −r cot φ sin θ, 1, −1, 0, −c, c),
    c = m r cos φ / (2 sin²φ): rank 6 and |cos∠(v, null vector)| = 1 (≤ 1e-9). At φ = 90°
    (2.2)–(2.3) reduce to one equation (rank 1), and columns 6 and 7 of (2.27) are opposite,
    so e₆ + e₇ lies in the null space (≤ 1e-12). The automatic split refuses φ = 60°, and a
    given split there is refused because the rank is not constant nearby."""
    params = systems.SnakeboardParams.thesis()
    L1 = systems.extended_lagrangian(params)
    board = systems.Snakeboard(params)
    forms = lambda q: board.constraint_forms(q[:5])  # noqa: E731
    phi60, theta = np.pi / 3, 0.3
    states = [L1_state(phi60, theta), L1_state(np.pi / 2, theta), L1_state(0.2, theta)]
    rep = analysis.singular_set_report(
        L1, states, ("x", "y", "theta", "psi", "phi", "lambda1", "lambda2"),
        labels=("phi=60deg", "phi=90deg", "phi=0.2"), constraint_forms=forms,
    )  # fmt: skip
    m, r = 3.0, 0.5
    c = m * r * np.cos(phi60) / (2 * np.sin(phi60) ** 2)
    cot = 1 / np.tan(phi60)
    v = np.array([-r * cot * np.cos(theta), -r * cot * np.sin(theta), 1.0, -1.0, 0.0, -c, c])
    assert rep.ranks[0] == 6 and len(rep.null_spaces[0]) == 1
    cosang = abs(np.dot(v, rep.null_spaces[0][0])) / np.linalg.norm(v)
    assert cosang == pytest.approx(1.0, abs=1e-9)
    assert rep.form_ranks[0] == 2 and rep.form_ranks[1] == 1 and rep.form_ranks[2] == 2
    N90 = np.array(rep.null_spaces[1]).T
    e67 = np.zeros(7)
    e67[5] = e67[6] = 1 / np.sqrt(2)
    assert rep.ranks[1] <= 6 and np.linalg.norm(N90.T @ e67) == pytest.approx(1.0, abs=1e-12)
    assert rep.ranks[2] == 7
    assert "Hessian rank 6 of 7" in str(rep)
    q, qdot = states[0]
    with pytest.raises(ValueError, match="not spanned by coordinate directions"):
        mechanics.singular_split(L1, q, qdot)
    with pytest.raises(ValueError, match="not constant near this state"):
        mechanics.guler_system(L1, q, qdot, singular=(2,))
