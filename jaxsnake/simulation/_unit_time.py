"""`LoopTime`: a single run integrated in s = (t − t₀)/(t₁ − t₀) ∈ [0, 1].

    dy/ds = (t₁ − t₀) · f(t₀ + s (t₁ − t₀), y)

Why: `diffeqsolve`'s loop rounds a step's end within 100 ULPs of t₁ to t₁, and finds that
threshold by 100 chained `prevbefore`s of t₁, unrolled in Python. `simulate` takes t₀ and
t₁ as values of its compiled program (a new horizon reuses it), so XLA cannot fold the
chain: it was 1,504 of the 4,813 instructions of the thesis board's Lagrangian solve
(2026-12-25). In unit time the loop's t₁ is the constant 1, and XLA folds the chain.

The steps are the same steps, scaled: every step size in s is the one in t divided by
t₁ − t₀, the error estimates (in y) are unchanged, so an adaptive controller picks the
same steps up to round-off. (So a run to a shorter t₁ repeats a longer run's steps only
to round-off, not bit for bit as in t: its last step may be followed by one of
round-off size.) A controller whose fields are times is given them in s
(`diffrax.PIDController`'s `dtmin`, `dtmax`); one that holds lists of times
(`ClipStepSizeController`, `StepTo`) or that is not known here keeps the run in t
(`LoopTime.of`), since a time t₀ + s (t₁ − t₀) mapped back need not be the
time it was given, and a jump must fall on its own side of a step.
"""

import dataclasses

import diffrax
import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._controllers import PredictiveController

# Controllers without times of their own, or with the ones `LoopTime.controller` maps.
_MAPPED_CONTROLLERS = (PredictiveController, diffrax.PIDController, diffrax.ConstantStepSize)


class UnitTimeVectorField(eqx.Module):
    """(t₁ − t₀) f(t₀ + s (t₁ − t₀), y, args): the vector field `vector_field(t, y, args)`
    in unit time."""

    vector_field: eqx.Module
    t0: Float[Array, ""]
    span: Float[Array, ""]

    def __call__(self, s, y, args):
        return self.span * self.vector_field(self.t0 + s * self.span, y, args)


class LoopTime(eqx.Module):
    """The time `diffeqsolve`'s loop runs in for a run on [t₀, t₁]: unit time s, with
    t = t₀ + s (t₁ − t₀) (`in_unit_time`), or t itself, where every map is the identity.
    Made by `LoopTime.of`."""

    t0: Float[Array, ""]
    t1: Float[Array, ""]
    in_unit_time: bool = eqx.field(static=True)

    @staticmethod
    def of(t0, t1, controller) -> "LoopTime":
        """The loop time of a run from `t0` to `t1` [s] (t0 < t1, as `SimulationOptions` checks)
        under `controller`: unit time unless the controller holds times that are not
        mapped (see the module's note)."""
        mapped = type(controller) in _MAPPED_CONTROLLERS
        return LoopTime(jnp.asarray(t0, float), jnp.asarray(t1, float), mapped)

    @property
    def span(self) -> Float[Array, ""]:
        """t₁ − t₀ [s]."""
        return self.t1 - self.t0

    @property
    def bounds(self):
        """The loop's (t0, t1): (0, 1) as Python numbers in unit time, so that they are
        constants of the compiled program."""
        return (0.0, 1.0) if self.in_unit_time else (self.t0, self.t1)

    def vector_field(self, vector_field):
        """dy/ds (`UnitTimeVectorField`) of `vector_field(t, y, args)`, dy/dt."""
        return UnitTimeVectorField(vector_field, self.t0, self.span) if self.in_unit_time else vector_field

    def unit(self, t):
        """s of the times t [s] (`None` kept): t₀ ↦ 0 and t₁ ↦ 1 exactly."""
        if t is None or not self.in_unit_time:
            return t
        return (jnp.asarray(t) - self.t0) / self.span

    def step(self, dt):
        """A step dt [s] (`None` kept) as a step of the loop."""
        return dt if dt is None or not self.in_unit_time else dt / self.span

    def controller(self, controller):
        """`controller` with its step bounds in loop time (only `PIDController` has any)."""
        if self.in_unit_time and isinstance(controller, diffrax.PIDController):
            return dataclasses.replace(
                controller, dtmin=self.step(controller.dtmin), dtmax=self.step(controller.dtmax)
            )
        return controller

    def saved_times(self, saved):
        """The times [s] of saves made at the loop times `saved` (any shape): in unit time
        t₀ + s (t₁ − t₀), with s = 1 exactly t₁ as given (the end of a run that did not
        stop) and inf kept (no save)."""
        if not self.in_unit_time:
            return saved
        # inf (no save) kept out of the product: its derivative, 0 · inf, would be NaN
        finite = jnp.isfinite(saved)
        t = jnp.where(finite, self.t0 + jnp.where(finite, saved, 0.0) * self.span, saved)
        return jnp.where(saved == 1, self.t1, t)
