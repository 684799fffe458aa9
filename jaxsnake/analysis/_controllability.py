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

from ..mechanics import as_float, bracket_fields, lie_bracket, numerical_rank
from ..systems import AbstractSystem, num_coordinates

VectorField = Callable[[Float[Array, " n"]], Float[Array, " n"]]


def kinematic_fields(system: AbstractSystem) -> list[VectorField]:
    """Vector fields spanning the constraint distribution ker W(q) of `system`: its
    `kinematic_fields()` hook (the snakeboard, the rolling disk and the Heisenberg system
    give their own basis, often smooth through points where W loses rank; any other
    system gets `projection_fields`). Each field maps q (n,) to a velocity (n,)."""
    return list(system.kinematic_fields())


def accessibility_vectors(
    system: AbstractSystem, q: Float[Array, " n"], depth: int, fields: list[VectorField] | None = None
) -> tuple[list[str], Float[Array, "K n"]]:
    """The kinematic fields and their left-normed brackets up to `depth`, evaluated at q.

    Brackets `[f, g](q) = Dg f − Df g` are formed by forward-mode autodiff (`jax.jvp`), see
    `jaxsnake.mechanics.lie_bracket`, as listed by `bracket_fields`.

    **Arguments:** `system`; `q` of shape (n,) [SI units]; `depth` ≥ 1; `fields` to use
    instead of `kinematic_fields(system)`.

    **Returns:** `(names, vectors)` with names like "[X1,[X1,X2]]" and `vectors` (K, n).

    **Raises:** `ValueError` for depth < 1 or q of the wrong length.
    """
    n = num_coordinates(system)
    q = as_float(q)
    if q.shape != (n,):
        raise ValueError(f"q must have shape ({n},) for {type(system).__name__}, got {q.shape}")
    fields = kinematic_fields(system) if fields is None else list(fields)
    named = bracket_fields(fields, depth)
    names = [name for name, _ in named]
    evaluate = eqx.filter_jit(lambda x: jnp.stack([f(x) for _, f in named]))
    return names, evaluate(q)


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
    flag D ⊂ D + [D, D] ⊂ …).

    **Arguments:** `system` (its `kinematic_fields`); `q` `(n,)`; `max_depth` ≥ 1;
    `rtol` as for `numerical_rank`. **Returns:** a tuple of `max_depth` ints,
    non-decreasing; the last equals n where the system is accessible at q.

    **Raises:** `ValueError` for `max_depth` < 1 or fields that are not finite at q.
    """
    if max_depth < 1:
        raise ValueError(f"max_depth must be at least 1, got {max_depth}")
    names, vectors = accessibility_vectors(system, q, max_depth)
    depths = np.array([name.count("[") + 1 for name in names])
    return tuple(numerical_rank(vectors[depths <= d], rtol) for d in range(1, max_depth + 1))


def bracket_at(f: VectorField, g: VectorField, q: Float[Array, " n"]) -> Float[Array, " n"]:
    """`[f, g](q) = Dg(q) f(q) − Df(q) g(q)` (a convenience for checks and notebooks)."""
    return jax.jit(lie_bracket(f, g))(as_float(q))
