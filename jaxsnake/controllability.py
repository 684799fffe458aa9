"""Controllability of a constrained system: Lie brackets of its kinematic fields and the
rank of the accessibility distribution (Lie algebra rank condition).

A system's *kinematic fields* span its constraint distribution D = ker W(q): the
velocities that satisfy the constraints. For a driftless system q̇ = Σ uᵢ Xᵢ(q) with
such fields, Chow's theorem says the system is locally controllable at q when the
fields and their iterated brackets span the tangent space there. For the snakeboard
this is the result of Lewis, Ostrowski, Murray and Burdick (ICRA 1994) that the thesis
quotes in its §3; for the rolling disk and the Heisenberg system (§1.3, §1.8) it is the
classical example of a nonholonomic (non-integrable) distribution.

This module knows systems and mechanics; it knows nothing of integration.
"""

from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .mechanics import lie_bracket
from .systems import AbstractSystem, num_coordinates

VectorField = Callable[[Float[Array, " n"]], Float[Array, " n"]]


def projection_fields(system: AbstractSystem) -> list[VectorField]:
    """n fields spanning ker W(q), for any system: Xᵢ(q) = P(q) eᵢ with the Euclidean
    projection P = 1 − Wᵀ(W Wᵀ)⁻¹W onto ker W.

    They are smooth wherever W has full rank, and since they span D pointwise, the
    brackets of any depth span the same distributions as those of any other basis of D.
    At a rank loss of W (W Wᵀ singular) they are not defined.
    """
    n = num_coordinates(system)

    def field(i):
        def X(q):
            W = system.constraint_forms(q)
            e = jnp.zeros(n, q.dtype).at[i].set(1.0)
            return e - W.T @ jnp.linalg.solve(W @ W.T, W @ e)

        return X

    return [field(i) for i in range(n)]


def kinematic_fields(system: AbstractSystem) -> list[VectorField]:
    """Vector fields spanning the constraint distribution ker W(q) of `system`.

    A system that defines `kinematic_fields()` (the snakeboard, the rolling disk, the
    Heisenberg system) provides its own basis, often smooth through points where W
    loses rank; any other system gets `projection_fields`. Each field maps q (n,) to a
    velocity (n,).
    """
    if hasattr(system, "kinematic_fields"):
        return list(system.kinematic_fields())
    return projection_fields(system)


def bracket_fields(fields: list[VectorField], depth: int) -> list[tuple[str, VectorField]]:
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


def accessibility_vectors(
    system: AbstractSystem, q: Float[Array, " n"], depth: int, fields: list[VectorField] | None = None
) -> tuple[list[str], Float[Array, "K n"]]:
    """The kinematic fields and their left-normed brackets up to `depth`, evaluated at q.

    Brackets [f, g](q) = Dg f − Df g are formed by forward-mode autodiff (`jax.jvp`), see
    `jaxsnake.mechanics.lie_bracket`, as listed by `bracket_fields`.

    **Arguments:** `system`; `q` of shape (n,) [SI units]; `depth` ≥ 1; `fields` to use
    instead of `kinematic_fields(system)`.

    **Returns:** `(names, vectors)` with names like "[X1,[X1,X2]]" and `vectors` (K, n).

    **Raises:** `ValueError` for depth < 1 or q of the wrong length.
    """
    n = num_coordinates(system)
    q = jnp.asarray(q, dtype=jnp.result_type(float))
    if q.shape != (n,):
        raise ValueError(f"q must have shape ({n},) for {type(system).__name__}, got {q.shape}")
    fields = kinematic_fields(system) if fields is None else list(fields)
    named = bracket_fields(fields, depth)
    names = [name for name, _ in named]
    evaluate = eqx.filter_jit(lambda x: jnp.stack([f(x) for _, f in named]))
    return names, evaluate(q)


def numerical_rank(vectors: Float[Array, "K n"], rtol: float = 1e-9) -> int:
    """Number of singular values of `vectors` above `rtol` times the largest (0 if all
    vanish)."""
    s = np.asarray(jnp.linalg.svd(jnp.asarray(vectors), compute_uv=False))
    if not np.all(np.isfinite(s)):
        raise ValueError("the accessibility vectors are not finite at this configuration")
    return int(np.sum(s > rtol * s[0])) if s.size and s[0] > 0 else 0


def accessibility_rank(
    system: AbstractSystem,
    q: Float[Array, " n"],
    depth: int = 3,
    *,
    rtol: float = 1e-9,
    fields: list[VectorField] | None = None,
) -> int:
    """Rank at q of the accessibility distribution of the kinematic fields to `depth`.

    Lie algebra rank condition: rank n (the number of coordinates) means the driftless
    system q̇ = Σ uᵢ Xᵢ(q) is locally controllable at q (Chow). Full rank: rolling disk
    4 at depth 3, kinematic Heisenberg 3 at depth 2 ([X₁, X₂] = −2∂z), snakeboard 5 at
    depth 3 for cos φ ≠ 0 (Lewis et al. 1994). At φ = ±π/2 the snakeboard's rolling field
    vanishes with its first brackets, and the rank drops (3 at depth 3, 4 at depth 4).

    **Arguments:** `system`; `q` (n,); `depth` ≥ 1; `rtol` relative singular value
    threshold; `fields` to override `kinematic_fields(system)`.

    **Raises:** `ValueError` for depth < 1, q of the wrong shape, or non-finite fields
    (e.g. `projection_fields` where W loses rank).
    """
    _, vectors = accessibility_vectors(system, q, depth, fields)
    return numerical_rank(vectors, rtol)


def rank_by_depth(
    system: AbstractSystem, q: Float[Array, " n"], max_depth: int = 3, *, rtol: float = 1e-9
) -> tuple[int, ...]:
    """`accessibility_rank` at q for depths 1, …, `max_depth` (the growth vector of the
    flag D ⊂ D + [D, D] ⊂ …)."""
    if max_depth < 1:
        raise ValueError(f"max_depth must be at least 1, got {max_depth}")
    names, vectors = accessibility_vectors(system, q, max_depth)
    depths = np.array([name.count("[") + 1 for name in names])
    return tuple(numerical_rank(vectors[depths <= d], rtol) for d in range(1, max_depth + 1))


def bracket_at(f: VectorField, g: VectorField, q: Float[Array, " n"]) -> Float[Array, " n"]:
    """[f, g](q) = Dg(q) f(q) − Df(q) g(q) (a convenience for checks and notebooks)."""
    return jax.jit(lie_bracket(f, g))(jnp.asarray(q, dtype=jnp.result_type(float)))
