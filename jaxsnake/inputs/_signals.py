"""Time signals for the inputs: sinusoidal and truncated Fourier gaits."""

import abc
import warnings

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..mechanics import as_float, check_finite_fields, check_real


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


class SinusoidalGait(AbstractSignal):
    """sᵢ(t) = aᵢ sin(ωᵢ t + δᵢ) for each input (for the snakeboard: ψ then φ).

    Fields `amplitude` (rad, or N·m as a torque), `omega` (rad/s), `phase` (rad), each
    of shape `(m,)`. The snakeboard's presets live beside it: `jaxsnake.drive_gait`,
    `rotate_gait`, `park_gait`. A batch of gaits
    (`simulate_batch`) has fields of shape `(B, m)`.

    **Raises:** `ValueError` naming the field for a non-numeric, scalar, empty or
    non-finite field, or fields of different shapes.
    """

    amplitude: Float[Array, " m"] = eqx.field(converter=as_float)
    omega: Float[Array, " m"] = eqx.field(converter=as_float)
    phase: Float[Array, " m"] = eqx.field(converter=as_float)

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
        check_finite_fields(self, "amplitude", "omega", "phase")

    def __call__(self, t):
        return self.amplitude * jnp.sin(self.omega * t + self.phase)

    @classmethod
    def from_specs(cls, **specs) -> "SinusoidalGait":
        """From one `(A, OMEGA[, PHASE])` triple per component, in keyword order, e.g.
        `from_specs(psi=(1.0, 2.0), phi=(0.5, 2.0, 0.3))`.

        **Raises:** `ValueError` naming the component for a spec of another length."""
        rows = []
        for name, spec in specs.items():
            spec = tuple(spec)
            if len(spec) not in (2, 3):
                raise ValueError(f"{name} gait needs A,OMEGA[,PHASE], got {spec}")
            rows.append(spec + (0.0,) * (3 - len(spec)))
        return cls(*[[row[i] for row in rows] for i in range(3)])

    @classmethod
    def from_inputs(cls, psi, phi) -> "SinusoidalGait":
        """Deprecated: `from_specs(psi=psi, phi=phi)`."""
        warnings.warn("SinusoidalGait.from_inputs is deprecated; use from_specs", DeprecationWarning, 2)
        return cls.from_specs(psi=psi, phi=phi)


class FourierGait(AbstractSignal):
    """A truncated Fourier series without constant term, one row per input:

        sᵢ(t) = Σ_{k=1..K} [C_ik cos(kωt) + S_ik sin(kωt)].

    Fields `omega` (rad/s, scalar), `cos` and `sin` of shape `(m, K)`, K ≥ 1.

    **Raises:** `ValueError` naming the field for a non-numeric or non-finite field, an
    `omega` that is not a scalar, `cos`/`sin` not of one shape (m, K), or K = 0.
    """

    omega: Float[Array, ""] = eqx.field(converter=as_float)
    cos: Float[Array, "m K"] = eqx.field(converter=as_float)
    sin: Float[Array, "m K"] = eqx.field(converter=as_float)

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
        check_finite_fields(self, "omega", "cos", "sin")

    def __call__(self, t):
        k = jnp.arange(1, self.cos.shape[-1] + 1)
        return self.cos @ jnp.cos(k * self.omega * t) + self.sin @ jnp.sin(k * self.omega * t)

    @classmethod
    def zeros(cls, num_inputs: int = 2, harmonics: int = 3, omega: float = 0.5) -> "FourierGait":
        return cls(omega, jnp.zeros((num_inputs, harmonics)), jnp.zeros((num_inputs, harmonics)))


class ConstantSignal(AbstractSignal):
    """s(t) = `value` (shape `(m,)`): a constant torque, or a shape held fixed.

    **Raises:** `ValueError` for a non-numeric, scalar, empty or non-finite `value`."""

    value: Float[Array, " m"] = eqx.field(converter=as_float)

    def __check_init__(self):
        value = check_real(self, "value", ndims=None)
        if value.ndim == 0:
            raise ValueError("ConstantSignal.value must have shape (m,), one entry per input, got a scalar")
        check_finite_fields(self, "value")

    def __call__(self, t):
        return self.value + 0.0 * t
