"""Small dense linear algebra written in elementwise `jnp` operations, for batches.

`jnp.linalg.solve` on CPU calls LAPACK once per matrix. Under `vmap` inside an ODE
right-hand side (a 7 × 7 solve per stage, per step, per batch element) those calls
dominate the cost of a batch. The saddle-point matrices of constrained mechanics,

    K = [[M, C], [A, 0]]   (M n × n, C n × k, A k × n; the extended mass matrix (2.27)
                            with C = Aᵀ = Wᵀ, or Lagrange–d'Alembert's with C = −Wᵀ),

are solved here by the Schur complement S = A M⁻¹ C, with an elimination of M without
pivoting and a pivoted elimination of the small S, unrolled over the static sizes into
operations that vectorise across a batch and fuse. Everything is differentiable.

Requirement: the leading principal minors of M must not vanish (true for every positive
definite kinetic energy, and for the thesis's indefinite (2.25), whose minors are
m, m², m² m r², m²(m r² J₀ − J₀²)); then K is singular exactly where S is.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

LINEAR_SOLVERS = ("lu", "schur")
"""Linear solvers of the equations of motion: "lu" (`jnp.linalg.solve`, LAPACK LU with
partial pivoting, the default) and "schur" (`schur_solve`, faster in batches)."""


def check_linear_solver(name: str) -> str:
    """`name` if it is one of `LINEAR_SOLVERS`. **Raises:** `ValueError` otherwise."""
    if name not in LINEAR_SOLVERS:
        raise ValueError(f"linear_solver must be one of {LINEAR_SOLVERS}, got {name!r}")
    return name


def broadcast_matmul(A, B):
    """A @ B as a broadcast product and a sum (no dot_general, which under vmap on CPU
    becomes a loop of tiny matrix products, or a matrix product across the lanes of a
    batch that XLA hands to Eigen, and a loop holding an Eigen call is not compiled into
    one XLA:CPU kernel: `jaxsnake._xla`). Also W q̇ of the constraint forms (`_constrained`)."""
    if B.ndim == 1:
        return jnp.sum(A * B[None, :], axis=1)
    return jnp.sum(A[:, :, None] * B[None, :, :], axis=1)


def solve_unpivoted(
    A: Float[Array, "n n"], B: Float[Array, "n r"]
) -> tuple[Float[Array, "n r"], Float[Array, ""]]:
    """(A⁻¹B, det A) by Gaussian elimination without pivoting (needs non-vanishing
    leading principal minors of A; a zero pivot gives inf/NaN)."""
    n = A.shape[0]
    Ab = jnp.concatenate([A, B], axis=1)
    det = jnp.ones((), A.dtype)
    for k in range(n):
        pivot = Ab[k, k]
        det = det * pivot
        if k + 1 < n:
            factors = Ab[k + 1 :, k] / pivot
            # the row update by concatenation, not `.at[].add` (the same values): a
            # scatter would keep a loop around this solve from being one XLA:CPU kernel
            below = Ab[k + 1 :, k:] - factors[:, None] * Ab[k, k:][None, :]
            Ab = jnp.concatenate([Ab[: k + 1], jnp.concatenate([Ab[k + 1 :, :k], below], axis=1)])
    U, Y = Ab[:, :n], Ab[:, n:]
    X = [None] * n
    for i in reversed(range(n)):
        row = Y[i]
        for j in range(i + 1, n):
            row = row - U[i, j] * X[j]
        X[i] = row / U[i, i]
    return jnp.stack(X), det


def solve_pivoted(
    A: Float[Array, "k k"], b: Float[Array, " k"]
) -> tuple[Float[Array, " k"], Float[Array, ""]]:
    """(A⁻¹b, det A) by Gaussian elimination with partial pivoting (LAPACK's choice of
    pivot: the first largest |entry|), unrolled; for small k."""
    k = A.shape[0]
    Ab = jnp.concatenate([A, b[:, None]], axis=1)
    idx = jnp.arange(k)
    det = jnp.ones((), A.dtype)
    for j in range(k):
        p = jnp.argmax(jnp.where(idx >= j, jnp.abs(Ab[:, j]), -1.0))
        at_p, at_j = (idx == p)[:, None], (idx == j)[:, None]
        row_p = jnp.sum(jnp.where(at_p, Ab, 0.0), axis=0)
        Ab = jnp.where(at_j, row_p[None, :], jnp.where(at_p, Ab[j][None, :], Ab))
        det = det * jnp.where(p == j, row_p[j], -row_p[j])
        factors = jnp.where(idx > j, Ab[:, j] / row_p[j], 0.0)
        Ab = Ab - factors[:, None] * row_p[None, :]
    x = [None] * k
    for i in reversed(range(k)):
        s = Ab[i, k]
        for j in range(i + 1, k):
            s = s - Ab[i, j] * x[j]
        x[i] = s / Ab[i, i]
    return jnp.stack(x), det


def schur_solve(
    M: Float[Array, "n n"],
    C: Float[Array, "n k"],
    A: Float[Array, "k n"],
    f: Float[Array, " n"],
    b: Float[Array, " k"],
) -> tuple[Float[Array, " n"], Float[Array, " k"], Float[Array, ""]]:
    """Solve `[[M, C], [A, 0]] [x; μ] = [f; b]` by the Schur complement S = A M⁻¹ C:

        S μ = A M⁻¹ f − b,   x = M⁻¹ (f − C μ),   det K = det M · det(−S).

    **Arguments:** `M` (n, n) with non-vanishing leading principal minors, `C` (n, k),
    `A` (k, n), `f` (n,), `b` (k,).

    **Returns:** `(x, μ, det K)`. No error on a singular K (inf/NaN, as
    `jnp.linalg.solve`); use `det K` to detect it.
    """
    k = A.shape[0]
    X, det_M = solve_unpivoted(M, jnp.concatenate([C, f[:, None]], axis=1))
    if k == 0:
        return X[:, 0], jnp.zeros(0, M.dtype), det_M
    XC, xf = X[:, :k], X[:, k]
    S = broadcast_matmul(A, XC)
    mu, det_S = solve_pivoted(S, broadcast_matmul(A, xf) - b)
    x = xf - broadcast_matmul(XC, mu)
    return x, mu, det_M * det_S * (-1.0) ** k


def block_solve(K: Float[Array, "N N"], rhs: Float[Array, " N"], n: int) -> Float[Array, " N"]:
    """K⁻¹ rhs for K = [[M, C], [A, 0]] whose trailing (N − n) × (N − n) block is zero
    (as the extended mass matrix of L₁ (2.27) is by construction), by `schur_solve`."""
    x, mu, _ = schur_solve(K[:n, :n], K[:n, n:], K[n:, :n], rhs[:n], rhs[n:])
    return jnp.concatenate([x, mu])


def block_det(K: Float[Array, "N N"], n: int) -> Float[Array, ""]:
    """det K for K = [[M, C], [A, 0]] (trailing block zero), by the Schur complement."""
    N = K.shape[0]
    return schur_solve(K[:n, :n], K[:n, n:], K[n:, :n], jnp.zeros(n, K.dtype), jnp.zeros(N - n, K.dtype))[2]


def signed_hadamard_ratio(A: Float[Array, "n n"]) -> Float[Array, ""]:
    """det A / Πᵢ‖Aᵢ‖ ∈ [−1, 1]: zero iff A is singular, invariant under row scaling (so
    independent of units), and it changes sign where det A has a simple zero."""
    sign, logdet = jnp.linalg.slogdet(A)
    return sign * jnp.exp(logdet - jnp.sum(jnp.log(jnp.linalg.norm(A, axis=-1))))
