"""Composable objectives: scalar functions of a `Trajectory` to be minimised.

Every piece is an `eqx.Module` called as `objective(traj) -> scalar`. Pieces combine
linearly, `2.0 * ShapeEffort() - Displacement((1, 0))`, into a `WeightedSum`. All pieces
read only the finite parts of a trajectory (`q_final`, `t_stop`, the rows flagged
`valid`), so a trajectory that stops early (singular configuration, step limit) gives a
finite loss with finite gradients; `EarlyStopPenalty` makes such a stop costly.

NaN policy: the objectives are NaN-free by construction. A `Trajectory` holds NaN in its
rows after a stop (so they cannot pass for data); every piece here reads them only through
`where` masks (`_masked`, `trapezoid_weights`), so neither the loss nor its gradient sees a
NaN, and the gradient agrees with finite differences (tests/test_bad_input.py). A
hand-written objective must mask the same way; `optimize_gait` raises for a non-finite
initial loss and stops with `stop_reason` "non_finite" at a later one.
"""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..inputs import PrescribedShape, signal_derivatives
from ..simulation import Trajectory
from ..systems import coordinate_index


def _vector(x):
    return jnp.asarray(x, dtype=jnp.result_type(float))


def trapezoid_weights(ts: Float[Array, " T"], valid) -> Float[Array, " T"]:
    """Weights wᵢ of the trapezoidal rule ∫f dt ≈ Σ wᵢ f(tᵢ) over the valid outputs only
    (the rows up to the stop), so the integral of a stopped trajectory runs to its last
    valid output and never touches the NaN rows."""
    dt = jnp.diff(ts) * (valid[1:] & valid[:-1])
    zero = jnp.zeros((1,), ts.dtype)
    return 0.5 * (jnp.concatenate([dt, zero]) + jnp.concatenate([zero, dt]))


def _masked(x, valid):
    """Rows after the stop replaced by 0 (a `where`, so no NaN reaches the gradient)."""
    return jnp.where(valid.reshape(valid.shape + (1,) * (x.ndim - 1)), x, 0.0)


class AbstractObjective(eqx.Module):
    """A scalar cost J(trajectory) to minimise. Supports `a + b`, `a - b`, `c * a`, `-a`."""

    @abc.abstractmethod
    def __call__(self, traj: Trajectory) -> Float[Array, ""]:
        """J(traj), a finite scalar."""

    def __add__(self, other):
        return WeightedSum((self, other), (1.0, 1.0))

    def __sub__(self, other):
        return WeightedSum((self, other), (1.0, -1.0))

    def __neg__(self):
        return WeightedSum((self,), (-1.0,))

    def __mul__(self, c):
        return WeightedSum((self,), (c,))

    __rmul__ = __mul__


class WeightedSum(AbstractObjective):
    """J = Σ cᵢ Jᵢ (nested sums are flattened)."""

    terms: tuple
    weights: tuple

    def __init__(self, terms, weights):
        flat_terms, flat_weights = [], []
        for term, w in zip(terms, weights, strict=True):
            if not isinstance(term, AbstractObjective):
                raise ValueError(f"objective terms must be objectives, got {type(term).__name__}")
            if isinstance(term, WeightedSum):
                flat_terms += list(term.terms)
                flat_weights += [w * v for v in term.weights]
            else:
                flat_terms.append(term)
                flat_weights.append(w)
        self.terms = tuple(flat_terms)
        self.weights = tuple(flat_weights)

    def __call__(self, traj):
        return sum(w * term(traj) for term, w in zip(self.terms, self.weights, strict=True))


class Displacement(AbstractObjective):
    """d · (x, y)(t_stop) − d · (x, y)(t0): displacement along the unit `direction` d
    (normalised here) [m]. Minimise its negative to drive along d."""

    direction: Float[Array, "2"] = eqx.field(converter=_vector)

    def __init__(self, direction=(1.0, 0.0)):
        d = _vector(direction)
        if d.shape != (2,):
            raise ValueError(f"direction must be a 2-vector, got shape {d.shape}")
        self.direction = d / jnp.linalg.norm(d)

    def __call__(self, traj):
        idx = coordinate_index(traj.system, ("x", "y"))
        return self.direction @ (traj.q_final[idx] - traj.q[0, idx])


class NetRotation(AbstractObjective):
    """θ(t_stop) − θ(t0) [rad]: net rotation of the board."""

    def __call__(self, traj):
        i = coordinate_index(traj.system, ("theta",))[0]
        return traj.q_final[i] - traj.q[0, i]


class TargetPose(AbstractObjective):
    """Σ wᵢ (qᵢ(t_stop) − targetᵢ)² over the named coordinates (default (x, y, θ)):
    reaching a pose at the final time. `residual(traj)` gives the unsquared differences
    (for constrained optimisation)."""

    target: Float[Array, " c"] = eqx.field(converter=_vector)
    weights: Float[Array, " c"] = eqx.field(converter=_vector)
    names: tuple[str, ...] = eqx.field(static=True)

    def __init__(self, target, weights=None, names=("x", "y", "theta")):
        target = _vector(target)
        if target.shape != (len(names),):
            raise ValueError(
                f"target must have {len(names)} entries {tuple(names)}, got shape {target.shape}"
            )
        self.target = target
        self.weights = jnp.ones_like(target) if weights is None else _vector(weights)
        if self.weights.shape != target.shape:
            raise ValueError(f"weights must have the shape of target {target.shape}")
        self.names = tuple(names)

    def residual(self, traj) -> Float[Array, " c"]:
        return traj.q_final[coordinate_index(traj.system, self.names)] - self.target

    def __call__(self, traj):
        return jnp.sum(self.weights * self.residual(traj) ** 2)


class ShapeEffort(AbstractObjective):
    """∫ |ṡ(t)|² dt over [t0, t_stop] (ṡ the shape velocities (ψ̇, φ̇)) [rad²/s].

    For a `PrescribedShape` ṡ is the derivative of the gait signal by autodiff, so the
    cost is exact in the gait; otherwise the integrated shape velocities are used. The
    integral is the trapezoidal rule over the output times `ts` (spectrally accurate
    for a periodic gait over whole periods)."""

    def __call__(self, traj):
        if isinstance(traj.control, PrescribedShape):
            sdot = jax.vmap(lambda t: signal_derivatives(traj.control.signal, t)[1])(traj.ts)
        else:
            sdot = traj.qdot[:, coordinate_index(traj.system, traj.system.actuated)]
        w = trapezoid_weights(traj.ts, traj.valid)
        return w @ jnp.sum(_masked(sdot, traj.valid) ** 2, axis=-1)


class TorqueEffort(AbstractObjective):
    """∫ |u(t)|² dt over [t0, t_stop]: the input torques, given or (prescribed shape)
    solved for [N²·m²·s]. Trapezoidal rule over `ts`."""

    def __call__(self, traj):
        if traj.torques is None:
            raise ValueError("TorqueEffort needs a trajectory with inputs")
        w = trapezoid_weights(traj.ts, traj.valid)
        return w @ jnp.sum(_masked(traj.torques, traj.valid) ** 2, axis=-1)


class EarlyStopPenalty(AbstractObjective):
    """(t1 − t_stop) / (t1 − t0) ∈ [0, 1]: zero for a complete trajectory, positive for one
    that stopped at a singular configuration or ran out of steps."""

    def __call__(self, traj):
        t0, t1 = traj.ts[0], traj.ts[-1]
        return (t1 - traj.t_stop) / (t1 - t0)


class AugmentedLagrangian(AbstractObjective):
    """J(traj) + λ·c(traj) + ½μ|c(traj)|² for an equality constraint c = `constraint.residual`
    (e.g. a `TargetPose`): the inner objective of the method of multipliers."""

    cost: AbstractObjective
    constraint: TargetPose
    multipliers: Float[Array, " c"]
    penalty: Float[Array, ""]

    def __call__(self, traj):
        c = self.constraint.residual(traj)
        return self.cost(traj) + self.multipliers @ c + 0.5 * self.penalty * (c @ c)
