"""The vertical rolling disk (thesis §1.3, §1.7) under the nonholonomic model.

Coordinates (x, y, θ, φ): contact point, roll angle θ, heading φ; inputs (u_φ, u_θ).
"""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import jaxsnake as js

M_, R_, I_, J_ = 2.0, 0.5, 0.25, 0.1
DISK = js.RollingDisk(m=M_, R=R_, I=I_, J=J_)
T1 = 10.0
TS = jnp.linspace(0.0, T1, 201)
TOL = dict(rtol=1e-12, atol=1e-12)


def _simulate(q0, qdot0, gait, inputs="torque"):
    inp = js.Torque(gait) if inputs == "torque" else js.PrescribedShape(gait)
    return js.simulate(DISK, q0, qdot0, t1=T1, ts=TS, model="nonholonomic", control=inp, **TOL)


def _sine_response(A, w, p, inertia, t):
    """Closed form of inertia·s̈ = A sin(w t + p) with s(0) = s'(0) = 0 (w > 0), or of a
    constant torque A sin p (w = 0)."""
    if w == 0.0:
        return 0.5 * A * np.sin(p) * t**2 / inertia, A * np.sin(p) * t / inertia
    s = A / (inertia * w) * (t * np.cos(p) - (np.sin(w * t + p) - np.sin(p)) / w)
    sdot = A / (inertia * w) * (np.cos(p) - np.cos(w * t + p))
    return s, sdot


def test_free_motion_is_the_circle_1_60_to_1_67():
    """Oracle: (1.60)–(1.67): φ = Wt + φ₀, θ = Ωt + θ₀, x = (RΩ/W) sin(Wt + φ₀) + x₀,
    y = −(RΩ/W) cos(Wt + φ₀) + y₀ (both signs checked: ẋ = RΩ cos φ, ẏ = RΩ sin φ (1.21)),
    to 1e-9 over 10 s."""
    Om, W, phi0, th0, xa, ya = 1.3, 0.7, 0.4, -0.2, 0.5, -1.0
    q0 = jnp.array([xa, ya, th0, phi0])
    qdot0 = jnp.array([R_ * Om * np.cos(phi0), R_ * Om * np.sin(phi0), Om, W])
    traj = _simulate(q0, qdot0, js.SinusoidalGait([0.0, 0.0], [1.0, 1.0], [0.0, 0.0]))
    assert traj.status_name == "success"
    t = np.asarray(TS)
    x0 = xa - R_ * Om / W * np.sin(phi0)
    y0 = ya + R_ * Om / W * np.cos(phi0)
    expected = np.stack(
        [
            R_ * Om / W * np.sin(W * t + phi0) + x0,
            -R_ * Om / W * np.cos(W * t + phi0) + y0,
            Om * t + th0,
            W * t + phi0,
        ],
        axis=1,
    )
    np.testing.assert_allclose(traj.q, expected, atol=1e-9, rtol=0)
    # the contact point moves on the circle of radius RΩ/W about (x₀, y₀)
    radius = np.hypot(traj.q[:, 0] - x0, traj.q[:, 1] - y0)
    np.testing.assert_allclose(radius, R_ * Om / W, atol=1e-9)
    assert float(jnp.max(jnp.abs(traj.constraint_values()))) <= 1e-9


def _controlled_oracle(q0, qdot0, gait, t):
    """(1.54)–(1.57): J φ̈ = u_φ, (I + mR²) θ̈ = u_θ in closed form; x, y by integrating the
    constraints ẋ = R cos φ θ̇, ẏ = R sin φ θ̇ with scipy (rtol 1e-13)."""
    A, w, p = (np.asarray(v) for v in (gait.amplitude, gait.omega, gait.phase))

    def shape(t):
        dphi, dphidot = _sine_response(A[0], w[0], p[0], J_, t)
        dth, dthdot = _sine_response(A[1], w[1], p[1], I_ + M_ * R_**2, t)
        phi = q0[3] + qdot0[3] * t + dphi
        theta = q0[2] + qdot0[2] * t + dth
        return theta, phi, qdot0[2] + dthdot, qdot0[3] + dphidot

    def rhs(t, z):
        _, phi, thdot, _ = shape(t)
        return [R_ * np.cos(phi) * thdot, R_ * np.sin(phi) * thdot]

    sol = solve_ivp(rhs, (0, t[-1]), [q0[0], q0[1]], t_eval=t, rtol=1e-13, atol=1e-13, method="DOP853")
    theta, phi, thdot, phidot = shape(t)
    return np.stack([sol.y[0], sol.y[1], theta, phi], axis=1), thdot, phidot


@pytest.mark.parametrize(
    "gait",
    [
        # constant steering torque (ω = 0, phase π/2) and a sinusoidal roll torque
        js.SinusoidalGait([0.05, 0.4], [0.0, 1.1], [np.pi / 2, 0.3]),
        # two sinusoids
        js.SinusoidalGait([0.2, -0.3], [0.9, 2.0], [0.1, -0.5]),
    ],
)
def test_controlled_disk_1_54_to_1_57(gait):
    """Oracle: (1.54)–(1.57) with the torques integrated in closed form and x, y by
    scipy; the multipliers against (1.51)–(1.52): λ₁ = mR(−sin φ φ̇ θ̇ + cos φ θ̈),
    λ₂ = mR(cos φ φ̇ θ̇ + sin φ θ̈)."""
    q0 = np.array([0.1, 0.2, 0.0, 0.3])
    Om = 0.8
    qdot0 = np.array([R_ * Om * np.cos(0.3), R_ * Om * np.sin(0.3), Om, -0.2])
    traj = _simulate(jnp.asarray(q0), jnp.asarray(qdot0), gait)
    assert traj.status_name == "success"
    t = np.asarray(TS)
    expected, thdot, phidot = _controlled_oracle(q0, qdot0, gait, t)
    np.testing.assert_allclose(traj.q, expected, atol=1e-9, rtol=0)
    u = np.asarray(gait(jnp.asarray(t)[:, None]))  # (T, 2): u_φ, u_θ
    thddot = u[:, 1] / (I_ + M_ * R_**2)
    phi = expected[:, 3]
    lam1 = M_ * R_ * (-np.sin(phi) * phidot * thdot + np.cos(phi) * thddot)
    lam2 = M_ * R_ * (np.cos(phi) * phidot * thdot + np.sin(phi) * thddot)
    np.testing.assert_allclose(traj.multipliers, np.stack([lam1, lam2], axis=1), atol=1e-8)
    assert float(jnp.max(jnp.abs(traj.constraint_values()))) <= 1e-9


def test_prescribed_roll_and_steer_report_the_torques_1_54_1_55():
    """Oracle: with φ(t), θ(t) prescribed, the reported torques are u_φ = J φ̈ (1.54) and
    u_θ = (I + mR²) θ̈ (1.55); x, y follow the constraints (scipy quadrature)."""
    gait = js.SinusoidalGait([0.6, 2.0], [0.8, 0.5], [0.2, 0.0])
    t = np.asarray(TS)
    A, w, p = (np.asarray(v) for v in (gait.amplitude, gait.omega, gait.phase))
    # simulate puts θ, φ on the prescribed motion; ẋ, ẏ must agree with θ̇(0) (1.21)
    phi0, thdot0 = A[0] * np.sin(p[0]), A[1] * w[1] * np.cos(p[1])
    qdot0 = jnp.array([R_ * np.cos(phi0) * thdot0, R_ * np.sin(phi0) * thdot0, 0.0, 0.0])
    traj = _simulate(jnp.zeros(4), qdot0, gait, inputs="shape")
    assert traj.status_name == "success"
    s = A * np.sin(w * t[:, None] + p)
    sddot = -(w**2) * s
    np.testing.assert_allclose(traj.torques[:, 0], J_ * sddot[:, 0], atol=1e-9)
    np.testing.assert_allclose(traj.torques[:, 1], (I_ + M_ * R_**2) * sddot[:, 1], atol=1e-9)

    def rhs(t, z):
        phi = A[0] * np.sin(w[0] * t + p[0])
        thdot = A[1] * w[1] * np.cos(w[1] * t + p[1])
        return [R_ * np.cos(phi) * thdot, R_ * np.sin(phi) * thdot]

    sol = solve_ivp(rhs, (0, t[-1]), [0.0, 0.0], t_eval=t, rtol=1e-13, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(traj.q[:, :2], sol.y.T, atol=1e-9)
