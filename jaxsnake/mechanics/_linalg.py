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

Without that requirement, `pivoted_lu` factors any nonsingular matrix by LU with
partial pivoting, unrolled the same way (`linear_solver="pivoted"`), and
`pivoted_lu_solve` solves with it and with its transpose.
"""

import jax.numpy as jnp
from jaxtyping import Array, Float

LINEAR_SOLVERS = ("lu", "schur", "pivoted")
"""Linear solvers of the equations of motion: "lu" (LAPACK's LU with partial pivoting,
`lu_solve`, the default), "schur" (`schur_solve`, faster in batches; needs the
leading principal minors of M) and "pivoted" (`pivoted_solve`: LU with partial pivoting
in elementwise operations, LAPACK's pivots without a LAPACK call; any nonsingular K)."""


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


def pivoted_lu(A: Float[Array, "k k"]) -> tuple:
    """Gaussian elimination with partial pivoting (LAPACK's pivot, the first largest
    |entry| of the column), unrolled into elementwise operations on the shrinking
    trailing block: E_{k−1} P_{k−1} ⋯ E_0 P_0 A = U, with P_j the swap of rows j and
    p_j ≥ j and E_j = I − f_j e_jᵀ.

    **Returns:** `(rows, swaps, multipliers, det A)`, tuples over the steps j: `rows[j]`
    the row j of U from column j on (k − j,), `swaps[j]` the 0/1 indicator of p_j among
    the rows j.. (k − j,), `multipliers[j]` the entries j+1.. of f_j (k − j − 1,).
    Selections and sums, no gather or scatter: a loop around the solve stays one XLA:CPU
    kernel. A zero pivot (singular A) gives inf/NaN, as LAPACK's solve does."""
    block = A
    det = jnp.ones((), A.dtype)
    rows, swaps, multipliers = [], [], []
    for _ in range(A.shape[0]):
        at_p = jnp.arange(block.shape[0]) == jnp.argmax(jnp.abs(block[:, 0]))
        row_p = jnp.sum(jnp.where(at_p[:, None], block, 0.0), axis=0)
        pivot = row_p[0]
        det = det * jnp.where(at_p[0], pivot, -pivot)
        rest = jnp.where(at_p[1:, None], block[0][None, :], block[1:])  # the rows after the swap
        factors = rest[:, 0] / pivot
        block = rest[:, 1:] - factors[:, None] * row_p[None, 1:]
        rows.append(row_p)
        swaps.append(at_p)
        multipliers.append(factors)
    return tuple(rows), tuple(swaps), tuple(multipliers), det


def _swap_first(x, at_p):
    """x with its first entry and entry p exchanged (`at_p` the 0/1 indicator of p)."""
    x_p = jnp.sum(jnp.where(at_p, x, 0.0))
    return jnp.where(jnp.arange(x.shape[0]) == 0, x_p, jnp.where(at_p, x[0], x))


def pivoted_lu_solve(factors, b: Float[Array, " k"], transpose: bool = False) -> Float[Array, " k"]:
    """A⁻¹b, or A⁻ᵀb with `transpose=True`, from `pivoted_lu(A)`: the row operations
    E_j P_j on b then back substitution in U; for Aᵀ, forward substitution in Uᵀ then
    the transposed row operations P_jᵀ E_jᵀ in reverse order."""
    rows, swaps, multipliers, _ = factors
    k = len(rows)
    if transpose:
        w = [None] * k
        for i in range(k):  # Uᵀ w = b, with U[r, i] = rows[r][i − r]
            s = b[i]
            for r in range(i):
                s = s - rows[r][i - r] * w[r]
            w[i] = s / rows[i][0]
        z = jnp.stack(w)
        for j in reversed(range(k)):
            tail = z[j:]
            tail = jnp.concatenate([tail[:1] - jnp.sum(multipliers[j] * tail[1:]), tail[1:]])
            z = jnp.concatenate([z[:j], _swap_first(tail, swaps[j])])
        return z
    y, tail = [], b
    for j in range(k):
        tail = _swap_first(tail, swaps[j])
        y.append(tail[0])
        tail = tail[1:] - multipliers[j] * tail[0]
    x = [None] * k
    for i in reversed(range(k)):  # U x = y
        s = y[i]
        for c in range(i + 1, k):
            s = s - rows[i][c - i] * x[c]
        x[i] = s / rows[i][0]
    return jnp.stack(x)


def solve_pivoted(
    A: Float[Array, "k k"], b: Float[Array, " k"]
) -> tuple[Float[Array, " k"], Float[Array, ""]]:
    """(A⁻¹b, det A) by Gaussian elimination with partial pivoting (`pivoted_lu`),
    unrolled; for small k."""
    factors = pivoted_lu(A)
    return pivoted_lu_solve(factors, b), factors[3]


def pivoted_solve(A: Float[Array, "k k"], b: Float[Array, " k"]) -> Float[Array, " k"]:
    """A⁻¹b by `pivoted_lu`: Gaussian elimination with partial pivoting, for any
    nonsingular A. A loop that calls it holds no LAPACK call (`jnp.linalg.solve` is one
    per matrix), so XLA:CPU can compile the loop into one kernel, and the adjoint rule of
    `lagrange_dalembert` transposes it with the same factors. No error on a singular A
    (inf/NaN)."""
    return solve_pivoted(A, b)[0]


def pivoted_det(A: Float[Array, "k k"]) -> Float[Array, ""]:
    """det A as the signed product of `pivoted_lu`'s pivots."""
    return pivoted_lu(A)[3]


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
