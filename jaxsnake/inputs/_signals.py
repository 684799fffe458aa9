"""Time signals for the inputs: sinusoidal and truncated Fourier gaits."""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._validation import as_real_array, check_finite, check_real


class AbstractSignal(eqx.Module):
    """A smooth function of time s(t) with values of shape `(m,)`, one per input
    coordinate. Its parameters are PyTree leaves, so it can be differentiated and
    vmapped. Used as a prescribed shape motion or as a torque."""

    @abc.abstractmethod
    def __call__(self, t: Float[Array, ""]) -> Float[Array, " m"]:
        """s(t)."""


def signal_derivatives(signal: AbstractSignal, t) -> tuple[Array, Array, Array]:
    """(s, ṡ, s̈) at time t, by nested forward-mode derivatives."""

    def first(t_):
        return jax.jvp(signal, (t_,), (jnp.ones_like(t_),))

    (s, sdot), (_, sddot) = jax.jvp(first, (t,), (jnp.ones_like(t),))
    return s, sdot, sddot


def _as_vector(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


class SinusoidalGait(AbstractSignal):
    """sᵢ(t) = aᵢ sin(ωᵢ t + δᵢ) for each input (for the snakeboard: ψ then φ).

    Fields `amplitude` (rad, or N·m as a torque), `omega` (rad/s), `phase` (rad), each
    of shape `(m,)`. Presets `drive` (ω_ψ = ω_φ: the board accelerates along its
    heading), `rotate` (ω_ψ = 2ω_φ: it turns nearly in place) and `park`
    (ω_ψ : ω_φ = 3 : 2: net sideways motion), tuned on the realistic board as
    prescribed shapes (see each preset for the measured motion). A batch of gaits
    (`simulate_batch`) has fields of shape `(B, m)`.

    **Raises:** `ValueError` naming the field for a non-numeric, scalar, empty or
    non-finite field, or fields of different shapes.
    """

    amplitude: Float[Array, " m"] = eqx.field(converter=as_real_array)
    omega: Float[Array, " m"] = eqx.field(converter=as_real_array)
    phase: Float[Array, " m"] = eqx.field(converter=as_real_array)

    def __check_init__(self):
        for name in ("amplitude", "omega", "phase"):
            check_real(self, name, ndims=None)
        if not (self.amplitude.shape == self.omega.shape == self.phase.shape):
            raise ValueError(
                "SinusoidalGait amplitude, omega and phase must have the same shape, got "
                f"{self.amplitude.shape}, {self.omega.shape}, {self.phase.shape}"
            )
        if self.amplitude.ndim == 0:
            raise ValueError("SinusoidalGait fields must have shape (m,), one entry per input, got scalars")
        check_finite(self, "amplitude", "omega", "phase")

    def __call__(self, t):
        return self.amplitude * jnp.sin(self.omega * t + self.phase)

    @classmethod
    def from_inputs(cls, psi, phi) -> "SinusoidalGait":
        """From `(A, OMEGA[, PHASE])` triples for ψ and φ."""
        rows = []
        for name, spec in (("psi", psi), ("phi", phi)):
            spec = tuple(spec)
            if len(spec) not in (2, 3):
                raise ValueError(f"{name} gait needs A,OMEGA[,PHASE], got {spec}")
            rows.append(spec + (0.0,) * (3 - len(spec)))
        return cls(*[[rows[0][i], rows[1][i]] for i in range(3)])

    @classmethod
    def drive(cls, a_psi=1.0, a_phi=0.5, omega=1.0, phase=jnp.pi) -> "SinusoidalGait":
        """ψ = a_ψ sin ωt, φ = a_φ sin(ωt + δ) at the same frequency, δ = π by default.

        As a prescribed shape on `SnakeboardParams.realistic()` (nonholonomic model, from
        rest) the board accelerates forward along its heading θ = 0: x grows like t²
        (1.76 m after two periods, 4π s, then 6.35 m after 8π s) while θ oscillates about 0
        and y stays below 0.06 m. δ = 0 drives backwards; δ = ±π/2 hardly moves.
        """
        return cls([a_psi, a_phi], [omega, omega], [0.0, phase])

    @classmethod
    def rotate(cls, a_psi=1.0, a_phi=0.5, omega=1.0, phase=0.0) -> "SinusoidalGait":
        """ψ = a_ψ sin 2ωt, φ = a_φ sin(ωt + δ): the rotor at twice the axle frequency.

        On `SnakeboardParams.realistic()` (shape, nonholonomic, from rest) the heading
        turns by +0.505 rad per period 2π/ω while the centre stays within 0.16 m of the
        start (after 4π s: Δθ = 1.01 rad, displacement 0.08 m). δ = π turns the same way
        with the mirrored path.
        """
        return cls([a_psi, a_phi], [2 * omega, omega], [0.0, phase])

    @classmethod
    def park(cls, a_psi=1.5, a_phi=0.7, omega=1.0, phase=jnp.pi) -> "SinusoidalGait":
        """ψ = a_ψ sin(3ωt/2), φ = a_φ sin(ωt + δ): three rotor oscillations per two axle
        oscillations ("parallel parking").

        On `SnakeboardParams.realistic()` (shape, nonholonomic, from rest) each period
        4π/ω moves the board 0.71 m sideways (+y, to its left) with no net change of x or
        of the heading (both return to 0 to 1e-9); x swings by ±0.7 m within the period.
        δ = 0 moves it to the right.
        """
        return cls([a_psi, a_phi], [1.5 * omega, omega], [0.0, phase])


class FourierGait(AbstractSignal):
    """A truncated Fourier series without constant term, one row per input:

        sᵢ(t) = Σ_{k=1..K} [C_ik cos(kωt) + S_ik sin(kωt)].

    Fields `omega` (rad/s, scalar), `cos` and `sin` of shape `(m, K)`, K ≥ 1.

    **Raises:** `ValueError` naming the field for a non-numeric or non-finite field, an
    `omega` that is not a scalar, `cos`/`sin` not of one shape (m, K), or K = 0.
    """

    omega: Float[Array, ""] = eqx.field(converter=as_real_array)
    cos: Float[Array, "m K"] = eqx.field(converter=as_real_array)
    sin: Float[Array, "m K"] = eqx.field(converter=as_real_array)

    def __check_init__(self):
        check_real(self, "omega", ndims=(0,))
        check_real(self, "cos", ndims=None, nonempty=False)
        check_real(self, "sin", ndims=None, nonempty=False)
        if self.cos.ndim != 2 or self.cos.shape != self.sin.shape:
            raise ValueError(
                f"FourierGait cos and sin must both have shape (m, K), got {self.cos.shape} "
                f"and {self.sin.shape}"
            )
        if self.cos.shape[1] == 0:
            raise ValueError("FourierGait needs at least one harmonic (K >= 1), got K = 0")
        if self.cos.shape[0] == 0:
            raise ValueError("FourierGait needs at least one input (m >= 1), got m = 0")
        check_finite(self, "omega", "cos", "sin")

    def __call__(self, t):
        k = jnp.arange(1, self.cos.shape[-1] + 1)
        return self.cos @ jnp.cos(k * self.omega * t) + self.sin @ jnp.sin(k * self.omega * t)

    @classmethod
    def zeros(cls, num_inputs: int = 2, harmonics: int = 3, omega: float = 0.5) -> "FourierGait":
        return cls(omega, jnp.zeros((num_inputs, harmonics)), jnp.zeros((num_inputs, harmonics)))


class ConstantSignal(AbstractSignal):
    """s(t) = `value` (shape `(m,)`): a constant torque, or a shape held fixed.

    **Raises:** `ValueError` for a non-numeric, scalar, empty or non-finite `value`."""

    value: Float[Array, " m"] = eqx.field(converter=as_real_array)

    def __check_init__(self):
        value = check_real(self, "value", ndims=None)
        if value.ndim == 0:
            raise ValueError("ConstantSignal.value must have shape (m,), one entry per input, got a scalar")
        check_finite(self, "value")

    def __call__(self, t):
        return self.value + 0.0 * t
