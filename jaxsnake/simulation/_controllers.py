"""`PredictiveController`: Gustafsson's predictive step-size control for explicit
Runge–Kutta methods, a diffrax step-size controller.

Why: on the snakeboard the largest usable step shrinks by about a quarter a step as a
board nears a singular configuration (a pole of the right-hand side close to the real
axis), and the error grows far faster than hᵏ when a step exceeds it (a step of 0.273 s:
scaled error 0.32; 0.284 s: 5.2). A controller that reads the last error only (diffrax's
`PIDController`, or DOP853's) then alternates a rejected step and an accepted one: in
the batch benchmark a quarter of all steps were rejected. The predictive controller also
extrapolates the trend of the accepted steps, so it follows the shrinking step without
the rejections.
"""

import numbers
from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
import optimistix as optx
from jaxtyping import Array, Bool, Float, PyTree


class PredictiveState(eqx.Module):
    """What the controller keeps between steps: the last accepted step [s] (0 before
    the first), its scaled error, and whether the last step was rejected."""

    step: Float[Array, ""]
    error: Float[Array, ""]
    rejected: Bool[Array, ""]


class PredictiveController(diffrax.AbstractAdaptiveStepSizeController):
    """Gustafsson's predictive step-size controller (Gustafsson, "Control-theoretic
    techniques for stepsize selection in implicit Runge–Kutta methods", ACM TOMS 20,
    1994; Hairer & Wanner, *Solving ODEs II*, §IV.8, as in their RADAU5).

    With the scaled error εₙ = ‖y_err / (atol + rtol·max(|y₀|, |y₁|))‖ of the step hₙ
    (diffrax's error norm, `norm`) and k the solver's error order, the step is accepted
    when εₙ < 1, and the next step is

        hₙ₊₁ = hₙ · clip(min(s εₙ^(−1/k),  s εₙ^(−1/k) (hₙ/hₙ₋₁) (εₙ₋₁/εₙ)^(1/k)), f_min, f_max)

    where hₙ₋₁, εₙ₋₁ are the previous accepted step and its error (εₙ₋₁ ≥ 0.01; the second
    term only once there is one). The first term is the standard (elementary) controller;
    the second extrapolates the trend of the step sizes, and the smaller wins. After a
    rejected step the next step does not grow; a rejected step is retried with
    hₙ · clip(s εₙ^(−1/k), f_min, s). Unlike diffrax's `PIDController`, an accepted step
    may be followed by a smaller one.

    **Arguments:** `rtol`, `atol` (> 0); `norm` (default RMS, as diffrax); `safety` s
    (default 0.9), `factormin` f_min (0.2), `factormax` f_max (10); `error_order` k
    (default the solver's). The first step is chosen as by `diffrax.PIDController`
    (Hairer, Nørsett & Wanner I, II.4) unless `dt0` is given. No gradient flows through
    the step sizes.

    **Raises:** `ValueError` for non-positive or non-finite tolerances or factors outside
    0 < f_min ≤ s < 1 < f_max.
    """

    rtol: float
    atol: float
    norm: Callable[[PyTree], Array] = optx.rms_norm
    safety: float = 0.9
    factormin: float = 0.2
    factormax: float = 10.0
    error_order: float | None = None

    def __check_init__(self):
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if isinstance(value, numbers.Real) and not 0 < value < float("inf"):
                raise ValueError(f"{name} must be a positive finite number, got {value!r}")
        if not 0 < self.factormin <= self.safety < 1 < self.factormax:
            raise ValueError(
                "the factors need 0 < factormin <= safety < 1 < factormax, got "
                f"factormin={self.factormin}, safety={self.safety}, factormax={self.factormax}"
            )

    def wrap(self, direction):
        return self

    def _order(self, error_order):
        order = self.error_order if self.error_order is not None else error_order
        if order is None:
            raise ValueError("PredictiveController needs the solver's error order (or error_order=)")
        return order

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        initial = diffrax.PIDController(rtol=self.rtol, atol=self.atol, norm=self.norm)
        tnext, _ = initial.init(terms, t0, t1, y0, dt0, args, func, self._order(error_order))
        dtype = jnp.result_type(*jtu.tree_leaves(y0))
        state = PredictiveState(
            step=jnp.zeros((), dtype), error=jnp.ones((), dtype), rejected=jnp.zeros((), bool)
        )
        return tnext, state

    def adapt_step_size(self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state):
        del args
        if y_error is None:
            raise RuntimeError("PredictiveController needs a solver with an error estimate")
        state: PredictiveState = controller_state
        exponent = 1.0 / self._order(error_order)

        def scale(a, b, e):
            b = jnp.where(jnp.isnan(b), a, b)  # a step into a region where f is undefined
            return e / (self.atol + self.rtol * jnp.maximum(jnp.abs(a), jnp.abs(b)))

        error = jax.lax.stop_gradient(self.norm(jtu.tree_map(scale, y0, y1_candidate, y_error)))
        error = jnp.where(jnp.isnan(error), jnp.inf, error)
        keep = error < 1
        h = jnp.asarray(t1 - t0)
        # ε^(−1/k) stays finite at ε = 0 (the clip below bounds the factor)
        positive = jnp.maximum(error, jnp.finfo(error.dtype).tiny)
        standard = self.safety * positive**-exponent
        earlier = state.step > 0
        trend = (h / jnp.where(earlier, state.step, h)) * (state.error / positive) ** exponent
        predicted = jnp.where(earlier, standard * trend, standard)
        grow = jnp.where(state.rejected, 1.0, self.factormax)
        accepted = jnp.clip(jnp.minimum(standard, predicted), self.factormin, grow)
        retried = jnp.clip(standard, self.factormin, self.safety)
        factor = jax.lax.stop_gradient(jnp.where(keep, accepted, retried))
        next_t0 = jnp.where(keep, t1, t0)
        next_t1 = next_t0 + h * factor.astype(jnp.result_type(h))
        new_state = PredictiveState(
            step=jnp.where(keep, h, state.step).astype(state.step.dtype),
            error=jnp.where(keep, jnp.maximum(error, 0.01), state.error).astype(state.error.dtype),
            rejected=~keep,
        )
        return keep, next_t0, next_t1, False, new_state, diffrax.RESULTS.successful
