"""jaxsnake.mechanics: autodiff mechanics against the thesis's hand-derived closed forms."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import (
    mass_matrix_227,
    momenta_231_237,
    phi_ddot_245,
    theta_ddot_244,
    velocities_238_242,
)

import jaxsnake as js
from jaxsnake import mechanics

NUM = 24


def _random_cases(seed=0, num=NUM):
    """Random parameters (I = m r² as in (2.6)), c's and states away from the closed forms'
    singular sets (sin 2φ = 0, m r² = J₀ sin²φ) and the constraint rank loss (cos φ = 0)."""
    rng = np.random.default_rng(seed)
    m, r = rng.uniform(1.0, 4.0, num), rng.uniform(0.3, 1.2, num)
    J0, J1 = rng.uniform(0.2, 2.0, num), rng.uniform(0.2, 2.0, num)
    phi = rng.uniform(0.2, 1.3, num) * rng.choice([-1.0, 1.0], num)
    # Keep well away from det a = 0 so that relative errors of 1e-9 are meaningful.
    ok = np.abs(m * r**2 - J0 * np.sin(phi) ** 2) > 0.2 * m * r**2
    J0 = np.where(ok, J0, 0.1 * m * r**2)
    c = tuple(rng.uniform(-1.5, 1.5, num) for _ in range(5))
    theta = rng.uniform(-np.pi, np.pi, num)
    thetadot, phidot = rng.uniform(-2, 2, num), rng.uniform(-2, 2, num)
    xd, yd, psd, l1d, l2d = velocities_238_242(m, r, J0, c, theta, phi, thetadot)
    cyclic = rng.uniform(-3, 3, (4, num))  # x, y, psi, lambda's: absent from L1
    q = np.stack([cyclic[0], cyclic[1], theta, cyclic[2], phi, cyclic[3], -cyclic[3]], axis=-1)
    qdot = np.stack([xd, yd, thetadot, psd, phidot, l1d, l2d], axis=-1)
    return dict(
        m=m, r=r, J0=J0, J1=J1, c=c, theta=theta, phi=phi, thetadot=thetadot, phidot=phidot, q=q, qdot=qdot
    )


@pytest.fixture(scope="module")
def cases():
    return _random_cases()


def _params(cs):
    return js.SnakeboardParams(m=cs["m"], r=cs["r"], J0=cs["J0"], J1=cs["J1"])


@jax.jit
def _autodiff(params, q, qdot, p):
    """M, q̈, p, q̇(q, p), H, ∂H/∂(q, p) and E of L₁ at a batch of states, by autodiff."""

    def one(params, q, qdot, p):
        L1 = js.extended_lagrangian(params)
        H = mechanics.hamiltonian(L1)
        qdot_h, pdot_h = mechanics.hamiltons_equations(H, q, p)
        return dict(
            M=mechanics.mass_matrix(L1, q, qdot),
            qddot=mechanics.accelerations(L1, q, qdot, check=False),
            p=mechanics.momenta(L1, q, qdot),
            qdot=mechanics.velocities(L1, q, p, check=False),
            H=H(q, p),
            qdot_h=qdot_h,
            pdot_h=pdot_h,
            E=mechanics.energy(L1, q, qdot),
        )

    return jax.vmap(one)(params, q, qdot, p)


@pytest.fixture(scope="module")
def autodiff(cases):
    cs = cases
    p = momenta_231_237(cs["m"], cs["r"], cs["J0"], cs["J1"], cs["q"], cs["qdot"])
    out = _autodiff(_params(cs), jnp.asarray(cs["q"]), jnp.asarray(cs["qdot"]), jnp.asarray(p))
    return {k: np.asarray(v) for k, v in out.items()} | {"p_closed": p}


def _rel(a, b):
    return np.abs(a - b) / np.maximum(np.abs(b), 1.0)


def test_accelerations_equal_thesis_244_245(cases, autodiff):
    """Oracle: the thesis's closed forms (2.44) θ̈ and (2.45) φ̈, at random states, random
    parameters and random c's (velocities from (2.38)–(2.42)). Both are used as printed:
    a symbolic derivation (sympy: exact Euler–Lagrange equations of (2.8) with (2.31)–(2.35)
    solved) agrees with them to rounding. Relative error ≤ 1e-9 (scale max(|oracle|, 1))."""
    cs = cases
    thdd = theta_ddot_244(
        cs["m"], cs["r"], cs["J0"], cs["c"], cs["theta"], cs["phi"], cs["thetadot"], cs["phidot"]
    )
    phdd = phi_ddot_245(cs["m"], cs["r"], cs["J1"], cs["c"], cs["theta"], cs["phi"], cs["thetadot"])
    assert np.max(_rel(autodiff["qddot"][:, 2], thdd)) <= 1e-9
    assert np.max(_rel(autodiff["qddot"][:, 4], phdd)) <= 1e-9
    # The cyclic coordinates' momenta are conserved: d/dt (M q̇)ᵢ = 0 is not q̈ᵢ = 0, but
    # ψ̈ = −θ̈ follows from p₄ = J₀(θ̇ + ψ̇) (2.33) = const.
    assert np.max(_rel(autodiff["qddot"][:, 3], -thdd)) <= 1e-9


def test_mass_matrix_equals_227(cases, autodiff):
    """Oracle: the thesis's aᵢⱼ (2.27) typed by hand (the Hessian of (2.8); (2.26) lacks the
    factor ½ that makes the printed matrix the Hessian). Absolute error ≤ 1e-14."""
    cs = cases
    for i in range(NUM):
        a = mass_matrix_227(cs["m"][i], cs["r"][i], cs["J0"][i], cs["J1"][i], cs["theta"][i], cs["phi"][i])
        np.testing.assert_allclose(autodiff["M"][i], a, rtol=0, atol=1e-14)


def test_momenta_and_velocities_equal_231_242(cases, autodiff):
    """Oracles: p = ∂L₁/∂q̇ equals (2.31)–(2.37), its cyclic part equals the c's (2.30), and
    the inverse Legendre map q̇(q, p) equals (2.38)–(2.42) — (2.42) with its sign corrected:
    as printed, λ̇₂ = −csc²2φ{…}; the exact solution of (2.31)–(2.35) (sympy) is +csc²2φ{…}
    with the same braces, and only the corrected sign satisfies p₁ = c₁ (checked here by
    (2.31), an independent closed form). Relative error ≤ 1e-9."""
    cs = cases
    c = np.stack(cs["c"], axis=-1)
    np.testing.assert_allclose(autodiff["p_closed"][:, [0, 1, 3, 5, 6]], c, rtol=0, atol=1e-12)
    assert np.max(_rel(autodiff["p"], autodiff["p_closed"])) <= 1e-12
    assert np.max(_rel(autodiff["qdot"], cs["qdot"])) <= 1e-9


def test_hamiltonian_and_hamiltons_equations(cases, autodiff):
    """Oracles: H = ½ pᵀa⁻¹p (2.28) with the hand-typed a (2.27) and a NumPy inverse;
    q̇ = ∂H/∂p equals (2.38)–(2.43); ṗ = −∂H/∂q equals central finite differences of that
    NumPy H in θ and φ and is zero for the cyclic x, y, ψ, λ₁, λ₂ (2.30); E = q̇·p − L₁
    equals H."""
    cs = cases
    h = 1e-6
    for i in range(NUM):
        p = autodiff["p_closed"][i]

        def H(theta, phi, i=i, p=p):
            a = mass_matrix_227(cs["m"][i], cs["r"][i], cs["J0"][i], cs["J1"][i], theta, phi)
            return 0.5 * p @ np.linalg.solve(a, p)

        th, ph = cs["theta"][i], cs["phi"][i]
        assert abs(autodiff["H"][i] - H(th, ph)) <= 1e-10 * max(1.0, abs(H(th, ph)))
        assert abs(autodiff["E"][i] - H(th, ph)) <= 1e-10 * max(1.0, abs(H(th, ph)))
        fd = [-(H(th + h, ph) - H(th - h, ph)) / (2 * h), -(H(th, ph + h) - H(th, ph - h)) / (2 * h)]
        np.testing.assert_allclose(autodiff["pdot_h"][i, [2, 4]], fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_array_equal(autodiff["pdot_h"][i, [0, 1, 3, 5, 6]], 0.0)
    assert np.max(_rel(autodiff["qdot_h"], cs["qdot"])) <= 1e-9


def test_singular_mass_matrix_raises():
    """Oracle: det a = 8 J₀J₁cos²φ(m r² − J₀ sin²φ) vanishes at φ = 60° for (2.25); there
    `accelerations` and `velocities` raise ValueError (no pseudo-inverse answer), while at
    φ = 0 (det a = 6) `accelerations` returns finite values."""
    L1 = js.extended_lagrangian(js.SnakeboardParams.thesis())
    q = jnp.zeros(7).at[4].set(np.pi / 3)
    qdot = jnp.ones(7)
    with pytest.raises(ValueError, match="singular"):
        mechanics.accelerations(L1, q, qdot)
    with pytest.raises(ValueError, match="singular"):
        mechanics.velocities(L1, q, qdot)
    M, qddot = jax.jit(lambda q, v: (mechanics.mass_matrix(L1, q, v), mechanics.accelerations(L1, q, v)))(
        jnp.zeros(7), qdot
    )
    assert abs(float(jnp.linalg.det(M)) - 6.0) < 1e-12
    assert np.all(np.isfinite(np.asarray(qddot)))


def test_lagrange_dalembert_rolling_disk():
    """Oracle: the controlled vertical disk rolling without slipping (§1.7), derived by
    hand: J φ̈ = u_φ, (I + mR²) θ̈ = u_θ, and the constraint forces are m ẍ = λ₁, m ÿ = λ₂
    with ẍ = R(cos φ θ̈ − sin φ θ̇φ̇), ÿ = R(sin φ θ̈ + cos φ θ̇φ̇)."""
    m, R, I, J = 2.0, 0.7, 0.3, 0.2
    disk = js.RollingDisk(m=m, R=R, I=I, J=J)
    phi, thd, phd = 0.4, 1.3, -0.8
    q = jnp.array([0.1, -0.2, 0.5, phi])
    qdot = jnp.array([R * np.cos(phi) * thd, R * np.sin(phi) * thd, thd, phd])
    u_theta, u_phi = 0.9, -0.4
    force = jnp.array([0.0, 0.0, u_theta, u_phi])
    solve = jax.jit(lambda *a: mechanics.lagrange_dalembert(disk.lagrangian, disk.constraint_forms, *a))
    qddot, lam = solve(q, qdot, force)
    thdd, phdd = u_theta / (I + m * R**2), u_phi / J
    xdd = R * (np.cos(phi) * thdd - np.sin(phi) * thd * phd)
    ydd = R * (np.sin(phi) * thdd + np.cos(phi) * thd * phd)
    np.testing.assert_allclose(qddot, [xdd, ydd, thdd, phdd], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(lam, [m * xdd, m * ydd], rtol=1e-12, atol=1e-14)


def test_constraint_drift_matches_finite_differences():
    """Oracle: Ẇq̇ = d/ds [W(q + s q̇) q̇] at s = 0 by central finite differences (h = 1e-6)."""
    board = js.Snakeboard(js.SnakeboardParams.realistic())
    q = jnp.array([0.3, -0.1, 0.7, 0.2, 0.5])
    qdot = jnp.array([0.4, -0.3, 1.1, 0.6, -0.9])
    h = 1e-6
    fd = (board.constraint_forms(q + h * qdot) @ qdot - board.constraint_forms(q - h * qdot) @ qdot) / (2 * h)
    np.testing.assert_allclose(mechanics.constraint_drift(board.constraint_forms, q, qdot), fd, atol=1e-8)


def test_saddle_point_solve_rank_loss_raises():
    """Oracle: with two equal constraint rows (the snakeboard's W at φ = 90°) the matrix
    [[M, −Wᵀ], [W, 0]] is singular; the solve raises instead of returning a least-squares
    answer. At a regular W the solution satisfies both block equations (residual ≤ 1e-12)."""
    M = jnp.eye(3)
    f = jnp.array([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="singular"):
        mechanics.saddle_point_solve(M, f, jnp.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), jnp.zeros(2))
    A = jnp.array([[1.0, 1.0, 0.0], [0.0, 1.0, -1.0]])
    b = jnp.array([0.5, -0.25])
    x, mu = mechanics.saddle_point_solve(M, f, A, b)
    np.testing.assert_allclose(M @ x, f + A.T @ mu, atol=1e-12)
    np.testing.assert_allclose(A @ x, b, atol=1e-12)


def test_lie_bracket_heisenberg():
    """Oracle: for the Heisenberg fields X₁ = ∂x + y∂z, X₂ = ∂y − x∂z (1.69),
    [X₁, X₂] = −2∂z by hand, so the accessibility rank at depth 2 is 3."""
    X1, X2 = js.Heisenberg().kinematic_fields()
    x = jnp.array([0.3, -1.2, 0.8])
    np.testing.assert_allclose(mechanics.lie_bracket(X1, X2)(x), [0.0, 0.0, -2.0], atol=1e-14)
    assert mechanics.accessibility_rank([X1, X2], x, depth=1) == 2
    assert mechanics.accessibility_rank([X1, X2], x, depth=2) == 3
