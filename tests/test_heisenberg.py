"""The Heisenberg system (thesis §1.8): L = ½|q̇|² (1.68), ż = yẋ − xẏ (1.69)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake.mechanics import lagrange_dalembert
from jaxsnake.simulation import Dynamics

SYSTEM = js.Heisenberg()
RNG = np.random.default_rng(1)


def _closed_form_1_77(q, u):
    """(1.77): (1+x²+y²) ẍ = xy u₂ + (1+x²) u₁, (1+x²+y²) ÿ = xy u₁ + (1+y²) u₂,
    (1+x²+y²) z̈ = y u₁ − x u₂; the multiplier is λ = z̈ (1.73)."""
    x, y, _ = q
    d = 1 + x**2 + y**2
    return (
        np.array([x * y * u[1] + (1 + x**2) * u[0], x * y * u[0] + (1 + y**2) * u[1], y * u[0] - x * u[1]])
        / d
    )


def _consistent_state():
    q = RNG.normal(size=3)
    xd, yd = RNG.normal(size=2)
    return q, np.array([xd, yd, q[1] * xd - q[0] * yd])


def test_lagrange_dalembert_accelerations_equal_1_77():
    """Oracle: (1.77) at random states on the constraint and random torques, through
    `mechanics.lagrange_dalembert` and through simulate's vector field (`Dynamics`)."""
    dyn = Dynamics("nonholonomic", "lagrangian")
    for _ in range(5):
        q, qdot = _consistent_state()
        u = RNG.normal(size=2)
        expected = _closed_form_1_77(q, u)
        qddot, lam = lagrange_dalembert(
            SYSTEM.lagrangian,
            SYSTEM.constraint_forms,
            jnp.asarray(q),
            jnp.asarray(qdot),
            jnp.array([*u, 0.0]),
        )
        np.testing.assert_allclose(qddot, expected, atol=1e-13)
        np.testing.assert_allclose(lam, [expected[2]], atol=1e-13)
        torque = js.Torque(js.ConstantSignal(u))
        y = jnp.concatenate([jnp.asarray(q), jnp.asarray(qdot)])
        ydot = dyn(0.0, y, (SYSTEM, torque, jnp.asarray(1.0)))
        np.testing.assert_allclose(ydot[:3], qdot, atol=1e-15)
        np.testing.assert_allclose(ydot[3:], expected, atol=1e-13)


# Closed loops in the plane as Fourier series with period 2π/ω; the signed (counterclockwise
# positive) area is π Σₖ k (C_xk S_yk − S_xk C_yk).
LOOPS = {
    "ellipse_clockwise": ([[0.0, 0.0], [1.5, 0.0]], [[0.8, 0.0], [0.0, 0.0]]),  # x = 0.8 sin t, y = 1.5 cos t
    "two_harmonic_ccw": ([[1.0, 0.2], [0.0, -0.3]], [[0.0, 0.0], [0.7, 0.4]]),
    "figure_eight": ([[0.0, 0.0], [0.0, 0.0]], [[1.0, 0.0], [0.0, 0.5]]),  # x = sin t, y = ½ sin 2t
}


def _signed_area(cos, sin):
    k = np.arange(1, cos.shape[1] + 1)
    return np.pi * np.sum(k * (cos[0] * sin[1] - sin[0] * cos[1]))


@pytest.mark.parametrize("name", list(LOOPS))
def test_closed_loop_changes_z_by_minus_twice_the_signed_area(name):
    """Oracle: Green's theorem. Along a closed loop in (x, y), ż = yẋ − xẏ gives
    Δz = ∮ (y dx − x dy) = −2·A, with A the signed area (counterclockwise positive): a
    counterclockwise loop lowers z by twice its area, a clockwise one raises it, a
    figure eight (A = 0) returns z. The kinematic system is integrated by prescribing
    (x, y)(t) as the shape of the nonholonomic Heisenberg system (z from the constraint)."""
    cos, sin = (np.asarray(a) for a in LOOPS[name])
    omega = 1.3
    gait = js.FourierGait(omega, cos, sin)
    period = 2 * np.pi / omega
    s, sdot, _ = js.inputs.signal_derivatives(gait, jnp.asarray(0.0))
    qdot0 = jnp.array([0.0, 0.0, s[1] * sdot[0] - s[0] * sdot[1]])  # on the constraint (1.69)
    traj = js.simulate(
        SYSTEM,
        jnp.array([0.0, 0.0, 0.25]),
        qdot0,
        t1=period,
        ts=jnp.linspace(0.0, period, 65),
        model="nonholonomic",
        control=js.PrescribedShape(gait),
        rtol=1e-12,
        atol=1e-12,
    )
    assert traj.status_name == "success"
    area = _signed_area(cos, sin)
    dz = float(traj.q[-1, 2] - traj.q[0, 2])
    np.testing.assert_allclose(dz, -2 * area, atol=1e-9)
    # the loop is closed in (x, y) and the constraint holds along it
    np.testing.assert_allclose(traj.q[-1, :2], traj.q[0, :2], atol=1e-12)
    assert float(jnp.max(jnp.abs(traj.constraint_values()))) <= 1e-9
    if name == "figure_eight":
        assert area == 0.0
    else:
        assert abs(area) > 1.0  # a loop that really changes z
