"""The result of a simulation."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .. import mechanics
from ..inputs import AbstractInput, AbstractTorque, PrescribedShape
from ..systems import AbstractSystem, coordinate_index, multiplier_names, num_coordinates
from ._dynamics import model_lagrangian, without_gradient
from ._events import last_save_index, rank_margin, status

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
    - `num_steps`: accepted solver steps;
    - `system`, `control`: what was simulated (`inputs` is the deprecated name of
      `control`); `model`, `formulation`: how.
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
    control: AbstractInput | None
    model: str = eqx.field(static=True)
    formulation: str = eqx.field(static=True)

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        """The names of the columns of `q`: the system's coordinates, then for "extended"
        the multipliers `lambda1`, `lambda2`, … (2.9)."""
        names = tuple(self.system.coordinates)
        if self.model == "extended":
            names = names + multiplier_names(self.system)
        return names

    @property
    def status_name(self) -> str:
        """The status as a name (host side; for a batch, see `status`)."""
        return STATUS_NAMES[int(self.status)]

    @property
    def inputs(self) -> AbstractInput | None:
        """Deprecated name of `control`."""
        return self.control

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
        """The cyclic coordinates (the system's, then for "extended" the multipliers)."""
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
        """The actuated (shape) coordinates, e.g. (ψ, φ) for the snakeboard."""
        return self.q[..., coordinate_index(self.system, self.system.actuated)]


def mask_after_stop(x, valid):
    """x with rows after the stop set to NaN (the rows are computed on safe values).

    **Arguments:** `x` `(T, ...)`; `valid` `(T,)` booleans. **Returns:** `x`'s shape.
    """
    mask = valid.reshape(valid.shape + (1,) * (x.ndim - 1))
    return jnp.where(mask, x, jnp.nan)


def assemble_trajectory(problem, saved_ts, saved_ys, code, num_steps) -> Trajectory:
    """The `Trajectory` of one integration of `problem` from what it saved: `saved_ts`
    (T + 1,) and `saved_ys` (T + 1, D) in diffrax's layout for `SaveAt(ts=ts, t1=True)`,
    the end `code` (`_events`) and the number of accepted steps."""
    system, control, o = problem.system, problem.control, problem.options
    dynamics, ts = problem.dynamics, o.ts

    last = last_save_index(saved_ts)
    t_stop = saved_ts[last]
    y_final = saved_ys[last]
    valid = jnp.arange(ts.shape[0]) < last
    # The status is an integer: no derivative is taken through the final margin.
    end = status(code, rank_margin(*without_gradient((system, y_final)), problem.signs))
    ys = jnp.where(valid[:, None], saved_ys[:-1], problem.y0)
    L = model_lagrangian(system, o.model)
    n = num_coordinates(system)
    shape = isinstance(control, PrescribedShape)

    def observe(t, y):
        Q, second = dynamics.split(system, y)
        if o.formulation == "hamiltonian":
            P = second
            Qdot = mechanics.velocities(L, Q, P, check=False, solve=dynamics.matrix_solve(system))
        else:
            Qdot = second
            P = mechanics.momenta(L, Q, Qdot)
        mult = torques = None
        if o.model == "nonholonomic" or shape:
            _, mu = dynamics.solve(t, Q, Qdot, system, control, o.stabilization)
            k = mu.shape[0] - (len(system.actuated) if shape else 0)
            mult = mu[:k] if o.model == "nonholonomic" else None
            torques = mu[k:] if shape else None
        if isinstance(control, AbstractTorque):
            torques = control(t, Q[:n], Qdot[:n])
        return Q, Qdot, P, mult, torques

    # The outputs and the final state observed in one vmap: one copy of `observe` compiled.
    observed = jax.vmap(observe)(jnp.append(ts, t_stop), jnp.concatenate([ys, y_final[None]]))
    Q, Qdot, P, mult, torques = jax.tree.map(lambda x: x[:-1], observed)
    Qf, Qdotf, Pf = (x[-1] for x in observed[:3])
    mask = lambda x: None if x is None else mask_after_stop(x, valid)  # noqa: E731
    return Trajectory(
        ts=ts,
        q=mask(Q),
        qdot=mask(Qdot),
        p=mask(P),
        multipliers=mask(mult),
        torques=mask(torques),
        status=end,
        t_stop=t_stop,
        valid=valid,
        q_final=Qf,
        qdot_final=Qdotf,
        p_final=Pf,
        num_steps=num_steps,
        system=system,
        control=control,
        model=o.model,
        formulation=o.formulation,
    )
