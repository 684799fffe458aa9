"""jaxsnake.simulate: both formulations of L₁, singular stops, bad input, jit/vmap/grad.

Compilations are shared: every extended run uses 501 output times and the default
controller, so one compiled Lagrangian and one Hamiltonian solve serve all tests here (and
tests/test_thesis.py, tests/test_trajectory.py).
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import closed_form_rhs
from scipy.integrate import solve_ivp

import jaxsnake as js
from jaxsnake.simulation._events import RANK_CLASSIFICATION

TS = jnp.linspace(0.0, 10.0, 501)
C = dict(c1=1.0, c2=1.0, c4=1.0, c6=1.0, c7=1.0)


def _run(params, formulation="lagrangian", t1=10.0, **init):
    q0, qdot0, p0 = js.initial_state_from_momenta(params, **init)
    ts = TS * (t1 / 10.0)
    if formulation == "hamiltonian":
        return js.simulate(params, q0, p0=p0, t1=t1, ts=ts, formulation="hamiltonian")
    return js.simulate(params, q0, qdot0, t1=t1, ts=ts)


@pytest.fixture(scope="module")
def thesis():
    """The thesis example (2.25) with φ₀ = 0.2 rad, θ̇₀ = φ̇₀ = 0, both formulations."""
    params = js.SnakeboardParams.thesis()
    return _run(params, "lagrangian", phi=0.2), _run(params, "hamiltonian", phi=0.2)


def test_formulations_agree(thesis):
    """Oracle: the second formulation. Euler–Lagrange (2.10) and Hamilton (2.29) solutions
    of the thesis example agree to ≤ 1e-8 on [0, 10] (measured ~5e-9), in q and in q̇."""
    lag, ham = thesis
    assert lag.status_name == ham.status_name == "success"
    assert float(jnp.max(jnp.abs(lag.q - ham.q))) <= 1e-8
    assert float(jnp.max(jnp.abs(lag.qdot - ham.qdot))) <= 1e-8
    assert float(jnp.max(jnp.abs(lag.p - ham.p))) <= 1e-8


def test_conservation_laws(thesis):
    """Oracles: conservation laws. H (2.28) is constant, p₁, p₂, p₄, p₆, p₇ equal the c's
    (2.30), and G₁ ≡ c₆, G₂ ≡ c₇ (p₆ = G₁, p₇ = G₂ by (2.34)–(2.35)), each to ≤ 1e-8."""
    for traj in thesis:
        E = np.asarray(traj.energy())
        assert np.max(np.abs(E - E[0])) <= 1e-8
        assert traj.cyclic_names == ("x", "y", "psi", "lambda1", "lambda2")
        np.testing.assert_allclose(traj.cyclic_momenta(), np.ones((501, 5)), rtol=0, atol=1e-8)
        np.testing.assert_allclose(traj.constraint_values(), np.ones((501, 2)), rtol=0, atol=1e-8)


def test_through_phi_zero():
    """Oracles: the Hamiltonian formulation and the conservation laws on a trajectory that
    crosses φ = 0 (φ₀ = 0.2, φ̇₀ = −1), where the closed forms (2.38)–(2.45) are singular
    but L₁'s mass matrix is regular (det a = 6): no stop, no NaN, formulations agree
    ≤ 1e-7, energy drift ≤ 1e-7 (measured ~1e-8), G ≡ c to ≤ 1e-8."""
    params = js.SnakeboardParams.thesis()
    lag = _run(params, "lagrangian", phi=0.2, phidot=-1.0)
    ham = _run(params, "hamiltonian", phi=0.2, phidot=-1.0)
    phi = np.asarray(lag.coordinate("phi"))
    assert lag.status_name == ham.status_name == "success"
    assert phi.min() < -0.1 and phi.max() > 0.1 and np.sum(np.diff(np.sign(phi)) != 0) >= 2
    assert np.all(np.isfinite(np.asarray(lag.q)))
    assert float(jnp.max(jnp.abs(lag.q - ham.q))) <= 1e-7
    E = np.asarray(lag.energy())
    assert np.max(np.abs(E - E[0])) <= 1e-7
    np.testing.assert_allclose(lag.constraint_values(), 1.0, rtol=0, atol=1e-8)


@pytest.mark.parametrize("formulation", ["lagrangian", "hamiltonian"])
def test_stop_at_singular_mass_matrix(formulation):
    """Oracle: with all c's = 0, θ̇₀ = 0 every velocity but φ̇ vanishes and λ̇ = 0, so φ̈ = 0
    and φ = 0.9 + 0.5 t exactly; det a = 0 at φ = 60° (2.27), reached at
    t* = (π/3 − 0.9)/0.5. The run stops there with status singular_mass_matrix,
    |t_stop − t*| ≤ 1e-6, no NaN before the stop, NaN after it. The status reads the rank
    indicator alone: at the stop the matrix indicator is its tolerance (≤ 1e-6) and the
    rank indicator cos φ = cos 60° = 1/2, far above `RANK_CLASSIFICATION`."""
    params = js.SnakeboardParams.thesis()
    zero = {k: 0.0 for k in C}
    traj = _run(params, formulation, phi=0.9, phidot=0.5, **zero)
    t_star = (np.pi / 3 - 0.9) / 0.5
    assert traj.status_name == "singular_mass_matrix"
    assert abs(float(traj.t_stop) - t_star) <= 1e-6
    ts, valid, q = np.asarray(traj.ts), np.asarray(traj.valid), np.asarray(traj.q)
    np.testing.assert_array_equal(valid, ts <= float(traj.t_stop))
    assert np.all(np.isfinite(q[valid])) and np.all(np.isnan(q[~valid]))
    np.testing.assert_allclose(q[valid, 4], 0.9 + 0.5 * ts[valid], rtol=0, atol=1e-12)
    assert abs(float(traj.q_final[4]) - np.pi / 3) <= 1e-6
    rank, matrix = js.simulation.singularity_indicators(js.Snakeboard(params), traj.q_final)
    assert abs(float(matrix)) <= 1e-6
    np.testing.assert_allclose(float(rank), 0.5, atol=1e-6)


def test_nonholonomic_stops_at_constraint_rank_loss():
    """Oracle: for the Lagrange–d'Alembert board the φ-equation is 2J₁φ̈ = 0 (neither L nor
    W involves φ̇ or φ), so φ = 1.4 + t; the constraints lose rank at φ = 90°, reached at
    t* = π/2 − 1.4. The run stops with status constraint_rank_loss within 1e-3 s of t*
    (the det K margin is met just before), and W q̇ = 0 holds to ≤ 1e-8 before the stop.
    There the rank indicator cos φ is below `RANK_CLASSIFICATION` (1e-3), which the status
    reads."""
    params = js.SnakeboardParams.realistic()
    q0 = jnp.array([0.0, 0.0, 0.0, 0.0, 1.4])
    qdot0 = jnp.array([0.0, 0.0, 0.0, 0.0, 1.0])
    traj = js.simulate(params, q0, qdot0, t1=10.0, ts=TS, model="nonholonomic")
    t_star = np.pi / 2 - 1.4
    assert traj.status_name == "constraint_rank_loss"
    assert abs(float(traj.t_stop) - t_star) <= 1e-3
    valid = np.asarray(traj.valid)
    ts, q = np.asarray(traj.ts), np.asarray(traj.q)
    np.testing.assert_allclose(q[valid, 4], 1.4 + ts[valid], rtol=0, atol=1e-10)
    np.testing.assert_allclose(np.asarray(traj.constraint_values())[valid], 0.0, atol=1e-8)
    assert abs(np.degrees(float(traj.q_final[4])) - 90.0) < 0.1
    rank, _ = js.simulation.singularity_indicators(js.Snakeboard(params), traj.q_final)
    assert abs(float(rank)) < RANK_CLASSIFICATION
    np.testing.assert_allclose(float(rank), np.cos(float(traj.q_final[4])), rtol=1e-12)


Q0 = np.zeros(7)
V0 = np.r_[0.0, 1.0, 0.0, 1.0, 0.0, -3.5, 1.5]


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(q0=np.zeros(6), qdot0=V0), "q0 must be a vector of length"),
        (dict(q0=Q0, qdot0=np.zeros(3)), "qdot0 must be a vector of length"),
        (dict(q0=np.r_[np.nan, Q0[1:]], qdot0=V0), "q0 contains NaN or inf"),
        (dict(q0=Q0, qdot0=np.r_[np.inf, V0[1:]]), "qdot0 contains NaN or inf"),
        (dict(q0=Q0, p0=np.r_[V0[:-1], np.nan], formulation="hamiltonian"), "p0 contains NaN or inf"),
        (dict(q0=Q0, qdot0=V0, t1=0.0), "t1 must be greater than t0"),
        (dict(q0=Q0, qdot0=V0, t0=2.0, t1=1.0), "t1 must be greater than t0"),
        (dict(q0=Q0, qdot0=V0, ts=np.linspace(0.0, 1.5, 5)), r"must lie in \[t0, t1\]"),
        (dict(q0=Q0, qdot0=V0, ts=np.linspace(-0.5, 1.0, 5)), r"must lie in \[t0, t1\]"),
        (dict(q0=Q0, qdot0=V0, ts=np.array([0.0, 0.5, 0.4, 1.0])), "strictly increasing"),
        (dict(q0=Q0, qdot0=V0, ts=np.array([0.0, 0.5, 0.5, 1.0])), "strictly increasing"),
        (dict(q0=Q0, qdot0=V0, rtol=0.0), "rtol must be positive"),
        (dict(q0=Q0, qdot0=V0, atol=-1e-9), "atol must be positive"),
        (dict(q0=Q0, qdot0=V0, rtol=np.nan), "rtol must be positive"),
        (dict(q0=Q0, qdot0=V0, model="vakonomic"), "model must be one of"),
        (dict(q0=Q0, qdot0=V0, formulation="newtonian"), "formulation must be one of"),
        (dict(q0=Q0), "give the initial velocities"),
        (
            dict(q0=Q0[:5], qdot0=V0[:5], model="nonholonomic", formulation="hamiltonian"),
            "extended model only",
        ),
        (dict(q0=Q0[:5], qdot0=np.r_[0.0, 1.0, 0, 0, 0], model="nonholonomic"), "violates the constraints"),
        (dict(q0=np.r_[0, 0, 0, 0, np.pi / 3, 0, 0], qdot0=V0), "initial configuration is singular"),
    ],
)
def test_bad_input_raises(kwargs, match):
    """Oracle: each bad input's ValueError message names the problem (issue 2 §4)."""
    kwargs = dict(t1=1.0) | kwargs
    with pytest.raises(ValueError, match=match):
        js.simulate(js.SnakeboardParams.thesis(), **kwargs)


def test_unknown_system_type_raises():
    """Oracle: the message names the accepted types."""
    with pytest.raises(ValueError, match="AbstractSystem or SnakeboardParams"):
        js.simulate(object(), Q0, V0, t1=1.0)


def _x_end(phi0, m, t1=1.0):
    """x(t1) of the thesis board with mass m from φ₀ (c's = 1, θ̇₀ = φ̇₀ = 0)."""
    params = js.SnakeboardParams(m=m, r=0.5, J0=1.0, J1=1.0)
    q0, qdot0, _ = js.initial_state_from_momenta(params, phi=phi0)
    traj = js.simulate(params, q0, qdot0, t1=t1, ts=TS * (t1 / 10.0))
    return traj.q_final[0]


PHIS = np.array([0.2, 0.3, 0.45])


@pytest.fixture(scope="module")
def batched():
    """x(1) and its gradient in (φ₀, m) for three φ₀'s, by one `jax.jit(jax.vmap(
    jax.value_and_grad(...)))` through `simulate` (a single compilation)."""
    fn = jax.jit(jax.vmap(jax.value_and_grad(_x_end, argnums=(0, 1)), in_axes=(0, None)))
    x, (g_phi, g_m) = fn(jnp.asarray(PHIS), 3.0)
    return np.asarray(x), np.asarray(g_phi), np.asarray(g_m)


def test_jit_vmap_over_initial_conditions(batched):
    """Oracles: a Python loop of eager runs (≤ 1e-10), and the thesis's closed forms
    (2.38)–(2.45) integrated by scipy (DOP853, rtol = atol = 1e-12) (≤ 1e-8): x(1) for
    three initial φ's, computed under `jax.jit(jax.vmap(...))`."""
    x = batched[0]
    loop = np.array([float(_x_end(ph, 3.0)) for ph in PHIS])
    np.testing.assert_allclose(x, loop, rtol=0, atol=1e-10)
    rhs = closed_form_rhs(3.0, 0.5, 1.0, 1.0, (1.0, 1.0, 1.0, 1.0, 1.0))
    for ph, xi in zip(PHIS, x, strict=True):
        sol = solve_ivp(
            rhs, (0.0, 1.0), [0, ph, 0, 0, 0, 0, 0, 0, 0], method="DOP853", rtol=1e-12, atol=1e-12
        )
        assert abs(sol.y[4, -1] - xi) <= 1e-8


def test_grad_matches_central_differences(batched):
    """Oracle: central finite differences (h = 1e-5, eager runs) of x(t1 = 1) with respect
    to the initial φ₀ and the parameter m (a `SnakeboardParams` field); `jax.grad` through
    `simulate` (the default RecursiveCheckpointAdjoint) agrees to relative error ≤ 1e-6
    (measured ~1e-9)."""
    _, g_phi, g_m = batched
    m, h = 3.0, 1e-5
    for i in (0, 2):
        phi0 = PHIS[i]
        fd_phi = (float(_x_end(phi0 + h, m)) - float(_x_end(phi0 - h, m))) / (2 * h)
        fd_m = (float(_x_end(phi0, m + h)) - float(_x_end(phi0, m - h))) / (2 * h)
        assert abs(g_phi[i] - fd_phi) <= 1e-6 * abs(fd_phi)
        assert abs(g_m[i] - fd_m) <= 1e-6 * abs(fd_m)
        assert abs(fd_phi) > 0.1 and abs(fd_m) > 1e-3  # the derivatives are not trivially zero
