"""Güler's complete Hamilton–Jacobi system integrated along t (`jaxsnake.simulation`), on the
shipped examples, each against an independent oracle (named in each docstring)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import quad

import jaxsnake as js
from jaxsnake import mechanics, systems
from jaxsnake.simulation import integrate_guler

TOL = dict(rtol=1e-12, atol=1e-12)
T1 = 1.0
TS = jnp.linspace(0.0, T1, 11)


def run(system):
    q, qdot = system.initial_state()
    g = mechanics.guler_system(system.lagrangian, q, qdot)
    return system, g, integrate_guler(g, q, t1=T1, ts=TS, times=system.times, **TOL)


@pytest.fixture(scope="module")
def landau():
    return run(systems.Landau(B=2.0, k=1.0))


@pytest.fixture(scope="module")
def gauge():
    return run(systems.Gauge())


@pytest.fixture(scope="module")
def disk():
    return run(systems.DiskMu())


@pytest.fixture(scope="module")
def board():
    return run(systems.SnakeboardMu(systems.SnakeboardParams.thesis()))


def test_landau_circle_at_rate_k_over_B(landau):
    """Oracle: the Euler–Lagrange equations ẋ = −(k/B)y, ẏ = (k/B)x (REFERENCE): from
    (1, 0), x = cos(kt/B), y = sin(kt/B), to 1e-10; on the circle L = (B/2)ω − k/2 = 0, so
    z = ∫L dt = 0 (≤ 1e-10); dt_x/dt = −(k/B) y (≤ 1e-10)."""
    _, _, tr = landau
    assert int(tr.result) == 0
    w = 1.0 / 2.0
    ts = np.asarray(tr.ts)
    np.testing.assert_allclose(tr.q, np.stack([np.cos(w * ts), np.sin(w * ts)], 1), atol=1e-10)
    np.testing.assert_allclose(tr.z, 0.0, atol=1e-10)
    np.testing.assert_allclose(tr.time_velocities[:, 0], -w * np.sin(w * ts), atol=1e-10)


def test_gauge_follows_the_given_time_by_quadrature(gauge):
    """Oracle: q̇₁ = q₂ (REFERENCE) with the user's q₂(t) = sin t: q₁(t) = ∫₀ᵗ sin s ds by
    scipy's quad (≤ 1e-10); q₂ = sin t; p₁ = p₂ = 0 and z = ∫½(q̇₁ − q₂)² dt = 0 (≤ 1e-12)."""
    _, _, tr = gauge
    assert int(tr.result) == 0
    quadrature = np.array([quad(np.sin, 0.0, float(t), epsabs=1e-14)[0] for t in tr.ts])
    np.testing.assert_allclose(tr.q[:, 0], quadrature, atol=1e-10)
    np.testing.assert_allclose(tr.q[:, 1], np.sin(np.asarray(tr.ts)), atol=1e-14)
    np.testing.assert_allclose(tr.p, 0.0, atol=1e-12)
    np.testing.assert_allclose(tr.z, 0.0, atol=1e-12)


def test_snakeboard_mu_equals_extended_model(board):
    """Oracle: `js.simulate` of L₁ (2.8), c₆ = c₇ = 0, from the same state: q equal and μ = λ̇
    (REFERENCE: L_μ's solutions are L₁'s with c₆ = c₇ = 0), to 1e-8; the secondary
    constraints G₁ = G₂ = 0 hold (≤ 1e-9); z = ∫L dt = E₀ t since L = T = E on G = 0."""
    s, g, tr = board
    assert [len(x.indices) for x in g.generations] == [2, 2]
    assert g.fixed_times == (0, 1) and g.classes.rank == 4
    q1, qd1, _ = s.extended_state()
    ref = js.simulate(s.params, q1, qd1, t1=T1, ts=TS, model="extended", **TOL)
    np.testing.assert_allclose(tr.q[:, :5], ref.q[:, :5], atol=1e-8)
    np.testing.assert_allclose(tr.q[:, 5:], ref.qdot[:, 5:], atol=1e-8)
    np.testing.assert_allclose(tr.constraints, 0.0, atol=1e-9)
    q, qdot = s.initial_state()
    E0 = float(mechanics.energy(s.lagrangian, q, qdot))
    np.testing.assert_allclose(tr.z, E0 * np.asarray(tr.ts), atol=1e-8)


@pytest.mark.slow
def test_snakeboard_mu_equals_extended_model_realistic():
    """Oracle: as above, for the realistic board (REFERENCE: m = 6, J = 0.06, J₀ = 0.167,
    J₁ = 0.00167, r = 0.3), to 1e-8."""
    s, _, tr = run(systems.SnakeboardMu(systems.SnakeboardParams.realistic()))
    q1, qd1, _ = s.extended_state()
    ref = js.simulate(s.params, q1, qd1, t1=T1, ts=TS, model="extended", **TOL)
    np.testing.assert_allclose(tr.q[:, :5], ref.q[:, :5], atol=1e-8)
    np.testing.assert_allclose(tr.q[:, 5:], ref.qdot[:, 5:], atol=1e-8)


def test_variational_disk_closed_forms(disk):
    """Oracles: the thesis's (1.27)–(1.35) along the solution of (1.26), to 1e-9:
    μ₁ = A − mRθ̇ cos φ and μ₂ = B − mRθ̇ sin φ with A = μ₁(0) + mẋ(0), B = μ₂(0) + mẏ(0)
    (the integrals of (1.27)–(1.28)); (I + mR²)θ̈ = Rφ̇(B cos φ − A sin φ) + u_θ (1.35);
    Jφ̈ − μ₁Rθ̇ sin φ + μ₂Rθ̇ cos φ = u_φ (1.29); the constraints (1.31). And (1.34) as
    printed, μ̇₁ = A − mRθ̇ cos φ, fails by more than 0.01: it is a typo for μ₁."""
    s, g, tr = disk
    assert [len(x.indices) for x in g.generations] == [2, 2] and g.fixed_times == (0, 1)
    m, R, I, J, uth, uph = (float(v) for v in (s.m, s.R, s.I, s.J, s.u_theta, s.u_phi))

    def flow(q, p):
        v = g.time_velocities(q, p)
        dq, dp, _ = g.total_differentials(q, p, v)
        return dq, dp

    @jax.jit
    def kinematics(q, p):
        dq, dp = flow(q, p)
        _, (ddq, _) = jax.jvp(flow, (q, p), (dq, dp))
        return dq, ddq

    dq, ddq = jax.vmap(kinematics)(tr.q, tr.p)
    q, dq, ddq = np.asarray(tr.q), np.asarray(dq), np.asarray(ddq)
    th_d, ph, ph_d = dq[:, 2], q[:, 3], dq[:, 3]
    mu1, mu2 = q[:, 4], q[:, 5]
    A = mu1[0] + m * dq[0, 0]
    Bc = mu2[0] + m * dq[0, 1]
    np.testing.assert_allclose(mu1, A - m * R * th_d * np.cos(ph), atol=1e-9)
    np.testing.assert_allclose(mu2, Bc - m * R * th_d * np.sin(ph), atol=1e-9)
    rhs = R * ph_d * (Bc * np.cos(ph) - A * np.sin(ph)) + uth
    np.testing.assert_allclose((I + m * R**2) * ddq[:, 2], rhs, atol=1e-9)
    lhs = J * ddq[:, 3] - mu1 * R * th_d * np.sin(ph) + mu2 * R * th_d * np.cos(ph)
    np.testing.assert_allclose(lhs, uph, atol=1e-9)
    np.testing.assert_allclose(dq[:, 0], R * np.cos(ph) * th_d, atol=1e-9)
    np.testing.assert_allclose(dq[:, 1], R * np.sin(ph) * th_d, atol=1e-9)
    mu1_dot = np.asarray(tr.time_velocities[:, 0])
    assert np.max(np.abs(mu1_dot - (A - m * R * th_d * np.cos(ph)))) > 1e-2


def test_regular_case_is_hamiltons_route_of_simulate():
    """Oracle: for the thesis's L₁ (2.8) with (2.25) (rank 7, no constraints), Güler's
    equations are Hamilton's (2.29): `js.simulate(..., formulation="hamiltonian")` from the
    same (q, p), q and p equal to 1e-8."""
    params = systems.SnakeboardParams.thesis()
    q, qdot, p = systems.initial_state_from_momenta(params)
    L1 = systems.extended_lagrangian(params)
    g = mechanics.guler_system(L1, q, qdot)
    assert g.hessian.rank == 7 and g.num_constraints == 0
    tr = integrate_guler(g, q, p, t1=T1, ts=TS, **TOL)
    ref = js.simulate(params, q, qdot, t1=T1, ts=TS, formulation="hamiltonian", **TOL)
    np.testing.assert_allclose(tr.q, ref.q, atol=1e-8)
    np.testing.assert_allclose(tr.p, ref.p, atol=1e-8)


def test_integration_bad_inputs(gauge, landau):
    """Oracle: the documented errors — gauge times missing, a state off the constraint
    surface (p₁ = 1 violates the secondary p₁ ≈ 0), a non-finite state, t1 ≤ t0, output
    times not increasing or outside [t0, t1]."""
    s, g, _ = gauge
    q, _ = s.initial_state()
    with pytest.raises(ValueError, match="gauge"):
        integrate_guler(g, q, t1=1.0)
    with pytest.raises(ValueError, match="violates the constraints"):
        integrate_guler(g, q, jnp.array([1.0, 0.0]), t1=1.0, times=s.times)
    _, gl, _ = landau
    with pytest.raises(ValueError, match="not finite"):
        integrate_guler(gl, jnp.array([jnp.inf, 0.0]), t1=1.0)
    with pytest.raises(ValueError, match="greater than t0"):
        integrate_guler(gl, jnp.array([1.0, 0.0]), t1=0.0)
    with pytest.raises(ValueError, match="strictly increasing"):
        integrate_guler(gl, jnp.array([1.0, 0.0]), t1=1.0, ts=jnp.array([0.0, 0.5, 0.25]))
    with pytest.raises(ValueError, match=r"must lie in \[t0, t1\]"):
        integrate_guler(gl, jnp.array([1.0, 0.0]), t1=1.0, ts=jnp.array([0.0, 2.0]))
