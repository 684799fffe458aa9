"""Euler–Lagrange equations of a Lagrangian by automatic differentiation."""

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._checks import check_regular

Lagrangian = Callable[[Float[Array, " n"], Float[Array, " n"]], Float[Array, ""]]


def mass_matrix(L: Lagrangian, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, "n n"]:
    """The mass matrix M = ∂²L/∂q̇² (for L₁ of the snakeboard: the aᵢⱼ of (2.27)).

    **Arguments:** `L(q, qdot)` a scalar function; `q`, `qdot` of shape `(n,)`.

    **Returns:** M, shape `(n, n)`, symmetric (constant in q̇ for an L quadratic in q̇).
    """
    return jax.hessian(L, argnums=1)(q, qdot)


def momenta(L: Lagrangian, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, " n"]:
    """The canonical momenta p = ∂L/∂q̇ (1.36); for L₁, (2.31)–(2.37).

    **Arguments:** `L(q, qdot)`; `q`, `qdot` of shape `(n,)`. **Returns:** p, shape `(n,)`.
    """
    return jax.grad(L, argnums=1)(q, qdot)


def energy(L: Lagrangian, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, ""]:
    """The energy E = q̇·∂L/∂q̇ − L, equal to the Hamiltonian (1.37) on the same state.

    **Arguments:** `L(q, qdot)`; `q`, `qdot` of shape `(n,)` [SI]. **Returns:** E, a
    scalar [J for SI coordinates].
    """
    return jnp.dot(qdot, momenta(L, q, qdot)) - L(q, qdot)


def euler_lagrange_terms(
    L: Lagrangian, q: Float[Array, " n"], qdot: Float[Array, " n"]
) -> tuple[Float[Array, "n n"], Float[Array, " n"]]:
    """M and the right-hand side f = ∂L/∂q − (∂²L/∂q̇∂q) q̇ of M q̈ = f + F (1.7), (1.43).

    The mixed term is one forward-mode derivative of p(q, q̇) along q̇.

    **Arguments:** `L(q, qdot)`; `q`, `qdot` of shape `(n,)`.
    **Returns:** `(M, f)`, shapes `(n, n)` and `(n,)`.
    """
    M = mass_matrix(L, q, qdot)
    dL_dq = jax.grad(L, argnums=0)(q, qdot)
    _, mixed = jax.jvp(lambda q_: momenta(L, q_, qdot), (q,), (qdot,))
    return M, dL_dq - mixed


def accelerations(
    L: Lagrangian,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    force: Float[Array, " n"] | None = None,
    *,
    check: bool = True,
    solve: Callable | None = None,
) -> Float[Array, " n"]:
    """q̈ from the Euler–Lagrange equations M q̈ = ∂L/∂q − (∂²L/∂q̇∂q) q̇ + F (1.7), (1.43).

    **Arguments:**
    - `L`: the Lagrangian `L(q, qdot)`, quadratic in the velocities.
    - `q`, `qdot`: shape `(n,)`, SI units.
    - `force`: generalised forces F, shape `(n,)`; zero if `None`.
    - `check`: detect a singular M (eagerly a `ValueError`, under `jit` a run-time error).
    - `solve(M, rhs)`: replaces `jnp.linalg.solve` (e.g. `block_solve` for batches).

    **Raises:** `ValueError` if M is singular: the solve is an LU solve, never a
    pseudo-inverse.
    """
    M, f = euler_lagrange_terms(L, q, qdot)
    if force is not None:
        f = f + force
    M = check_regular(M, "the mass matrix ∂²L/∂q̇²", check)
    return (jnp.linalg.solve if solve is None else solve)(M, f)
