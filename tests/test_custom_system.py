"""A system the package does not ship, defined in a few lines: the knife edge (a skate).

q = (x, y, θ), L = ½m(ẋ² + ẏ²) + ½Iθ̇², no sideways slip: −sin θ ẋ + cos θ ẏ = 0,
steering torque on θ. This is the README's example.
"""

from typing import ClassVar

import jax.numpy as jnp
import numpy as np
from scipy.special import fresnel

import jaxsnake as js
from jaxsnake import controllability


class KnifeEdge(js.AbstractSystem):
    m: float = 2.0
    I: float = 0.5  # noqa: E741

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    inputs: ClassVar[tuple[str, ...]] = ("theta",)
    cyclic_coordinates: ClassVar[tuple[str, ...]] = ("x", "y")

    def lagrangian(self, q, qdot):
        return 0.5 * self.m * (qdot[0] ** 2 + qdot[1] ** 2) + 0.5 * self.I * qdot[2] ** 2

    def constraint_forms(self, q):
        theta = q[2]
        return jnp.stack([-jnp.sin(theta), jnp.cos(theta), jnp.zeros_like(theta)])[None, :]


SKATE = KnifeEdge()
T1 = 6.0
TS = jnp.linspace(0.0, T1, 121)


def _run(q0, v, thetadot, torque):
    qdot0 = jnp.array([v * np.cos(q0[2]), v * np.sin(q0[2]), thetadot])
    return js.simulate(
        SKATE,
        jnp.asarray(q0),
        qdot0,
        t1=T1,
        ts=TS,
        model="nonholonomic",
        control=js.Torque(js.ConstantSignal([torque])),
        rtol=1e-12,
        atol=1e-12,
    )


def test_constant_turning_rate_traces_a_circle():
    """Oracle: with no torque Iθ̈ = 0 and m v̇ = 0 (the constraint force is sideways), so
    θ = θ₀ + Ωt and the skate runs on the circle of radius v/Ω about
    (x₀ − (v/Ω) sin θ₀, y₀ + (v/Ω) cos θ₀): x = x_c + (v/Ω) sin θ, y = y_c − (v/Ω) cos θ."""
    q0, v, Om = np.array([0.3, -0.4, 0.2]), 1.5, 0.8
    traj = _run(q0, v, Om, 0.0)
    assert traj.status_name == "success"
    t = np.asarray(TS)
    theta = q0[2] + Om * t
    rho = v / Om
    xc, yc = q0[0] - rho * np.sin(q0[2]), q0[1] + rho * np.cos(q0[2])
    expected = np.stack([xc + rho * np.sin(theta), yc - rho * np.cos(theta), theta], axis=1)
    np.testing.assert_allclose(traj.q, expected, atol=1e-9, rtol=0)
    # the multiplier is the centripetal force m v Ω along the normal (−sin θ, cos θ)
    np.testing.assert_allclose(traj.multipliers[:, 0], SKATE.m * v * Om, atol=1e-9)


def test_constant_torque_traces_a_clothoid():
    """Oracle: a constant torque u gives θ = ½(u/I)t² with constant speed v, so
    x + iy = v ∫₀ᵗ e^{iθ(s)} ds, the Euler spiral: with a = u/I and z = t√(a/π),
    x = v√(π/a) C(z), y = v√(π/a) S(z) (scipy's Fresnel integrals)."""
    v, u = 0.9, 0.2
    traj = _run(np.zeros(3), v, 0.0, u)
    assert traj.status_name == "success"
    a = u / SKATE.I
    S, C = fresnel(np.asarray(TS) * np.sqrt(a / np.pi))
    scale = v * np.sqrt(np.pi / a)
    np.testing.assert_allclose(traj.q[:, 0], scale * C, atol=1e-9)
    np.testing.assert_allclose(traj.q[:, 1], scale * S, atol=1e-9)
    np.testing.assert_allclose(traj.q[:, 2], 0.5 * a * np.asarray(TS) ** 2, atol=1e-9)
    np.testing.assert_allclose(
        traj.energy(), 0.5 * SKATE.m * v**2 + 0.5 * SKATE.I * (a * np.asarray(TS)) ** 2, rtol=1e-9
    )


def test_knife_edge_is_controllable():
    """Oracle: the generic ker W fields span 2 directions; with forward motion f =
    cos θ ∂x + sin θ ∂y and ∂θ, [∂θ, f] = −sin θ ∂x + cos θ ∂y is the sideways direction,
    so the ranks by depth are (2, 3)."""
    q = jnp.array([0.1, 0.2, 0.7])
    assert controllability.rank_by_depth(SKATE, q, 2) == (2, 3)
    np.testing.assert_allclose(
        controllability.bracket_at(
            lambda q: jnp.zeros(3).at[2].set(1.0),
            lambda q: jnp.stack([jnp.cos(q[2]), jnp.sin(q[2]), 0.0 * q[2]]),
            q,
        ),
        [-np.sin(0.7), np.cos(0.7), 0.0],
        atol=1e-15,
    )
