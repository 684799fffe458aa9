"""Inputs and gaits (jaxsnake.inputs): signal formulas, torques versus prescribed shape,
and the drive / rotate / park presets on the realistic board."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _snakeboard_runs import NT, REALISTIC, STUDY
from _snakeboard_runs import run as _run
from jaxtyping import Array, Float
from scipy.interpolate import PPoly, make_interp_spline

import jaxsnake as js


def test_sinusoidal_gait_values_and_derivatives():
    """Oracle: sᵢ = aᵢ sin(ωᵢt + δᵢ), ṡᵢ = aᵢωᵢ cos(ωᵢt + δᵢ), s̈ᵢ = −ωᵢ² sᵢ."""
    g = js.SinusoidalGait.from_inputs(psi=(0.7, 2.0, 0.3), phi=(0.4, 1.5))
    t = 0.83
    a, w, p = np.array([0.7, 0.4]), np.array([2.0, 1.5]), np.array([0.3, 0.0])
    s, sd, sdd = js.inputs.signal_derivatives(g, jnp.asarray(t))
    np.testing.assert_allclose(s, a * np.sin(w * t + p), atol=1e-15)
    np.testing.assert_allclose(sd, a * w * np.cos(w * t + p), atol=1e-14)
    np.testing.assert_allclose(sdd, -(w**2) * a * np.sin(w * t + p), atol=1e-14)
    with pytest.raises(ValueError, match="A,OMEGA"):
        js.SinusoidalGait.from_inputs(psi=(1.0,), phi=(1.0, 1.0))
    with pytest.raises(ValueError, match="same shape"):
        js.SinusoidalGait([1.0, 2.0], [1.0], [0.0, 0.0])


def test_presets_have_the_frequency_ratios():
    """Oracle: REFERENCE.md: drive ω_ψ = ω_φ, rotate ω_ψ = 2ω_φ, park ω_ψ : ω_φ = 3 : 2."""
    for preset, ratio in (
        (js.drive_gait, 1.0),
        (js.rotate_gait, 2.0),
        (js.park_gait, 1.5),
    ):
        g = preset(omega=0.8)
        np.testing.assert_allclose(g.omega, [0.8 * ratio, 0.8], rtol=1e-15)


def test_fourier_gait_formula():
    """Oracle: sᵢ(t) = Σₖ Cᵢₖ cos(kωt) + Sᵢₖ sin(kωt), written out by hand for K = 3."""
    C = np.array([[0.1, -0.2, 0.3], [0.0, 0.5, -0.1]])
    S = np.array([[0.4, 0.0, -0.2], [0.3, 0.1, 0.2]])
    g = js.FourierGait(0.7, C, S)
    for t in (0.0, 1.3, -2.2):
        k = np.arange(1, 4)
        expected = C @ np.cos(k * 0.7 * t) + S @ np.sin(k * 0.7 * t)
        np.testing.assert_allclose(g(jnp.asarray(t)), expected, atol=1e-15)
    np.testing.assert_allclose(js.FourierGait.zeros(2, 3)(1.0), 0.0)
    with pytest.raises(ValueError, match="shape"):
        js.FourierGait(1.0, np.zeros((2, 3)), np.zeros((2, 2)))
    np.testing.assert_allclose(js.ConstantSignal([1.0, -2.0])(3.0), [1.0, -2.0])


class SampledTorque(js.AbstractSignal):
    """A piecewise polynomial u(t) (scipy quintic spline of samples, as `PPoly`)."""

    breaks: Float[Array, " P1"]
    coeffs: Float[Array, "k P m"]

    @classmethod
    def fit(cls, ts, values):
        ts, values = np.asarray(ts), np.asarray(values)
        pieces = [
            PPoly.from_spline(make_interp_spline(ts, values[:, j], k=5)) for j in range(values.shape[1])
        ]
        return cls(jnp.asarray(pieces[0].x), jnp.asarray(np.stack([p.c for p in pieces], axis=-1)))

    def __call__(self, t):
        x = self.breaks
        i = jnp.clip(jnp.searchsorted(x, t, side="right") - 1, 0, self.coeffs.shape[1] - 1)
        dt = t - x[i]
        k = self.coeffs.shape[0]
        powers = dt ** jnp.arange(k - 1, -1, -1)
        return jnp.einsum("k,km->m", powers, self.coeffs[:, i, :])


@pytest.mark.parametrize("model", ["nonholonomic", "extended"])
def test_torques_of_a_shape_motion_reproduce_it(model):
    """Oracle: a second formulation of the same motion. The torques a prescribed shape needs
    (Trajectory.torques, drive gait on the gait-study board, 2π s), replayed as open-loop
    torques (a quintic spline through the 257 samples, interpolation error ~1e-10), give
    the same motion of every coordinate to 1e-7, in both models."""
    t1 = 2 * np.pi
    gait = js.drive_gait()
    n = 5 if model == "nonholonomic" else 7
    q0 = jnp.zeros(n)
    shape_run = _run(STUDY, q0, jnp.zeros(n), js.PrescribedShape(gait), t1, model)
    assert shape_run.status_name == "success"
    torque = js.Torque(SampledTorque.fit(shape_run.ts, shape_run.torques))
    # the spline reproduces the samples
    np.testing.assert_allclose(jax.vmap(torque.signal)(shape_run.ts), shape_run.torques, atol=1e-12)
    # start from the shape run's initial state (ψ, φ and their rates on the gait)
    torque_run = _run(STUDY, shape_run.q[0], shape_run.qdot[0], torque, t1, model)
    assert torque_run.status_name == "success"
    np.testing.assert_allclose(torque_run.q, shape_run.q, atol=1e-7, rtol=0)
    np.testing.assert_allclose(torque_run.shape(), np.asarray(gait(shape_run.ts[:, None])), atol=1e-7)
    assert float(jnp.max(jnp.abs(shape_run.q[:, 0]))) > 0.1  # the board really moves


def _preset_run(preset, periods, period):
    """The preset from rest as a prescribed shape on the realistic board, `periods` periods."""
    return _run(REALISTIC, jnp.zeros(5), jnp.zeros(5), js.PrescribedShape(preset()), periods * period)


def test_drive_preset_accelerates_along_the_heading():
    """Oracle: the claim of REFERENCE.md, with numbers: from rest the drive gait moves the
    board forward along its initial heading (θ = 0) with x growing like t² (constant mean
    acceleration: x(4 periods) ≈ 4 x(2 periods)), little sideways motion."""
    traj = _preset_run(js.drive_gait, 4, 2 * np.pi)
    q = np.asarray(traj.q)
    x_half, x_end = q[NT // 2, 0], q[-1, 0]
    np.testing.assert_allclose([x_half, x_end], [1.756, 6.35], atol=5e-3)
    assert 3.3 < x_end / x_half < 4.0
    assert np.max(np.abs(q[:, 1])) < 0.1 * x_end


def test_rotate_preset_turns_nearly_in_place():
    """Oracle: REFERENCE.md's claim, with numbers: over two periods the heading turns by
    ≈ 1.01 rad while the centre stays within 0.2 m of the start (0.16 m measured)."""
    traj = _preset_run(js.rotate_gait, 2, 2 * np.pi)
    q = np.asarray(traj.q)
    np.testing.assert_allclose(q[-1, 2], 1.01, atol=5e-3)
    assert np.max(np.hypot(q[:, 0], q[:, 1])) < 0.2


def test_park_preset_moves_sideways():
    """Oracle: REFERENCE.md's claim, with numbers: after one full period (4π s) the board
    has moved ≈ 0.71 m along its left normal (+y), with x and θ back at 0 (symmetry of
    the gait, to 1e-9), and after two periods twice as far."""
    traj = _preset_run(js.park_gait, 2, 4 * np.pi)
    q = np.asarray(traj.q)
    mid = NT // 2
    np.testing.assert_allclose(q[mid, 1], 0.707, atol=5e-3)
    np.testing.assert_allclose(q[-1, 1], 2 * q[mid, 1], rtol=1e-6)
    np.testing.assert_allclose(q[[mid, -1]][:, [0, 2]], 0.0, atol=1e-9)


def test_torque_input_validation():
    """Oracle: the documented ValueErrors for torques with the wrong number of components."""
    bad = js.Torque(js.ConstantSignal([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="components"):
        js.simulate(
            js.Snakeboard(STUDY), jnp.zeros(5), jnp.zeros(5), t1=1.0, model="nonholonomic", control=bad
        )
    with pytest.raises(ValueError, match="components"):
        js.simulate(
            js.Snakeboard(STUDY),
            jnp.zeros(5),
            jnp.zeros(5),
            t1=1.0,
            control=js.PrescribedShape(js.ConstantSignal([1.0])),
        )


def test_feedback_torque_is_a_pytree_of_parameters():
    """Oracle: linear feedback u = −K(s − s*) at a state, by hand; gradients pass through
    the parameters (d u / d K = −(s − s*))."""
    fn = lambda t, q, qdot, K: -K * (q[3:5] - jnp.array([0.1, 0.2]))  # noqa: E731
    fb = js.FeedbackTorque(fn, jnp.array([2.0, 3.0]))
    q = jnp.array([0.0, 0.0, 0.0, 0.5, -0.3])
    np.testing.assert_allclose(fb(0.0, q, jnp.zeros(5)), [-0.8, 1.5], atol=1e-15)
    grad = eqx.filter_grad(lambda f: jnp.sum(f(0.0, q, jnp.zeros(5))))(fb)
    np.testing.assert_allclose(grad.params, [-0.4, 0.5], atol=1e-15)


def test_deprecated_inputs_keyword_warns_and_equals_control():
    """Oracle: the same call with `control=`, bit for bit. `inputs=` (the former name) still
    works for `simulate` and `GaitProblem`, with a `DeprecationWarning`; both names at once
    is a `ValueError`."""
    from jaxsnake import optimize as opt

    board, torque = js.Snakeboard(STUDY), js.Torque(js.ConstantSignal([0.1, -0.2]))
    kw = dict(t1=0.5, ts=jnp.linspace(0.0, 0.5, 3), model="nonholonomic")
    new = js.simulate(board, jnp.zeros(5), jnp.zeros(5), control=torque, **kw)
    with pytest.warns(DeprecationWarning, match="inputs= is deprecated"):
        old = js.simulate(board, jnp.zeros(5), jnp.zeros(5), inputs=torque, **kw)
    np.testing.assert_array_equal(old.q, new.q)
    with pytest.raises(ValueError, match="not both"), pytest.warns(DeprecationWarning):
        js.simulate(board, jnp.zeros(5), jnp.zeros(5), control=torque, inputs=torque, **kw)
    with pytest.warns(DeprecationWarning, match="GaitProblem"):
        problem = opt.GaitProblem(STUDY, jnp.zeros(5), jnp.zeros(5), t1=1.0, inputs="torque")
    assert problem.control == "torque"
