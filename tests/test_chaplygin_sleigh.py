"""The Chaplygin sleigh (`jaxsnake.ChaplyginSleigh`), a shipped system added as one file
of the systems layer, against its closed-form solution.

Oracle (REFERENCE, "Chaplygin sleigh", derived independently of the code): with v the
forward speed of the knife-edge point and ω = θ̇, v̇ = a ω², ω̇ = −m a v ω / (I + m a²);
the energy E = ½(m v² + (I + m a²) ω²) is conserved, so with V = √(2E/m) and
k = m a V / (I + m a²):

    v(t) = V tanh(k t + c),  c = atanh(v₀ / V),
    ω(t) = ω₀ cosh(c) / cosh(k t + c),
    θ(t) = θ₀ + ω₀ cosh(c) (gd(k t + c) − gd(c)) / k,  gd(x) = 2 atan(tanh(x / 2)).
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js

SLEIGH = js.ChaplyginSleigh(m=2.0, I=0.3, a=0.4)
T1 = 4.0
TS = jnp.linspace(0.0, T1, 41)


def _closed_form(t, v0, w0, theta0):
    m, I, a = 2.0, 0.3, 0.4
    E = 0.5 * (m * v0**2 + (I + m * a**2) * w0**2)
    V = np.sqrt(2 * E / m)
    k = m * a * V / (I + m * a**2)
    c = np.arctanh(v0 / V)
    gd = lambda x: 2 * np.arctan(np.tanh(x / 2))  # noqa: E731
    v = V * np.tanh(k * t + c)
    w = w0 * np.cosh(c) / np.cosh(k * t + c)
    theta = theta0 + w0 * np.cosh(c) * (gd(k * t + c) - gd(c)) / k
    return v, w, theta


@pytest.fixture(scope="module")
def run():
    v0, w0, theta0 = 0.3, 1.5, 0.2
    e, n = np.array([np.cos(theta0), np.sin(theta0)]), np.array([-np.sin(theta0), np.cos(theta0)])
    # the centre moves with v e + a ω n (no sideways slip at the edge behind it)
    qdot0 = jnp.asarray(np.r_[v0 * e + 0.4 * w0 * n, w0])
    traj = js.simulate(
        SLEIGH,
        jnp.array([0.0, 0.0, theta0]),
        qdot0,
        t1=T1,
        ts=TS,
        model="nonholonomic",
        rtol=1e-12,
        atol=1e-12,
    )
    return traj, (v0, w0, theta0)


def test_sleigh_follows_the_closed_form(run):
    """Oracle: the closed forms of the module docstring, to 1e-9."""
    traj, (v0, w0, theta0) = run
    assert traj.status_name == "success"
    q, qdot, t = np.asarray(traj.q), np.asarray(traj.qdot), np.asarray(traj.ts)
    theta = q[:, 2]
    speed = qdot[:, 0] * np.cos(theta) + qdot[:, 1] * np.sin(theta)  # e·Ṗ = e·Ċ
    v, w, th = _closed_form(t, v0, w0, theta0)
    np.testing.assert_allclose(speed, v, rtol=0, atol=1e-9)
    np.testing.assert_allclose(qdot[:, 2], w, rtol=0, atol=1e-9)
    np.testing.assert_allclose(theta, th, rtol=0, atol=1e-9)
    assert speed[-1] > 2 * v0  # the sleigh has sped up: the test is not trivially satisfied


def test_sleigh_conserves_energy_and_keeps_its_constraint(run):
    """Oracles: energy conservation without torques, and the no-slip constraint."""
    traj, _ = run
    E = np.asarray(traj.energy())
    assert np.ptp(E) <= 1e-10 * E[0]
    np.testing.assert_allclose(np.asarray(traj.constraint_values()), 0.0, atol=1e-9)


def test_sleigh_rejects_non_positive_parameters():
    """Oracle: the parameter check names the field."""
    with pytest.raises(ValueError, match="ChaplyginSleigh.a must be positive"):
        js.ChaplyginSleigh(a=0.0)
