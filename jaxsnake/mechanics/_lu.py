"""LAPACK's LU solve of one right-hand side, without the row permutation.

`jnp.linalg.solve(A, b)` factors A (LAPACK's getrf), turns getrf's pivots into a
permutation (on CPU a while loop of its own, compiled with every copy of the solve in a
program), permutes b and makes two triangular solves. Factoring the augmented [A | b]
instead lets getrf apply the row swaps and the forward elimination to b itself: what is
left is one triangular solve with U. It is the same LU with partial pivoting (the pivots
depend on A's columns only), so the solution agrees with `jnp.linalg.solve`'s to
round-off, and a program holds one loop and one LAPACK call fewer per solve (the thesis
board's `simulate`: 237 → 211 kernels).
"""

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Float


def _eliminate(A: Float[Array, "k k"], b: Float[Array, " k"]) -> Float[Array, " k"]:
    k = A.shape[0]
    factors, _, _ = lax.linalg.lu(jnp.concatenate([A, b[:, None]], axis=1))
    return lax.linalg.triangular_solve(factors[:, :k], factors[:, k:], left_side=True, lower=False)[:, 0]


def lu_solve(A: Float[Array, "k k"], b: Float[Array, " k"]) -> Float[Array, " k"]:
    """A⁻¹b by LAPACK's LU with partial pivoting of [A | b] (the module's note): one
    factorisation and one triangular solve, no permutation.

    Differentiated as `jnp.linalg.solve` is (`lax.custom_linear_solve`: tangents and
    cotangents are solves with A and Aᵀ, A's derivative through A x); the transposed
    solve factors [Aᵀ | c] the same way. No error on a singular A (inf/NaN).

    **Arguments:** `A` (k, k), `b` (k,). **Returns:** x (k,).
    """
    fixed = lax.stop_gradient(A)
    return lax.custom_linear_solve(
        lambda x: A @ x,
        b,
        solve=lambda _, rhs: _eliminate(fixed, rhs),
        transpose_solve=lambda _, rhs: _eliminate(fixed.T, rhs),
    )
