"""Singular Lagrangians: the rank of the Hessian (1.78), the regular/singular split, the
primary constraints (1.79), (1.84), the canonical Hamiltonian (1.81), Poisson and Dirac
brackets and the first/second-class classification (Dirac, thesis §1.9).

Phase space is (q, p), both of shape `(n,)`; a phase-space function is `f(q, p)` returning
an array (a scalar or a vector of constraints). The Lagrangians are `L(q, qdot)`, at most
quadratic in q̇ (L = ½ q̇ᵀM(q)q̇ + b(q)·q̇ − V(q)), as everywhere in `mechanics`.
"""

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._run_once import run_once_jit
from ._checks import is_concrete
from ._lagrangian import Lagrangian

PhaseFunction = Callable[[Float[Array, " n"], Float[Array, " n"]], Array]

# Default relative tolerance of the rank decisions (to the largest singular value).
RANK_RTOL = 1e-9


def check_lagrangian(L: Lagrangian, q, qdot) -> None:
    """`ValueError` unless `L(q, qdot)` is a scalar and (q, q̇) are finite vectors of one
    length."""
    q, qdot = jnp.asarray(q), jnp.asarray(qdot)
    if q.ndim != 1 or qdot.shape != q.shape:
        raise ValueError(f"q and qdot must be vectors of one length, got shapes {q.shape} and {qdot.shape}")
    if is_concrete(q, qdot) and not (np.all(np.isfinite(np.asarray(q))) and np.all(np.isfinite(qdot))):
        raise ValueError(f"the state is not finite: q = {np.asarray(q)}, qdot = {np.asarray(qdot)}")
    shape = jax.eval_shape(L, q, qdot).shape
    if shape != ():
        raise ValueError(f"the Lagrangian must return a scalar, got an array of shape {shape}")


def numerical_rank(s: np.ndarray, rtol: float, atol: float = 0.0) -> tuple[int, float]:
    """The number of singular values `s` (descending) above max(rtol·s₀, atol), and that
    tolerance."""
    s = np.asarray(s, dtype=float)
    if s.size == 0:
        return 0, float(atol)
    tol = max(rtol * float(s[0]), atol)
    return int(np.sum(s > tol)), tol


class HessianRank(eqx.Module):
    """The rank analysis of the Hessian W = ∂²L/∂q̇ᵢ∂q̇ⱼ (1.78) at a state.

    - `rank`: n − r, the number of singular values above `tolerance`;
    - `singular_values` (n,): descending;
    - `null_space` (n, r): an orthonormal basis of ker W (the right singular vectors);
    - `tolerance`: `rtol` × the largest singular value (rank 0 if W = 0);
    - `hessian` (n, n): W itself.
    """

    rank: int = eqx.field(static=True)
    singular_values: Float[Array, " n"]
    null_space: Float[Array, "n r"]
    tolerance: float = eqx.field(static=True)
    hessian: Float[Array, "n n"]

    @property
    def nullity(self) -> int:
        """r, the number of primary constraints (1.79)."""
        return self.hessian.shape[0] - self.rank


def hessian_rank(
    L: Lagrangian, q: Float[Array, " n"], qdot: Float[Array, " n"], *, rtol: float = RANK_RTOL
) -> HessianRank:
    """The rank of the Hessian (1.78) of `L` at (q, q̇) and a basis of its null space.

    **Arguments:** `L(q, qdot)` scalar; `q`, `qdot` of shape `(n,)`; `rtol`: singular values
    at most `rtol` × the largest count as zero (all of them if W = 0).

    **Raises:** `ValueError` if L is not scalar or the state is not finite.
    """
    check_lagrangian(L, q, qdot)
    W = np.asarray(run_once_jit(jax.hessian(L, argnums=1))(jnp.asarray(q), jnp.asarray(qdot)))
    if not np.all(np.isfinite(W)):
        raise ValueError("the Hessian ∂²L/∂q̇² is not finite at this state")
    _, s, vt = np.linalg.svd(W)
    rank, tol = numerical_rank(s, rtol, atol=np.finfo(float).tiny)
    return HessianRank(
        rank=rank,
        singular_values=jnp.asarray(s),
        null_space=jnp.asarray(vt[rank:].T),
        tolerance=float(tol),
        hessian=jnp.asarray(W),
    )


class SingularSplit(eqx.Module):
    """The split of the coordinates into regular q_a (n − r) and singular q_μ (r) (§1.9):
    `regular`, `singular` are index tuples; `automatic` says whether it was found from the
    Hessian (its null space spanned by the coordinate directions of `singular`)."""

    regular: tuple[int, ...] = eqx.field(static=True)
    singular: tuple[int, ...] = eqx.field(static=True)
    automatic: bool = eqx.field(static=True, default=True)

    @property
    def n(self) -> int:
        return len(self.regular) + len(self.singular)


def singular_split(
    L: Lagrangian,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    singular: Sequence[int] | None = None,
    *,
    rtol: float = RANK_RTOL,
    rank: HessianRank | None = None,
) -> SingularSplit:
    """The regular/singular split of the coordinates at (q, q̇).

    Automatic (`singular=None`): the q_μ are the coordinates whose Hessian rows vanish; this
    is a split when they are r = n − rank of them, i.e. when ker W is spanned by coordinate
    directions. Given (`singular` a sequence of indices): it is a split when there are r of
    them and the block W_aa of the others has full rank n − r, so that p_a = ∂L/∂q̇_a can be
    solved for q̇_a and the p_μ become functions H_μ of (q, p_a) (1.79).

    **Raises:** `ValueError` where the null space is not spanned by coordinate directions
    (and no split was given), or the given split does not match the null space, or
    L / the state is bad (see `hessian_rank`). `rank`: a `HessianRank` already computed
    at this state (saves recomputing it).
    """
    hr = hessian_rank(L, q, qdot, rtol=rtol) if rank is None else rank
    W = np.asarray(hr.hessian)
    n, r = W.shape[0], hr.nullity
    if singular is None:
        rows = np.linalg.norm(W, axis=1)
        scale = float(hr.singular_values[0]) if n else 0.0
        mu = tuple(int(i) for i in np.flatnonzero(rows <= max(rtol * scale, np.finfo(float).tiny)))
        if len(mu) != r:
            raise ValueError(
                f"the Hessian (1.78) has rank {hr.rank} of {n} but its null space is not spanned by "
                f"coordinate directions (null vectors {np.round(np.asarray(hr.null_space).T, 6).tolist()}); "
                "give the singular coordinates explicitly (singular=...)"
            )
        automatic = True
    else:
        mu = tuple(sorted(int(i) for i in singular))
        if len(set(mu)) != len(mu) or any(i < 0 or i >= n for i in mu):
            raise ValueError(
                f"singular must be distinct coordinate indices in [0, {n}), got {tuple(singular)}"
            )
        automatic = False
    a = tuple(i for i in range(n) if i not in mu)
    if len(mu) != r:
        raise ValueError(
            f"the split does not match the Hessian's null space: {len(mu)} singular coordinates "
            f"{mu} given, but the Hessian (1.78) has rank {hr.rank} of {n} (nullity {r})"
        )
    if a:
        Waa = W[np.ix_(a, a)]
        rank_aa, _ = numerical_rank(np.linalg.svd(Waa, compute_uv=False), rtol, np.finfo(float).tiny)
        scale = float(hr.singular_values[0])
        if rank_aa < len(a) or np.linalg.svd(Waa, compute_uv=False)[-1] <= rtol * scale:
            raise ValueError(
                f"the split does not match the Hessian's null space: the block of the regular "
                f"coordinates {a} is singular (rank {rank_aa} of {len(a)}), so p_a cannot be solved "
                "for their velocities"
            )
    return SingularSplit(regular=a, singular=mu, automatic=automatic)


# Traced once per (L, split, shape): the constraints, H₀ and their brackets call this under
# their own transformations (jvp, vmap, jacfwd), and each call would otherwise trace L's
# Hessian again; a transformation of the one traced program is cheaper.
@eqx.filter_jit
def _legendre_blocks(L: Lagrangian, split: SingularSplit, q):
    """M(q) and b(q) of p = M q̇ + b (L quadratic in q̇)."""
    zero = jnp.zeros_like(q)
    M = jax.hessian(L, argnums=1)(q, zero)
    b = jax.grad(L, argnums=1)(q, zero)
    return M, b


def regular_velocities(
    L: Lagrangian,
    split: SingularSplit,
    q: Float[Array, " n"],
    p: Float[Array, " n"],
    qdot_singular: Float[Array, " r"] | None = None,
) -> Float[Array, " n"]:
    """The full velocity q̇ with q̇_a solved from p_a = ∂L/∂q̇_a:
    q̇_a = W_aa⁻¹(p_a − b_a − W_aμ q̇_μ), and q̇_μ as given (0 by default)."""
    a, mu = np.asarray(split.regular, int), np.asarray(split.singular, int)
    M, b = _legendre_blocks(L, split, q)
    vmu = jnp.zeros(len(mu), q.dtype) if qdot_singular is None else jnp.asarray(qdot_singular, q.dtype)
    qdot = jnp.zeros_like(q).at[mu].set(vmu)
    if len(a):
        rhs = p[a] - b[a] - M[np.ix_(a, mu)] @ vmu
        qdot = qdot.at[a].set(jnp.linalg.solve(M[np.ix_(a, a)], rhs))
    return qdot


def primary_constraints(L: Lagrangian, split: SingularSplit) -> PhaseFunction:
    """The primary constraints H'_μ(q, p) = p_μ + H_μ(q, p_a) ≈ 0 (1.79), (1.84), shape `(r,)`.

    −H_μ is p_μ = ∂L/∂q̇_μ at the q̇_a solved from p_a (the q̇_μ drop out where the Hessian
    has constant rank n − r: then W_μμ − W_μa W_aa⁻¹ W_aμ = 0).
    """
    a, mu = np.asarray(split.regular, int), np.asarray(split.singular, int)

    def constraints(q, p):
        M, b = _legendre_blocks(L, split, q)
        if not len(a):
            return p[mu] - b[mu]
        qdot_a = jnp.linalg.solve(M[np.ix_(a, a)], p[a] - b[a])
        return p[mu] - (M[np.ix_(mu, a)] @ qdot_a + b[mu])

    return eqx.filter_jit(constraints)  # traced once, however many brackets take it


def schur_complement(L: Lagrangian, split: SingularSplit, q: Float[Array, " n"]) -> Float[Array, "r r"]:
    """W_μμ − W_μa W_aa⁻¹ W_aμ: zero where the rank of the Hessian is n − r with this split
    (the condition for the H_μ (1.79) to be independent of the q̇_μ)."""
    a, mu = np.asarray(split.regular, int), np.asarray(split.singular, int)
    M, _ = _legendre_blocks(L, split, q)
    if not len(a):
        return M[np.ix_(mu, mu)]
    return M[np.ix_(mu, mu)] - M[np.ix_(mu, a)] @ jnp.linalg.solve(M[np.ix_(a, a)], M[np.ix_(a, mu)])


def canonical_hamiltonian(L: Lagrangian, split: SingularSplit) -> Callable:
    """The canonical Hamiltonian H₀ = p_a q̇_a + p_μ q̇_μ − L (1.81) on the primary surface.

    Returns `H0(q, p, qdot_singular=None)`: q̇_a solved from p_a, p_μ = −H_μ(q, p_a) (so the
    given p_μ are not used), q̇_μ arbitrary (default 0). H₀ does not depend on the q̇_μ
    (the point of (1.81): it is a function of (q, p_a) alone), which the tests check. The
    Güler Hamiltonian of t₀ = t is H'₀ = p₀ + H₀ (1.84).
    """
    mu = np.asarray(split.singular, int)
    phi = primary_constraints(L, split)

    def H0(q, p, qdot_singular=None):
        p_on = p.at[mu].set(p[mu] - phi(q, p))
        qdot = regular_velocities(L, split, q, p_on, qdot_singular)
        return jnp.dot(p_on, qdot) - L(q, qdot)

    return eqx.filter_jit(H0)  # traced once, however many brackets take it


def poisson_bracket(
    f: PhaseFunction, g: PhaseFunction, q: Float[Array, " n"], p: Float[Array, " n"]
) -> Array:
    """{f, g} = ∂f/∂q·∂g/∂p − ∂f/∂p·∂g/∂q at (q, p), by autodiff.

    For vector-valued f (m,) and g (k,) the result is the (m, k) matrix of brackets
    {fᵢ, gⱼ}; scalar f or g drop that axis. Computed as the derivative of f along the
    Hamiltonian vector fields X_gⱼ = (∂gⱼ/∂p, −∂gⱼ/∂q): one reverse pass of g and k forward
    passes of f (cheaper than the full Jacobian of f when nested).
    """
    n = q.shape[0]
    gq, gp = jax.jacrev(g, argnums=(0, 1))(q, p)
    gshape = gq.shape[:-1]

    def along(tq, tp):
        return jax.jvp(f, (q, p), (tq, tp))[1]

    out = jax.vmap(along)(gp.reshape(-1, n), -gq.reshape(-1, n))  # (k, *f.shape)
    return jnp.moveaxis(out, 0, -1).reshape(out.shape[1:] + gshape)


def dirac_bracket(
    f: PhaseFunction,
    g: PhaseFunction,
    second_class: PhaseFunction,
    q: Float[Array, " n"],
    p: Float[Array, " n"],
) -> Array:
    """The Dirac bracket {f, g}* = {f, g} − {f, χ_s} C⁻¹_{st} {χ_t, g}, C_{st} = {χ_s, χ_t},
    for second-class constraints χ = `second_class(q, p)` of shape `(s,)` (Dirac; §1.9).

    **Raises:** `ValueError` (eagerly) if C is singular: the χ are not all second class.
    """
    C = poisson_bracket(second_class, second_class, q, p)
    if is_concrete(C):
        s = np.linalg.svd(np.asarray(C), compute_uv=False)
        if s.size and (s[-1] <= RANK_RTOL * max(s[0], 1.0)):
            raise ValueError(
                f"the bracket matrix of the constraints is singular (singular values {s.tolist()}): "
                "they are not all second class, so there is no Dirac bracket"
            )
    fchi = poisson_bracket(f, second_class, q, p)
    chig = poisson_bracket(second_class, g, q, p)
    correction = jnp.tensordot(fchi, jnp.linalg.solve(C, chig), axes=([-1], [0]))
    return poisson_bracket(f, g, q, p) - correction


class ConstraintClasses(eqx.Module):
    """First/second-class classification of constraints by their bracket matrix (§1.9).

    - `matrix` (m, m): P_ij = {φᵢ, φⱼ} on the constraint surface;
    - `rank`: rank of P = the number of second-class constraints (even);
    - `classes`: per constraint `"first"` (its brackets with all constraints vanish) or
      `"second"`;
    - `first_class_combinations`: m − rank, the number of independent first-class
      combinations (equal to the count of `"first"` unless some combination of second-class
      labelled constraints is first class).
    """

    matrix: Float[Array, "m m"]
    rank: int = eqx.field(static=True)
    classes: tuple[str, ...] = eqx.field(static=True)
    first_class_combinations: int = eqx.field(static=True)


def classify_constraints(
    constraints: PhaseFunction,
    q: Float[Array, " n"],
    p: Float[Array, " n"],
    *,
    rtol: float = RANK_RTOL,
    atol: float = 1e-9,
) -> ConstraintClasses:
    """Classify the constraints φ = `constraints(q, p)` (m,) at a point of their surface:
    the rank of P = {φ, φ} (relative tolerance `rtol`, absolute `atol`) is the number of
    second-class constraints; a constraint whose row of P vanishes is first class."""
    P = np.asarray(poisson_bracket(constraints, constraints, q, p))
    m = P.shape[0]
    s = np.linalg.svd(P, compute_uv=False) if m else np.zeros(0)
    rank, tol = numerical_rank(s, rtol, atol)
    rows = np.linalg.norm(P, axis=1) if m else np.zeros(0)
    classes = tuple("first" if rows[i] <= tol else "second" for i in range(m))
    return ConstraintClasses(
        matrix=jnp.asarray(P), rank=rank, classes=classes, first_class_combinations=m - rank
    )


def constraint_form_rank(
    constraint_forms: Callable, q: Float[Array, " n"], *, rtol: float = RANK_RTOL
) -> tuple[int, Float[Array, " k"]]:
    """The rank of the constraint one-forms W(q) (k × n) and their singular values; for the
    snakeboard (2.4)–(2.5) it drops from 2 to 1 at φ = ±π/2."""
    s = np.linalg.svd(np.asarray(constraint_forms(jnp.asarray(q))), compute_uv=False)
    rank, _ = numerical_rank(s, rtol, np.finfo(float).tiny)
    return rank, jnp.asarray(s)
