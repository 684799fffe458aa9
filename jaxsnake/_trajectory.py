"""The result of a simulation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from . import mechanics
from ._dynamics import model_lagrangian
from .inputs import AbstractInput
from .systems import AbstractSystem, coordinate_index, multiplier_names, num_coordinates

STATUS_NAMES = (
    "success",
    "singular_mass_matrix",
    "constraint_rank_loss",
    "max_steps_reached",
    "solver_failure",
)
"""Names of `Trajectory.status` codes: 0 reached t1; 1 stopped where the mass matrix of
the model (for L₁ the aᵢⱼ of (2.27)) is singular; 2 stopped where the constraint
one-forms lose rank (snakeboard: φ = ±π/2); 3 ran out of steps; 4 the solver failed."""


class Trajectory(eqx.Module):
    """A simulated trajectory, a PyTree (it passes through `jit`, `vmap` and `grad`).

    - `ts` (T,): output times [s]; `q`, `qdot`, `p` (T, N): coordinates, velocities and
      canonical momenta of the model (for "extended", N includes λ₁, λ₂ (2.9));
    - `multipliers` (T, k): Lagrange–d'Alembert multipliers (constraint forces Wᵀλ),
      "nonholonomic" model only, else `None`;
    - `torques` (T, m): the input torques (given, or solved for a prescribed shape), or
      `None` without inputs;
    - `status`: code into `STATUS_NAMES`; `t_stop`: the time the integration ended
      (t1, or where it stopped); `valid` (T,): outputs at or before `t_stop`. Outputs
      after a stop are NaN;
    - `q_final`, `qdot_final`, `p_final` (N,): the state at `t_stop`;
    - `num_steps`: accepted solver steps.
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T N"]
    qdot: Float[Array, "T N"]
    p: Float[Array, "T N"]
    multipliers: Float[Array, "T k"] | None
    torques: Float[Array, "T m"] | None
    status: Int[Array, ""]
    t_stop: Float[Array, ""]
    valid: Bool[Array, " T"]
    q_final: Float[Array, " N"]
    qdot_final: Float[Array, " N"]
    p_final: Float[Array, " N"]
    num_steps: Int[Array, ""]
    system: AbstractSystem
    inputs: AbstractInput | None
    model: str = eqx.field(static=True)
    formulation: str = eqx.field(static=True)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        names = tuple(self.system.coordinates)
        if self.model == "extended":
            names = names + multiplier_names(self.system)
        return names

    @property
    def status_name(self) -> str:
        """The status as a name (host side; for a batch, see `status`)."""
        return STATUS_NAMES[int(self.status)]

    @property
    def succeeded(self) -> Bool[Array, ""]:
        return self.status == 0

    def coordinate(self, name: str) -> Float[Array, " T"]:
        """The time series of the named coordinate, e.g. `traj.coordinate("theta")`."""
        if name not in self.coordinate_names:
            raise ValueError(f"no coordinate {name!r}; coordinates are {self.coordinate_names}")
        return self.q[..., self.coordinate_names.index(name)]

    def energy(self) -> Float[Array, " T"]:
        """E = q̇·∂L/∂q̇ − L of the model's Lagrangian; for "extended" this is H (2.28)."""
        L = model_lagrangian(self.system, self.model)
        return jax.vmap(lambda q, v: mechanics.energy(L, q, v))(self.q, self.qdot)

    def constraint_values(self) -> Float[Array, "T k"]:
        """(G₁, G₂, …) = W(q) q̇ along the trajectory ((2.2)–(2.3) for the snakeboard).

        Zero for rolling without slipping; under the extended model they are conserved
        (G = p_λ, (2.34)–(2.35)) at their initial values."""
        n = num_coordinates(self.system)
        return jax.vmap(lambda q, v: self.system.constraint_forms(q[:n]) @ v[:n])(self.q, self.qdot)

    @property
    def cyclic_names(self) -> tuple[str, ...]:
        names = tuple(self.system.cyclic_coordinates)
        if self.model == "extended":
            names = names + multiplier_names(self.system)
        return names

    def cyclic_momenta(self) -> Float[Array, "T c"]:
        """Momenta of the cyclic coordinates (`cyclic_names`): for the extended
        snakeboard p₁, p₂, p₄, p₆, p₇, conserved by (2.30)."""
        idx = [self.coordinate_names.index(c) for c in self.cyclic_names]
        return self.p[..., np.asarray(idx, dtype=int)]

    def shape(self) -> Float[Array, "T m"]:
        """The input (shape) coordinates, e.g. (ψ, φ) for the snakeboard."""
        return self.q[..., coordinate_index(self.system, self.system.inputs)]


def mask_after_stop(x, valid):
    """x with rows after the stop set to NaN (the rows are computed on safe values)."""
    mask = valid.reshape(valid.shape + (1,) * (x.ndim - 1))
    return jnp.where(mask, x, jnp.nan)
