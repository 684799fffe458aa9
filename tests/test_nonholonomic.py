"""The snakeboard under the nonholonomic (Lagrange–d'Alembert) model (1.47), (3.1), and
the extended model L₁ (2.8) against it.

All snakeboard runs share one output grid length (257) and tolerances (1e-12) so that
each (model, input type) configuration compiles once for the whole file.
"""

import jax.numpy as jnp
import numpy as np
import pytest
from _snakeboard_runs import REALISTIC, STUDY, TOL
from _snakeboard_runs import run as _run
from scipy.integrate import romb, solve_ivp

import jaxsnake as js


def _rolling_state(params, x, y, theta, psi, phi, v, psidot, phidot):
    """A state on the constraints: body velocity (v, 0), θ̇ = −v tan φ / r (from (2.2)–(2.3):
    their sum gives zero lateral velocity, their difference θ̇ = −v tan φ / r)."""
    r = float(params.r)
    q = jnp.array([x, y, theta, psi, phi])
    qdot = jnp.array([v * np.cos(theta), v * np.sin(theta), -v * np.tan(phi) / r, psidot, phidot])
    return q, qdot


ZERO_TORQUE = js.Torque(js.SinusoidalGait([0.0, 0.0], [1.0, 1.0], [0.0, 0.0]))


def _circle_centre(q0, phi0, r):
    """Centre of the circle of radius r cot φ₀: the curvature is θ̇ / v = −tan φ₀ / r, so the
    centre lies at signed distance −r cot φ₀ along the board's left normal (−sin θ, cos θ)."""
    rs = -r / np.tan(phi0)
    return np.array([q0[0] - rs * np.sin(q0[2]), q0[1] + rs * np.cos(q0[2])])


def test_constant_wheel_angle_prescribed_gives_circle_r_cot_phi():
    """Oracle: no lateral slip, θ̇ = −v tan φ / r: with φ ≡ φ₀ prescribed (ψ oscillating,
    which drives the board from rest) the centre moves on a circle of radius r cot φ₀."""
    phi0 = 0.4
    gait = js.SinusoidalGait([1.0, phi0], [1.3, 0.0], [0.0, np.pi / 2])
    traj = _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), js.PrescribedShape(gait), 10.0)
    assert traj.status_name == "success"
    q = np.asarray(traj.q)
    centre = _circle_centre(q[0], phi0, 0.3)
    radius = np.hypot(q[:, 0] - centre[0], q[:, 1] - centre[1])
    np.testing.assert_allclose(radius, 0.3 / np.tan(phi0), atol=1e-9)
    assert np.ptp(q[:, 2]) > 0.5  # the board really travels along the arc
    np.testing.assert_allclose(q[:, 4], phi0, atol=1e-12)


def test_free_board_with_zero_phidot_stays_on_circle():
    """Oracle: without torques the φ-equation is 2J₁φ̈ = 0, so φ̇(0) = 0 keeps φ ≡ φ₀ and
    the board (rotor free) follows the circle of radius r|cot φ₀|."""
    phi0 = -0.5
    q0, qdot0 = _rolling_state(STUDY, 0.2, -0.1, 0.3, 0.0, phi0, 0.8, 0.5, 0.0)
    traj = _run(STUDY, q0, qdot0, ZERO_TORQUE, 10.0)
    q = np.asarray(traj.q)
    centre = _circle_centre(q[0], phi0, 1.0)
    radius = np.hypot(q[:, 0] - centre[0], q[:, 1] - centre[1])
    np.testing.assert_allclose(radius, 1.0 / abs(np.tan(phi0)), atol=1e-9)
    np.testing.assert_allclose(q[:, 4], phi0, atol=1e-12)


def test_energy_conserved_without_torques():
    """Oracle: conservation of energy (the constraint forces do no work, Wq̇ = 0). With no
    torque φ̇ is constant, so the run ends (1.5 s) before φ reaches 90°."""
    q0, qdot0 = _rolling_state(STUDY, 0.0, 0.0, 0.1, 0.0, 0.3, 0.6, -0.4, 0.7)
    traj = _run(STUDY, q0, qdot0, ZERO_TORQUE, 1.5)
    assert traj.status_name == "success"
    E = np.asarray(traj.energy())
    np.testing.assert_allclose(E, E[0], rtol=1e-10)
    assert np.ptp(traj.q[:, 4]) > 1.0  # φ really changes


def _power_balance(traj):
    """E(t) − E(0) and ∫₀ᵗ u·q̇_shape dt by Romberg on the 257 = 2⁸ + 1 samples."""
    E = np.asarray(traj.energy())
    power = np.sum(np.asarray(traj.torques) * np.asarray(traj.qdot[:, 3:5]), axis=1)
    dt = float(traj.ts[1] - traj.ts[0])
    return E[-1] - E[0], romb(power, dx=dt), np.max(np.abs(power)) * float(traj.ts[-1])


def test_energy_balance_with_torques_and_with_prescribed_shape():
    """Oracle: dE/dt = u·q̇ = u_ψψ̇ + u_φφ̇ integrated by Romberg quadrature, for given torques
    and for the torques solved for a prescribed shape (drive gait)."""
    q0, qdot0 = _rolling_state(STUDY, 0.0, 0.0, 0.0, 0.0, -0.2, 0.5, 0.0, 0.0)
    torque = js.Torque(js.SinusoidalGait([0.3, 0.02], [1.1, 0.9], [0.0, np.pi / 2]))
    shape = js.PrescribedShape(js.drive_gait())
    for traj in (
        _run(STUDY, q0, qdot0, torque, 10.0),
        _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), shape, 4 * np.pi),
    ):
        assert traj.status_name == "success"
        dE, work, scale = _power_balance(traj)
        assert abs(dE) > 1e-2 * scale  # energy really changes
        np.testing.assert_allclose(dE, work, atol=1e-9 * scale)


@pytest.mark.parametrize("model", ["nonholonomic", "extended"])
def test_constraint_residual_on_shipped_examples(model):
    """Oracle: rolling without slipping, |W q̇| ≤ 1e-9 over the whole horizon of each
    shipped example: the three presets as prescribed shapes on the realistic board (20 s,
    as the CLI and the notebook run them) and a torque-driven board. In the extended model
    W q̇ = p_λ is conserved (2.34)–(2.35), at 0 from a consistent start."""
    worst = 0.0
    for gait in (js.drive_gait(), js.rotate_gait(), js.park_gait()):
        traj = _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), js.PrescribedShape(gait), 20.0, model)
        assert traj.status_name == "success"
        worst = max(worst, float(jnp.max(jnp.abs(traj.constraint_values()))))
    if model == "nonholonomic":
        q0, qdot0 = _rolling_state(STUDY, 0.0, 0.0, 0.0, 0.0, -0.2, 0.5, 0.0, 0.0)
        torque = js.Torque(js.SinusoidalGait([0.3, 0.02], [1.1, 0.9], [0.0, np.pi / 2]))
        traj = _run(STUDY, q0, qdot0, torque, 20.0)
        assert traj.status_name == "success"
        worst = max(worst, float(jnp.max(jnp.abs(traj.constraint_values()))))
    assert worst <= 1e-9


def _reduced_torque_rhs(params, gait):
    """The reduced equations, derived by hand for a general board I = J + J₀ + 2J₁.

    On the constraint distribution, ẋ = v cos θ, ẏ = v sin θ, θ̇ = −v tan φ / r, with ψ̇, φ̇
    free. Lagrange–d'Alembert along its basis: L has no q-dependence, so
      along X_v = (cos θ, sin θ, −tan φ / r, 0, 0):  m v̇ − (tan φ / r)(I θ̈ + J₀ ψ̈) = 0,
      along ∂ψ:  J₀ (θ̈ + ψ̈) = u_ψ,    along ∂φ:  2J₁ φ̈ = u_φ,
    using ẍ cos θ + ÿ sin θ = v̇. With θ̈ = −(v̇ tan φ + v sec²φ φ̇) / r these give
      v̇ [m + (I − J₀) tan²φ / r²] = (tan φ / r) u_ψ − (I − J₀)(tan φ / r²) sec²φ φ̇ v.
    State z = (x, y, θ, ψ, φ, v, ψ̇, φ̇)."""
    m, r, J0, J1, I = (float(v) for v in (params.m, params.r, params.J0, params.J1, params.inertia))
    A, w, p = (np.asarray(v) for v in (gait.amplitude, gait.omega, gait.phase))

    def rhs(t, z):
        x, y, th, ps, ph, v, psd, phd = z
        u_psi, u_phi = A * np.sin(w * t + p)
        tn, sec2 = np.tan(ph), 1 / np.cos(ph) ** 2
        vdot = (tn / r * u_psi - (I - J0) * tn / r**2 * sec2 * phd * v) / (m + (I - J0) * tn**2 / r**2)
        thdd = -(vdot * tn + v * sec2 * phd) / r
        return [
            v * np.cos(th),
            v * np.sin(th),
            -v * tn / r,
            psd,
            phd,
            vdot,
            u_psi / J0 - thdd,
            u_phi / (2 * J1),
        ]

    return rhs


def test_reduced_form_torque_input_agrees_with_full_solve():
    """Oracle: the hand-derived reduced equations (forward speed v, see
    `_reduced_torque_rhs`) integrated by scipy DOP853 at rtol 1e-13, against the full
    Lagrange–d'Alembert solve, to ≤ 1e-9 on every coordinate."""
    gait = js.SinusoidalGait([0.3, 0.02], [1.1, 0.9], [0.0, np.pi / 2])
    x0 = (0.0, 0.0, 0.0, 0.0, -0.2)
    v0, psid0 = 0.5, 0.0
    q0, qdot0 = _rolling_state(STUDY, *x0, v0, psid0, 0.0)
    traj = _run(STUDY, q0, qdot0, js.Torque(gait), 10.0)
    t = np.asarray(traj.ts)
    sol = solve_ivp(
        _reduced_torque_rhs(STUDY, gait),
        (0.0, 10.0),
        [*x0, v0, psid0, 0.0],
        t_eval=t,
        rtol=1e-13,
        atol=1e-13,
        method="DOP853",
    )
    np.testing.assert_allclose(traj.q, sol.y[:5].T, atol=1e-9, rtol=0)
    # forward speed v = ẋ cos θ + ẏ sin θ, and ψ̇, φ̇
    th = np.asarray(traj.q[:, 2])
    v = np.asarray(traj.qdot[:, 0]) * np.cos(th) + np.asarray(traj.qdot[:, 1]) * np.sin(th)
    np.testing.assert_allclose(v, sol.y[5], atol=1e-9)
    np.testing.assert_allclose(traj.qdot[:, 3:5], sol.y[6:8].T, atol=1e-9)


def test_reduced_form_prescribed_shape_agrees_with_full_solve():
    """Oracle: with ψ(t), φ(t) given, the reduced equations above become
    v̇ (m + I tan²φ / r²) = (tan φ / r) J₀ ψ̈ − I (tan φ / r²) sec²φ φ̇ v, and the torques
    u_ψ = J₀(θ̈ + ψ̈), u_φ = 2J₁φ̈; scipy DOP853 on (x, y, θ, v), drive gait on the
    realistic board, ≤ 1e-9."""
    gait = js.drive_gait()
    m, r, J0, J1, I = (
        float(v) for v in (REALISTIC.m, REALISTIC.r, REALISTIC.J0, REALISTIC.J1, REALISTIC.inertia)
    )
    A, w, p = (np.asarray(v) for v in (gait.amplitude, gait.omega, gait.phase))

    def shape(t):
        s = A * np.sin(w * t + p)
        return s, A * w * np.cos(w * t + p), -(w**2) * s

    def vdot_of(t, v):
        s, sd, sdd = shape(np.asarray(t)[..., None])
        ph, phd, psdd = s[..., 1], sd[..., 1], sdd[..., 0]
        tn, sec2 = np.tan(ph), 1 / np.cos(ph) ** 2
        return (tn / r * J0 * psdd - I * tn / r**2 * sec2 * phd * v) / (m + I * tn**2 / r**2)

    def rhs(t, z):
        _, _, th, v = z
        ph = shape(t)[0][1]
        return [v * np.cos(th), v * np.sin(th), -v * np.tan(ph) / r, vdot_of(t, v)]

    t1 = 4 * np.pi
    traj = _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), js.PrescribedShape(gait), t1)
    t = np.asarray(traj.ts)
    sol = solve_ivp(rhs, (0.0, t1), [0.0, 0.0, 0.0, 0.0], t_eval=t, rtol=1e-13, atol=1e-13, method="DOP853")
    np.testing.assert_allclose(traj.q[:, :3], sol.y[:3].T, atol=1e-9, rtol=0)
    # torques the shape motion needs
    v = sol.y[3]
    s, sd, sdd = shape(t[:, None])
    ph, phd = s[:, 1], sd[:, 1]
    vd = vdot_of(t, v)
    thdd = -(vd * np.tan(ph) + v * phd / np.cos(ph) ** 2) / r
    np.testing.assert_allclose(traj.torques[:, 0], J0 * (thdd + sdd[:, 0]), atol=1e-9)
    np.testing.assert_allclose(traj.torques[:, 1], 2 * J1 * sdd[:, 1], atol=1e-9)


def test_extended_agrees_with_nonholonomic_when_wheel_angle_is_held():
    """Oracle (theory): with φ ≡ φ₀ prescribed, the distribution on (x, y, θ, ψ) is
    spanned by X_v and ∂ψ, which commute: it is integrable, with first integrals the circle
    centre g = (x − ρ sin θ, y + ρ cos θ), ρ = −r cot φ₀, and ker W = ker dg. Writing
    λ̇·W q̇ = ν(q, λ̇)·ġ, the L₁ equations on ġ = 0 read d/dt ∂L/∂q̇ − ∂L/∂q = −ν̇·dg: the
    holonomic Lagrange equations, which are also the Lagrange–d'Alembert ones. So the
    vakonomic (L₁) and nonholonomic motions coincide for every initial λ̇ (here (0.3, −0.2)),
    and so does u_ψ (ψ does not enter W), while u_φ differs (it holds the λ̇ terms)."""
    gait = js.SinusoidalGait([1.0, 0.4], [1.3, 0.0], [0.0, np.pi / 2])
    nh = _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), js.PrescribedShape(gait), 10.0)
    ext = _run(
        REALISTIC,
        jnp.zeros(7),
        jnp.array([0, 0, 0, 0, 0, 0.3, -0.2]),
        js.PrescribedShape(gait),
        10.0,
        model="extended",
    )
    np.testing.assert_allclose(ext.q[:, :5], nh.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(ext.torques[:, 0], nh.torques[:, 0], atol=1e-9)
    assert float(jnp.max(jnp.abs(ext.torques[:, 1] - nh.torques[:, 1]))) > 1e-2


def test_extended_differs_from_nonholonomic_for_the_drive_gait():
    """Oracle (documented example): under the drive gait φ changes, the distribution is
    not integrable, and the L₁ (vakonomic) equations carry the extra force λ̇ᵃ i_q̇ dωᵃ: from
    rest, after 4π s the nonholonomic board has advanced 1.76 m (see the closed-form check
    of `test_reduced_form_prescribed_shape_agrees_with_full_solve`) while the extended one
    ends elsewhere, both still rolling without slipping."""
    gait = js.PrescribedShape(js.drive_gait())
    nh = _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), gait, 4 * np.pi)
    ext = _run(REALISTIC, jnp.zeros(7), jnp.zeros(7), gait, 4 * np.pi, model="extended")
    np.testing.assert_allclose(nh.q[-1, 0], 1.756, atol=1e-3)
    gap = float(jnp.linalg.norm(ext.q[-1, :2] - nh.q[-1, :2]))
    assert gap > 0.1
    assert float(jnp.max(jnp.abs(ext.constraint_values()))) <= 1e-9


DISK = js.RollingDisk(m=2.0, R=0.5, I=0.25, J=0.1)


def test_rolling_disk_extended_agrees_iff_linear_momenta_vanish():
    """Oracle (theory, hand computation): for the disk, L₁'s cyclic x, y give conserved
    p_x = mẋ + λ̇₁, p_y = mẏ + λ̇₂. The vakonomic force −(λ̇₁ dω¹ + λ̇₂ dω²)(q̇, ·) with
    dω¹ = R sin φ dφ∧dθ, dω² = −R cos φ dφ∧dθ is proportional to λ̇₁ sin φ − λ̇₂ cos φ =
    p_x sin φ − p_y cos φ on the constraint; it vanishes for p_x = p_y = 0, i.e. λ̇(0) =
    −m(ẋ, ẏ)(0), and then the free L₁ motion is the nonholonomic circle (1.60)–(1.67); with
    λ̇(0) = 0 it is not."""
    Om, W, phi0 = 1.3, 0.7, 0.4
    qdot = jnp.array([0.5 * Om * np.cos(phi0), 0.5 * Om * np.sin(phi0), Om, W])
    q0 = jnp.array([0.0, 0.0, 0.0, phi0])
    kw = dict(t1=10.0, ts=jnp.linspace(0.0, 10.0, 201), control=ZERO_TORQUE, **TOL)
    nh = js.simulate(DISK, q0, qdot, model="nonholonomic", **kw)
    t = np.asarray(nh.ts)
    x_circle = 0.5 * Om / W * (np.sin(W * t + phi0) - np.sin(phi0))
    np.testing.assert_allclose(nh.q[:, 0], x_circle, atol=1e-9)
    q0e = jnp.concatenate([q0, jnp.zeros(2)])
    agree = js.simulate(DISK, q0e, jnp.concatenate([qdot, -2.0 * qdot[:2]]), model="extended", **kw)
    np.testing.assert_allclose(agree.q[:, :4], nh.q, atol=1e-9, rtol=0)
    np.testing.assert_allclose(agree.p[:, :2], 0.0, atol=1e-12)
    differ = js.simulate(DISK, q0e, jnp.concatenate([qdot, jnp.zeros(2)]), model="extended", **kw)
    assert float(jnp.max(jnp.abs(differ.q[:, :4] - nh.q))) > 1.0
