"""Lie brackets of vector fields and the rank of the distribution they generate, by
forward-mode autodiff."""

import warnings
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

VectorField = Callable[[Float[Array, " n"]], Float[Array, " n"]]


def lie_bracket(f: VectorField, g: VectorField) -> VectorField:
    """`[f, g](x) = Dg(x) f(x) − Df(x) g(x)`, each Jacobian–vector product by `jax.jvp`."""

    def bracket(x):
        _, dg_f = jax.jvp(g, (x,), (f(x),))
        _, df_g = jax.jvp(f, (x,), (g(x),))
        return dg_f - df_g

    return bracket


def bracket_fields(fields: Sequence[VectorField], depth: int) -> list[tuple[str, VectorField]]:
    """The fields X₁…X_m and their left-normed brackets up to `depth` (depth 1: the fields).

    Level 2 holds [Xᵢ, Xⱼ] for i < j only (antisymmetry); level k ≥ 3 holds [Xᵢ, B] for
    every field Xᵢ and every B of level k − 1. Left-normed brackets span each level of
    the Lie algebra (Jacobi identity), so the span up to each depth is that of all
    brackets of that length. Names read like "[X1,[X1,X2]]".

    **Raises:** `ValueError` for depth < 1.
    """
    if depth < 1:
        raise ValueError(f"depth must be at least 1, got {depth}")
    base = [(f"X{i + 1}", f) for i, f in enumerate(fields)]
    levels = [base]
    for level in range(2, depth + 1):
        new = []
        for i, (name_i, f_i) in enumerate(base):
            for j, (name_b, f_b) in enumerate(levels[-1]):
                if level == 2 and j <= i:
                    continue
                new.append((f"[{name_i},{name_b}]", lie_bracket(f_i, f_b)))
        levels.append(new)
    return [item for level in levels for item in level]


def numerical_rank(vectors: Float[Array, "K n"], rtol: float = 1e-9) -> int:
    """Number of singular values of `vectors` above `rtol` times the largest (0 if all
    vanish).

    **Arguments:** `vectors` `(K, n)`, one vector a row; `rtol` the relative threshold.

    **Raises:** `ValueError` if the vectors are not finite.
    """
    s = np.asarray(jnp.linalg.svd(jnp.asarray(vectors), compute_uv=False))
    if not np.all(np.isfinite(s)):
        raise ValueError("the accessibility vectors are not finite at this point")
    return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0


def bracket_rank(
    fields: Sequence[VectorField], x: Float[Array, " n"], depth: int, *, rtol: float = 1e-9
) -> int:
    """Rank at `x` of the distribution spanned by the fields and their Lie brackets up to
    `depth` (`bracket_fields`): the Lie algebra rank condition. Full rank n means the
    system is accessible at x (for driftless systems: locally controllable, Chow).

    For a mechanical system, `jaxsnake.analysis.accessibility_rank(system, q, depth)`
    takes the fields from the system (its `kinematic_fields`).

    **Arguments:** `fields`, functions `(n,) -> (n,)`; `x` `(n,)`; `depth` ≥ 1; `rtol`
    as for `numerical_rank`. **Returns:** the rank, an int in 0…n.

    **Raises:** `ValueError` for depth < 1 or non-finite fields at x.
    """
    x = jnp.asarray(x)
    vectors = jnp.stack([f(x) for _, f in bracket_fields(fields, depth)])
    return numerical_rank(vectors, rtol)


def accessibility_rank(fields, x, depth, *, rtol: float = 1e-9) -> int:
    """Deprecated name of `bracket_rank` (`jaxsnake.analysis.accessibility_rank` is the
    one for a system)."""
    warnings.warn(
        "mechanics.accessibility_rank(fields, ...) is deprecated; use mechanics.bracket_rank",
        DeprecationWarning,
        stacklevel=2,
    )
    return bracket_rank(fields, x, depth, rtol=rtol)
