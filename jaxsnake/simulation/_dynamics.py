"""Right-hand sides of the equations of motion of a system in a model and formulation.

Models: "extended" (the thesis's L₁ with the multipliers as coordinates) and
"nonholonomic" (Lagrange–d'Alembert). Formulations: "lagrangian" (state (q, q̇)) and
"hamiltonian" (state (q, p), extended model only).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import mechanics
from ..inputs import AbstractTorque, PrescribedShape, signal_derivatives
from ..systems import AbstractSystem, coordinate_index, input_matrix, num_constraints, num_coordinates
from ._scalarize import scalarize as scalar_program

MODELS = ("extended", "nonholonomic")
"""The values of `model=`: the thesis's L₁ (2.7)–(2.8), or Lagrange–d'Alembert (1.47)."""
FORMULATIONS = ("lagrangian", "hamiltonian")
"""The values of `formulation=`: Euler–Lagrange (2.10) on (q, q̇), or Hamilton (2.29) on
(q, p), the latter for the extended model only."""


def model_lagrangian(system: AbstractSystem, model: str):
    """The Lagrangian the model integrates: L₁ (2.8) for "extended", L for "nonholonomic".

    **Arguments:** `system`; `model`, one of `MODELS`. **Returns:** `L(q, qdot)` on
    arrays of shape `(model_dimension(system, model),)`.
    """
    if model == "extended":
        return mechanics.extended_lagrangian(
            system.lagrangian, system.constraint_forms, num_coordinates(system)
        )
    return system.lagrangian


def model_dimension(system: AbstractSystem, model: str) -> int:
    """N, the length of q in `model`: n + k for "extended" (the λ's, (2.9)), else n."""
    n = num_coordinates(system)
    return n + num_constraints(system) if model == "extended" else n


def system_matrix(system: AbstractSystem, q):
    """K(q) = [[M, Wᵀ], [W, 0]]: the extended mass matrix (2.27) and, up to signs, the
    matrix of the Lagrange–d'Alembert solve. It is singular where either model is.

    **Arguments:** `system`; `q` `(n,)` or longer (the first n entries are used).
    **Returns:** K, shape `(n + k, n + k)`.
    """
    n = num_coordinates(system)
    M = mechanics.mass_matrix(system.lagrangian, q[:n], jnp.zeros(n, q.dtype))
    W = system.constraint_forms(q[:n])
    k = W.shape[0]
    return jnp.block([[M, W.T], [W, jnp.zeros((k, k), q.dtype)]])


class Dynamics(eqx.Module):
    """The ODE vector field y' = f(t, y, args) with args = (system, control, α).

    Only static metadata lives here, so equal configurations share one compilation.
    `linear_solver` ("lu", "schur" or "pivoted", see `mechanics._linalg`) picks how the
    mass or saddle-point matrix is solved; `scalarize` evaluates f as the scalar program of its
    entries (`scalarize`: the same values to round-off, the structural zeros folded).
    `reverse_rule` differentiates the Lagrange–d'Alembert solve in reverse mode by its
    adjoint (`mechanics.lagrange_dalembert(reverse_rule=True)`), not by autodiff of its
    arithmetic: the same values, and no forward mode through it (`jax.jvp`).
    """

    model: str = eqx.field(static=True)
    formulation: str = eqx.field(static=True)
    linear_solver: str = eqx.field(static=True, default="lu")
    scalarize: bool = eqx.field(static=True, default=False)
    reverse_rule: bool = eqx.field(static=True, default=False)

    def matrix_solve(self, system):
        """The solve `(K, rhs) -> K⁻¹ rhs` of the model's matrices: "lu" LAPACK's
        (`mechanics.lu_solve`, the augmented factorisation: no permutation loop). Every
        matrix solved here is [[M, C], [A, 0]] with M the n × n mass matrix of L and a
        zero trailing block (L₁ is linear in λ̇; prescribed shapes do not act on λ),
        which "schur" exploits."""
        if self.linear_solver == "lu":
            return mechanics.lu_solve
        if self.linear_solver == "pivoted":
            return mechanics.pivoted_solve
        n = num_coordinates(system)
        return lambda K, rhs: mechanics.block_solve(K, rhs, n)

    def solved_by_lapack(self) -> "Dynamics":
        """The same vector field with LAPACK's solve ("lu", differentiated by autodiff),
        for what is evaluated once, outside the integration loop (the initial step, the
        solver's first state, the stop time's derivative): the same values to round-off
        from a fraction of the elementwise eliminations' program, and there LAPACK's call
        splits no loop kernel. Itself where it solves by LAPACK already, or is `scalarize`d
        (which needs "schur")."""
        if self.scalarize or self.linear_solver == "lu":
            return self
        return dataclasses.replace(self, linear_solver="lu", reverse_rule=False)

    def split(self, system, y):
        N = model_dimension(system, self.model)
        return y[:N], y[N:]

    def solve(self, t, Q, Qdot, system, control, stabilization):
        """q̈ and the multipliers (λ of the constraints, then the torques of a prescribed
        shape) by `mechanics.lagrange_dalembert` on the model's Lagrangian: the
        nonholonomic model adds W(q) (1.47); a prescribed shape adds Bᵀq̈ = s̈, whose
        multipliers are the input torques (F = B u)."""
        n = num_coordinates(system)
        B = jnp.asarray(input_matrix(system, Q.shape[0]), Q.dtype)
        force = B @ control(t, Q[:n], Qdot[:n]) if isinstance(control, AbstractTorque) else None
        prescribed = None
        if isinstance(control, PrescribedShape):
            _, _, sddot = signal_derivatives(control.signal, t)
            prescribed = (B.T, sddot)
        return mechanics.lagrange_dalembert(
            model_lagrangian(system, self.model),
            system.constraint_forms if self.model == "nonholonomic" else None,
            Q,
            Qdot,
            force,
            stabilization=stabilization,
            prescribed=prescribed,
            check=False,
            solve=self.matrix_solve(system),
            reverse_rule=self.reverse_rule,
        )

    def __call__(self, t, y, args):
        return _vector_field(self, t, y, args)

    def evaluate(self, t, y, args):
        """f(t, y, args), traced anew on each call (`__call__` traces it once)."""
        system, control, stabilization = args
        if self.formulation == "hamiltonian":
            Q, P = self.split(system, y)
            L = model_lagrangian(system, self.model)
            solve = self.matrix_solve(system)
            H = mechanics.hamiltonian(L, solve=solve)
            force = None
            if isinstance(control, AbstractTorque):
                n = num_coordinates(system)
                Qdot = mechanics.velocities(L, Q, P, check=False, solve=solve)
                B = jnp.asarray(input_matrix(system, Q.shape[0]), Q.dtype)
                force = B @ control(t, Q[:n], Qdot[:n])
            Qdot, Pdot = mechanics.hamiltons_equations(H, Q, P, force)
            return jnp.concatenate([Qdot, Pdot])
        Q, Qdot = self.split(system, y)
        Qddot, _ = self.solve(t, Q, Qdot, system, control, stabilization)
        return jnp.concatenate([Qdot, Qddot])


# One trace of the vector field per configuration: a solver calls it at every stage, in the
# initial step and in the event's root find, and each call would otherwise trace the nested
# derivatives of L again. XLA inlines the call.
@eqx.filter_jit
def _vector_field(dynamics: Dynamics, t, y, args):
    if dynamics.scalarize:
        return scalar_program(dynamics.evaluate)(t, y, args)
    return dynamics.evaluate(t, y, args)


def singularity_indicators(system: AbstractSystem, q, linear_solver: str = "lu", scalarize: bool = False):
    """(rank indicator, matrix indicator) at q: real numbers that vanish where the
    constraint one-forms lose rank and where the system matrix K(q) is singular.

    The matrix indicator is the signed ratio det K / Π‖Kᵢ‖, which changes sign at
    simple zeros of det K (φ = ±60° for the thesis snakeboard (2.25)). The rank
    indicator is the system's `constraint_rank_indicator(q)` (the snakeboard: cos φ,
    which changes sign through the rank loss). `linear_solver="schur"` computes det K
    by the Schur complement (`mechanics.block_det`) and "pivoted" by the elementwise
    elimination (`mechanics.pivoted_det`) instead of LAPACK's LU factorisation;
    `scalarize` evaluates them as a scalar program (`scalarize`).
    """
    # every argument positional: the jit's cache keys a defaulted argument apart from a
    # given one, and the three call patterns were traced (and compiled) three times
    return _singularity_indicators(system, q, linear_solver, scalarize)


@eqx.filter_jit  # traced once: the event's check, its root find and the status use it
def _singularity_indicators(system: AbstractSystem, q, linear_solver: str, scalarize: bool):
    if scalarize:
        return scalar_program(lambda s, x: _singularity_indicators(s, x, linear_solver, False))(system, q)
    n = num_coordinates(system)
    rank = system.constraint_rank_indicator(q[:n])
    K = system_matrix(system, q)
    if linear_solver == "lu":
        return rank, mechanics.signed_hadamard_ratio(K)
    det = mechanics.block_det(K, n) if linear_solver == "schur" else mechanics.pivoted_det(K)
    return rank, det / jnp.prod(jnp.linalg.norm(K, axis=-1))


def without_gradient(tree):
    """`tree` with `jax.lax.stop_gradient` on its array leaves (other leaves as they are).

    For what no derivative flows out of (a step size, a sign, a diagnostic): a
    differentiated solve then does not linearize and transpose its computation at all."""
    arrays, static = eqx.partition(tree, eqx.is_array)
    return eqx.combine(jax.lax.stop_gradient(arrays), static)


def shape_indices(system) -> np.ndarray:
    """Indices of the actuated coordinates (those a prescribed shape moves)."""
    return coordinate_index(system, system.actuated)
