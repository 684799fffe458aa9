"""Lie brackets of vector fields and the accessibility rank, by forward-mode autodiff."""

from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

VectorField = Callable[[Float[Array, " n"]], Float[Array, " n"]]


def lie_bracket(f: VectorField, g: VectorField) -> VectorField:
    """[f, g](x) = Dg(x) f(x) − Df(x) g(x), each Jacobian–vector product by `jax.jvp`."""

    def bracket(x):
        _, dg_f = jax.jvp(g, (x,), (f(x),))
        _, df_g = jax.jvp(f, (x,), (g(x),))
        return dg_f - df_g

    return bracket


def accessibility_fields(fields: Sequence[VectorField], depth: int) -> list[tuple[str, VectorField]]:
    """The fields and their iterated brackets up to `depth` (depth 1: the fields alone).

    Brackets are formed left-normed, [Xᵢ, B] with B of the previous level, which spans
    the same Lie algebra level by level. Names read like "[X1,[X2,X3]]".
    """
    if depth < 1:
        raise ValueError(f"depth must be at least 1, got {depth}")
    base = [(f"X{i + 1}", f) for i, f in enumerate(fields)]
    levels = [base]
    for _ in range(depth - 1):
        new = []
        for name_i, f_i in base:
            for name_b, f_b in levels[-1]:
                if name_i != name_b:
                    new.append((f"[{name_i},{name_b}]", lie_bracket(f_i, f_b)))
        levels.append(new)
    return [item for level in levels for item in level]


def accessibility_rank(
    fields: Sequence[VectorField], x: Float[Array, " n"], depth: int, *, rtol: float = 1e-9
) -> int:
    """Rank of the accessibility distribution at `x`: the span of the fields and their
    Lie brackets up to `depth` (Lie algebra rank condition). Full rank n means the
    system is accessible at x (for driftless systems: locally controllable, Chow).

    The rank is the number of singular values above `rtol` times the largest.
    """
    x = jnp.asarray(x)
    vectors = jnp.stack([f(x) for _, f in accessibility_fields(fields, depth)])
    s = np.asarray(jnp.linalg.svd(vectors, compute_uv=False))
    return int(np.sum(s > rtol * s[0])) if s[0] > 0 else 0
