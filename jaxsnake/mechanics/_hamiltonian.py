"""The Legendre transform and Hamilton's equations by automatic differentiation."""

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

from ._checks import check_regular
from ._lagrangian import Lagrangian, mass_matrix, momenta

Hamiltonian = Callable[[Float[Array, " n"], Float[Array, " n"]], Float[Array, ""]]


def velocities(
    L: Lagrangian,
    q: Float[Array, " n"],
    p: Float[Array, " n"],
    *,
    check: bool = True,
    solve: Callable | None = None,
) -> Float[Array, " n"]:
    """The inverse Legendre map q̇(q, p) for an L quadratic in q̇.

    With L = ½ q̇ᵀM(q)q̇ + b(q)·q̇ − V(q), p = M q̇ + b, so q̇ = M⁻¹(p − b); for L₁ of the
    snakeboard this is q̇ = a⁻¹ p, (2.38)–(2.42). `solve(M, rhs)` replaces
    `jnp.linalg.solve` (e.g. a structured solve for batches).

    **Arguments:** `L(q, qdot)`; `q`, `p` of shape `(n,)`; `check`: detect a singular M
    (see `check_regular`). **Returns:** q̇, shape `(n,)`.

    **Raises:** `ValueError` if M is singular (no Legendre transform exists there).
    """
    zero = jnp.zeros_like(q)
    M = check_regular(mass_matrix(L, q, zero), "the mass matrix ∂²L/∂q̇²", check)
    solve = jnp.linalg.solve if solve is None else solve
    return solve(M, p - momenta(L, q, zero))


def hamiltonian(L: Lagrangian, *, check: bool = False, solve: Callable | None = None) -> Hamiltonian:
    """H(q, p) = p·q̇ − L(q, q̇) with q̇ = q̇(q, p) (1.37); for L₁ this is ½ pᵀa⁻¹p (2.28).

    **Arguments:** `L(q, qdot)`, quadratic in q̇; `check`, `solve` as for `velocities`.
    **Returns:** the function `H(q, p)` of two `(n,)` arrays, a scalar.
    """

    def H(q, p):
        qdot = velocities(L, q, p, check=check, solve=solve)
        return jnp.dot(p, qdot) - L(q, qdot)

    return H


def hamiltons_equations(
    H: Hamiltonian,
    q: Float[Array, " n"],
    p: Float[Array, " n"],
    force: Float[Array, " n"] | None = None,
) -> tuple[Float[Array, " n"], Float[Array, " n"]]:
    """Hamilton's equations q̇ = ∂H/∂p, ṗ = −∂H/∂q + F ((1.38), (1.45), (2.29)).

    **Arguments:** `H(q, p)`; `q`, `p` of shape `(n,)`; `force` F of shape `(n,)`, zero
    if `None`. **Returns:** `(qdot, pdot)`, each of shape `(n,)`.
    """
    dH_dq, dH_dp = jax.grad(H, argnums=(0, 1))(q, p)
    pdot = -dH_dq if force is None else force - dH_dq
    return dH_dp, pdot


def complete_state(
    L: Lagrangian,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    p: Float[Array, " n"],
    known_velocity: Bool[Array, " n"],
    *,
    check: bool = True,
) -> tuple[Float[Array, " n"], Float[Array, " n"]]:
    """Velocities and momenta from a mix of known velocities and known momenta.

    For each coordinate either q̇ᵢ (where `known_velocity[i]`) or pᵢ (elsewhere) is given;
    the rest follow from p = M q̇ + b. This is how the thesis's data — conserved momenta
    c₁, c₂, c₄, c₆, c₇ (2.11), (2.30) with θ̇, φ̇ — become a state.

    **Arguments:** `L(q, qdot)`; `q` `(n,)`; `qdot`, `p` `(n,)`, read where given (the
    other entries are ignored); `known_velocity` `(n,)` booleans, concrete; `check`
    as for `velocities`. **Returns:** `(qdot, p)`, both complete, shape `(n,)`.

    **Raises:** `ValueError` if the equations for the unknown velocities are singular.
    """
    known = np.asarray(known_velocity, dtype=bool)
    unknown = ~known
    zero = jnp.zeros_like(q)
    M = mass_matrix(L, q, zero)
    b = momenta(L, q, zero)
    rows = np.flatnonzero(unknown)  # momentum equations that are given
    Ku = M[np.ix_(rows, rows)]
    rhs = p[rows] - b[rows] - M[np.ix_(rows, np.flatnonzero(known))] @ qdot[known]
    Ku = check_regular(Ku, "the momentum equations for the unknown velocities", check)
    qdot_full = qdot.at[rows].set(jnp.linalg.solve(Ku, rhs))
    return qdot_full, M @ qdot_full + b
