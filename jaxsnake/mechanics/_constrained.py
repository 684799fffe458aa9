"""Constraint one-forms: the extended Lagrangian L₁ and the Lagrange–d'Alembert solve."""

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._checks import check_regular
from ._lagrangian import Lagrangian, euler_lagrange_terms
from ._linalg import broadcast_matmul

ConstraintForms = Callable[[Float[Array, " n"]], Float[Array, "k n"]]
SADDLE_POINT_MATRIX = "the constrained system matrix [[M, -Wᵀ], [W, 0]]"  # what a singular K is called


def extended_lagrangian(L: Lagrangian, constraint_forms: ConstraintForms, n: int) -> Lagrangian:
    """L₁ = L + Σₐ λ̇ₐ ωᵃ(q)·q̇ on the coordinates (q, λ) of length n + k (2.7), (2.8).

    The multipliers λ are extra coordinates: λ is cyclic, so the λ-equations give
    d/dt (ωᵃ·q̇) = 0 (the constraint values are conserved, p_λ = ωᵃ·q̇ (2.34)–(2.35)),
    and the q-equations are the vakonomic equations with multiplier λ̇.

    **Arguments:** `L(q, qdot)`; `constraint_forms(q)` of shape `(k, n)`; `n` the number
    of physical coordinates.

    **Returns:** `L1(Q, Qdot)` on arrays of shape `(n + k,)`, Q = (q, λ).
    """

    def L1(Q, Qdot):
        q, qdot, lamdot = Q[:n], Qdot[:n], Qdot[n:]
        return L(q, qdot) + jnp.sum(lamdot * broadcast_matmul(constraint_forms(q), qdot))

    return L1


def constraint_drift(
    constraint_forms: ConstraintForms, q: Float[Array, " n"], qdot: Float[Array, " n"]
) -> Float[Array, " k"]:
    """Ẇ q̇ = (∂(W(q) q̇)/∂q) q̇, the velocity-dependent part of d/dt (W q̇).

    **Arguments:** `constraint_forms(q)` of shape `(k, n)`; `q`, `qdot` of shape `(n,)`.
    **Returns:** shape `(k,)`, by one `jax.jvp`.
    """
    _, drift = jax.jvp(lambda q_: broadcast_matmul(constraint_forms(q_), qdot), (q,), (qdot,))
    return drift


def saddle_point_solve(
    M: Float[Array, "n n"],
    f: Float[Array, " n"],
    A: Float[Array, "k n"],
    b: Float[Array, " k"],
    *,
    check: bool = True,
    solve: Callable | None = None,
) -> tuple[Float[Array, " n"], Float[Array, " k"]]:
    """Solve M q̈ = f + Aᵀμ, A q̈ = b for (q̈, μ) as one linear system.

    The matrix [[M, −Aᵀ], [A, 0]] is regular iff A has full rank and M is definite on
    ker A; it is the same matrix as the extended mass matrix of L₁ (2.27) up to signs.
    `solve(K, rhs)` replaces `jnp.linalg.solve` (e.g. `block_solve`, for batches).

    **Raises:** `ValueError` if that matrix is singular and `check` (never a
    pseudo-inverse).
    """
    n = M.shape[0]
    K = check_regular(saddle_point_matrix(M, A), SADDLE_POINT_MATRIX, check)
    sol = (jnp.linalg.solve if solve is None else solve)(K, jnp.concatenate([f, b]))
    return sol[:n], sol[n:]


def saddle_point_matrix(M: Float[Array, "n n"], A: Float[Array, "k n"]) -> Float[Array, "N N"]:
    """K = [[M, −Aᵀ], [A, 0]], N = n + k: the matrix of `saddle_point_solve`."""
    k = A.shape[0]
    return jnp.block([[M, -A.T], [A, jnp.zeros((k, k), M.dtype)]])


def constraint_rows(
    constraint_forms: ConstraintForms | None,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    stabilization,
    prescribed: tuple[Float[Array, "r n"], Float[Array, " r"]] | None,
) -> tuple[Float[Array, "k n"], Float[Array, " k"]] | None:
    """(A, b) of the acceleration constraints A q̈ = b of (1.47): the rows W(q) with
    b = −Ẇ q̇ − α W q̇, then the prescribed rows Bᵀ with b = s̈; `None` without either."""
    rows, rhs = [], []
    if constraint_forms is not None:
        W = constraint_forms(q)
        rows.append(W)
        rhs.append(-constraint_drift(constraint_forms, q, qdot) - stabilization * broadcast_matmul(W, qdot))
    if prescribed is not None:
        rows.append(prescribed[0])
        rhs.append(prescribed[1])
    if not rows:
        return None
    return jnp.concatenate(rows), jnp.concatenate(rhs)


def lagrange_dalembert(
    L: Lagrangian,
    constraint_forms: ConstraintForms | None,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    force: Float[Array, " n"] | None = None,
    *,
    stabilization: float = 0.0,
    prescribed: tuple[Float[Array, "r n"], Float[Array, " r"]] | None = None,
    check: bool = True,
    solve: Callable | None = None,
    reverse_rule: bool = False,
) -> tuple[Float[Array, " n"], Float[Array, " k"]]:
    """q̈ and the multipliers λ of the Lagrange–d'Alembert equations (1.47), (3.1).

        M q̈ = ∂L/∂q − (∂²L/∂q̇∂q) q̇ + Wᵀλ + Bν + F,    W q̈ + Ẇ q̇ = −α W q̇,    Bᵀq̈ = s̈.

    The right-hand side −α W q̇ is Baumgarte stabilisation (α = `stabilization`, 1/s):
    it vanishes on the constraint manifold and makes drift off it decay like e^(−αt).
    `prescribed = (Bᵀ, s̈)` adds rheonomic acceleration constraints (a prescribed motion
    of some coordinates, Bᵀq̈ = s̈); their multipliers ν are the generalised forces that
    the motion needs.

    **Arguments:** `L(q, qdot)`; `constraint_forms(q)` of shape `(k, n)`, or `None` for
    none; `q`, `qdot` of shape `(n,)`; `force` F of shape `(n,)`; `solve` as for
    `saddle_point_solve`; `reverse_rule`: reverse-mode derivatives by the adjoint of the
    linear system (`lagrange_dalembert_with_pullback`: one transposed solve and
    directional derivatives of L and W, no third derivative tensor of L formed). The
    values are the same; forward-mode autodiff (`jax.jvp`) through it is not defined.

    **Returns:** `(qddot, multipliers)`: λ (k,) then ν (r,); Wᵀλ is the constraint force.
    Without constraints at all, `(accelerations(...), [])`.

    **Raises:** `ValueError` for a singular system matrix when `check` is set.
    """
    if reverse_rule:
        from ._pullback import lagrange_dalembert_with_pullback  # it builds on this module

        return lagrange_dalembert_with_pullback(
            L, constraint_forms, q, qdot, force, stabilization, prescribed, check, solve
        )
    K, r = lagrange_dalembert_system(L, constraint_forms, q, qdot, force, stabilization, prescribed, check)
    sol = (jnp.linalg.solve if solve is None else solve)(K, r)
    n = q.shape[0]
    return sol[:n], sol[n:]


def lagrange_dalembert_system(
    L: Lagrangian,
    constraint_forms: ConstraintForms | None,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    force: Float[Array, " n"] | None,
    stabilization,
    prescribed: tuple[Float[Array, "r n"], Float[Array, " r"]] | None,
    check: bool,
) -> tuple[Float[Array, "N N"], Float[Array, " N"]]:
    """(K, r) of the linear system K [q̈; λ; ν] = r that `lagrange_dalembert` solves:
    K = [[M, −Aᵀ], [A, 0]] with A the constraint rows (`constraint_rows`) and
    r = [f + F; b]; without constraints K = M and r = f + F. The arguments are those of
    `lagrange_dalembert`. **Raises:** as `lagrange_dalembert`, for a singular K."""
    M, f = euler_lagrange_terms(L, q, qdot)
    if force is not None:
        f = f + force
    constraints = constraint_rows(constraint_forms, q, qdot, stabilization, prescribed)
    if constraints is None:
        return check_regular(M, "the mass matrix ∂²L/∂q̇²", check), f
    A, b = constraints
    K = check_regular(saddle_point_matrix(M, A), SADDLE_POINT_MATRIX, check)
    return K, jnp.concatenate([f, b])


def multiplier_lagrangian(L: Lagrangian, constraint_forms: ConstraintForms, n: int) -> Lagrangian:
    """L_μ = L + Σₐ μₐ ωᵃ(q)·q̇ on the coordinates (q, μ) of length n + k: the multipliers as
    coordinates *without* derivatives, the form of the thesis's variational disk (1.26).

    Its Hessian (1.78) has rank n of n + k (no μ̇ appears), p_μ ≈ 0 are its primary
    constraints, and the integrability conditions of the Hamilton–Jacobi method give back
    W q̇ = 0 as secondary constraints (`guler_system`). Its q-equations are those of L₁
    (`extended_lagrangian`) with μ = λ̇ and W q̇ = 0 (the vakonomic equations).

    **Arguments:** `L(q, qdot)`; `constraint_forms(q)` of shape `(k, n)`; `n` the number
    of physical coordinates.
    """

    def L_mu(Q, Qdot):
        q, qdot, mu = Q[:n], Qdot[:n], Q[n:]
        return L(q, qdot) + jnp.dot(mu, constraint_forms(q) @ qdot)

    return L_mu
