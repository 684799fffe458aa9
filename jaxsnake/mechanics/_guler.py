"""Güler's Hamilton–Jacobi formulation of constrained systems (thesis §1.9, (1.83)–(1.87)):
the integrability conditions, the constraints they generate generation by generation, the
dt_μ they fix, and the total differential equations of the complete system along t.

With the singular coordinates q_μ as extra "times" t_μ, the Hamiltonians are H'₀ = p₀ + H₀
and H'_μ = p_μ + H_μ (1.84). The motion is

    dq_a = ∂H'_α/∂p_a dt_α,  dp_a = −∂H'_α/∂q_a dt_α            (1.85)
    dp_μ = −∂H'_α/∂q_μ dt_α,  dz = (−H_α + p_a ∂H'_α/∂p_a) dt_α  (1.86)

(α = 0, 1, …, r; t₀ = t), integrable where dφ = {φ, H'₀} dt + {φ, H'_μ} dt_μ = 0 for every
constraint φ. Along t these conditions are linear in v_μ = dt_μ/dt; where they fix some v_μ
those follow, where they cannot hold for any v they are new constraints, and the rest of the
v_μ (gauge freedom: first-class primary constraints) are the user's t_μ(t).
"""

from collections.abc import Callable, Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._run_once import run_once_jit
from ._lagrangian import Lagrangian, momenta
from ._singular import (
    RANK_RTOL,
    ConstraintClasses,
    HessianRank,
    PhaseFunction,
    SingularSplit,
    canonical_hamiltonian,
    check_lagrangian,
    hessian_rank,
    numerical_rank,
    primary_constraints,
    schur_complement,
    singular_split,
)

# Generations of constraints tried before giving up (primary = generation 1).
MAX_GENERATIONS = 8
"""The default bound on the generations of constraints `guler_system` derives before it
raises `ValueError` (the iteration did not close)."""
# Step (relative to 1 + |x|) of the central differences for the gradients of the conditions,
# and the relative rank tolerance used with those gradients (their error is about 1e-10).
FD_STEP = 1e-5
FD_RANK_RTOL = 1e-6


def _pivots(A: np.ndarray, count: int) -> list[int]:
    """`count` column indices of A chosen greedily by Gram–Schmidt with pivoting (a
    well-conditioned set of independent columns)."""
    A = np.array(A, dtype=float, copy=True)
    chosen: list[int] = []
    for _ in range(count):
        norms = np.linalg.norm(A, axis=0)
        norms[chosen] = -1.0
        j = int(np.argmax(norms))
        chosen.append(j)
        u = A[:, j] / norms[j]
        A = A - np.outer(u, u @ A)
    return sorted(chosen)


def _concat(functions: Sequence[PhaseFunction]) -> PhaseFunction:
    def all_constraints(q, p):
        return jnp.concatenate([jnp.atleast_1d(f(q, p)) for f in functions])

    return all_constraints


def _fields(primary: PhaseFunction, H0: Callable, q, p):
    """The Hamiltonian vector fields X_g = (∂g/∂p, −∂g/∂q) of H'₀ and of the H'_μ at (q, p),
    as the (1 + r, n) q- and p-parts: a bracket {φ, g} is the derivative of φ along X_g."""
    dH0q, dH0p = jax.grad(H0, argnums=(0, 1))(q, p)
    dPq, dPp = jax.jacrev(primary, argnums=(0, 1))(q, p)
    return jnp.concatenate([dH0p[None], dPp]), -jnp.concatenate([dH0q[None], dPq])


def _conditions(constraints: PhaseFunction, primary: PhaseFunction, H0: Callable):
    """(C, h) of the conditions h + C v = 0: C = {φ, H'_μ} (m, r), h = {φ, H'₀} (m,).

    One batch of derivatives of φ along the 1 + r fields (`_fields`), not one for h and
    another for C: φ of a later generation holds these conditions, and each derivative of
    it is traced and compiled again wherever it is differentiated further."""

    def conditions(q, p):
        tq, tp = _fields(primary, H0, q, p)
        d = jax.vmap(lambda tq_, tp_: jax.jvp(constraints, (q, p), (tq_, tp_))[1])(tq, tp)
        return d[1:].T, d[0]

    return conditions


def _reduced_conditions(conditions, rows_fixed, cols_fixed, rows_left):
    """ψ = h_N − C_NK C_RK⁻¹ h_R: what is left of the conditions of rows N once rows R have
    fixed v_K (the Schur complement of the C-part vanishes where rank C = |R|)."""
    R, K, N = (np.asarray(x, int) for x in (rows_fixed, cols_fixed, rows_left))

    def reduced(q, p):
        C, h = conditions(q, p)
        if not len(R):
            return h[N]
        return h[N] - C[np.ix_(N, K)] @ jnp.linalg.solve(C[np.ix_(R, K)], h[R])

    return reduced


def _project(constraints: PhaseFunction, n: int, x, iterations: int = 12):
    """Minimum-norm Newton steps x ← x − Jᵀ(J Jᵀ)⁻¹φ(x) from x = (q, p) onto the surface φ = 0
    (independent constraints: J has full row rank)."""

    def phi(x_):
        return constraints(x_[:n], x_[n:])

    def step(x_, _):
        J = jax.jacfwd(phi)(x_)
        dx = J.T @ jnp.linalg.solve(J @ J.T, phi(x_))
        return x_ - dx, None

    x, _ = jax.lax.scan(step, x, None, length=iterations)
    return x, phi(x)


def _generation_stats(L, split, constraints, primary, H0, n):
    """One compiled, vmapped evaluation at points x = (q, p) of what a generation needs: the
    constraints Φ and their Jacobian, C = {Φ, H'_μ} and h = {Φ, H'₀}."""

    def one(x):
        def phi(y):
            value = constraints(y[:n], y[n:])
            return value, value

        # C and h from the Jacobian (J_q X_q + J_p X_p), not by differentiating φ again.
        J, value = jax.jacfwd(phi, has_aux=True)(x)
        tq, tp = _fields(primary, H0, x[:n], x[n:])
        d = J[:, :n] @ tq.T + J[:, n:] @ tp.T  # (m, 1 + r): h, then the columns of C
        return value, J, d[:, 1:], d[:, 0]

    return run_once_jit(jax.vmap(one))


def _classes(J, n: int, rtol: float, atol: float) -> ConstraintClasses:
    """The classification from the constraints' Jacobian J = [∂φ/∂q, ∂φ/∂p]:
    P = J_q J_pᵀ − J_p J_qᵀ = {φ, φ}."""
    P = J[:, :n] @ J[:, n:].T - J[:, n:] @ J[:, :n].T
    m = P.shape[0]
    s = np.linalg.svd(P, compute_uv=False) if m else np.zeros(0)
    rank, tol = numerical_rank(s, rtol, atol)
    rows = np.linalg.norm(P, axis=1)
    classes = tuple("first" if rows[i] <= tol else "second" for i in range(m))
    return ConstraintClasses(
        matrix=jnp.asarray(P), rank=rank, classes=classes, first_class_combinations=m - rank
    )


class ConstraintGeneration(eqx.Module):
    """One generation of constraints: `generation` (1 = primary), `indices` into the complete
    set, `values` at the reference point and `origin` ("primary: p_mu + H_mu (1.79)" or the
    integrability conditions of the previous generation)."""

    generation: int = eqx.field(static=True)
    indices: tuple[int, ...] = eqx.field(static=True)
    origin: str = eqx.field(static=True)
    values: Float[Array, " m"]


class GulerSystem(eqx.Module):
    """The complete Hamilton–Jacobi (Güler) system of a Lagrangian, as analysed at a state.

    - `n`; `hessian` (`HessianRank`); `split` (`SingularSplit`);
    - `lagrangian`, `hamiltonian` H₀(q, p) (1.81), `primary` H'_μ(q, p) (1.79), `constraints`
      (q, p) → all constraints (m,), in generations (`generations`);
    - `fixed_times`: the singular coordinates whose dt_μ/dt the integrability conditions fix;
      `free_times`: those left free (first class: the user supplies t_μ(t));
    - `rows_fixed`: the conditions used to fix them;
    - `classes`: the first/second-class classification of the complete set;
    - `reference`: the phase-space point (q, p) of the analysis (projected onto the surface);
    - `integrable`: True when the conditions closed (the set is complete).
    """

    n: int = eqx.field(static=True)
    hessian: HessianRank
    split: SingularSplit
    lagrangian: Callable
    hamiltonian: Callable
    primary: Callable
    constraints: Callable
    generations: tuple[ConstraintGeneration, ...]
    fixed_times: tuple[int, ...] = eqx.field(static=True)
    free_times: tuple[int, ...] = eqx.field(static=True)
    rows_fixed: tuple[int, ...] = eqx.field(static=True)
    classes: ConstraintClasses
    reference: Float[Array, " 2n"]
    integrable: bool = eqx.field(static=True)

    @property
    def num_constraints(self) -> int:
        return sum(len(g.indices) for g in self.generations)

    def time_velocities(
        self, q: Float[Array, " n"], p: Float[Array, " n"], v_free: Float[Array, " f"] | None = None
    ) -> Float[Array, " r"]:
        """v_μ = dt_μ/dt: the fixed ones from the integrability conditions,
        v_K = −C_RK⁻¹(h_R + C_RF v_F), the free ones v_F as given (0 if `None`)."""
        r = len(self.split.singular)
        v = jnp.zeros(r, q.dtype)
        F = np.asarray(self.free_times, int)
        vF = jnp.zeros(len(F), q.dtype) if v_free is None else jnp.asarray(v_free, q.dtype)
        v = v.at[F].set(vF)
        if self.fixed_times:
            K, R = np.asarray(self.fixed_times, int), np.asarray(self.rows_fixed, int)
            C, h = _conditions(self.constraints, self.primary, self.hamiltonian)(q, p)
            rhs = h[R] + C[np.ix_(R, F)] @ vF
            v = v.at[K].set(-jnp.linalg.solve(C[np.ix_(R, K)], rhs))
        return v

    def flow(
        self, q: Float[Array, " n"], p: Float[Array, " n"], v_free: Float[Array, " f"] | None = None
    ) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, ""], Float[Array, " r"]]:
        """(dq/dt, dp/dt, dz/dt, v) in one pass: `time_velocities` and `total_differentials`
        sharing the gradients of H₀ and H'_μ (the Hamiltonian fields X_H₀, X_H'_μ, along which
        the constraints are differentiated for h = {φ, H₀} and C = {φ, H'_μ})."""
        a, mu = np.asarray(self.split.regular, int), np.asarray(self.split.singular, int)
        r = len(mu)
        H0, (dH0q, dH0p) = jax.value_and_grad(self.hamiltonian, argnums=(0, 1))(q, p)
        prim = self.primary(q, p)
        dPq, dPp = jax.jacrev(self.primary, argnums=(0, 1))(q, p)
        F = np.asarray(self.free_times, int)
        vF = jnp.zeros(len(F), q.dtype) if v_free is None else jnp.asarray(v_free, q.dtype)
        v = jnp.zeros(r, q.dtype).at[F].set(vF)
        if self.fixed_times:
            K, R = np.asarray(self.fixed_times, int), np.asarray(self.rows_fixed, int)
            tq = jnp.concatenate([dH0p[None], dPp])
            tp = -jnp.concatenate([dH0q[None], dPq])

            def along(tq_, tp_):
                return jax.jvp(self.constraints, (q, p), (tq_, tp_))[1][R]

            d = jax.vmap(along)(tq, tp)  # (1 + r, |R|): h_R, then the columns of C_R
            h, C = d[0], d[1:].T
            v = v.at[K].set(-jnp.linalg.solve(C[:, K], h + C[:, F] @ vF))
        dHq = dH0q + v @ dPq
        dHp = dH0p + v @ dPp
        Hmu = prim - p[mu]
        dz = (-H0 + jnp.dot(p[a], dH0p[a])) + jnp.dot(v, -Hmu + dPp[:, a] @ p[a])
        return dHp, -dHq, dz, v

    def total_differentials(
        self, q: Float[Array, " n"], p: Float[Array, " n"], v: Float[Array, " r"]
    ) -> tuple[Float[Array, " n"], Float[Array, " n"], Float[Array, ""]]:
        """(dq/dt, dp/dt, dz/dt) of (1.85)–(1.86) with dt₀ = dt, dt_μ = v_μ dt.

        With H_T = H₀ + v_μ H'_μ (1.80) at fixed v: dq = ∂H_T/∂p (so dq_μ = v_μ),
        dp = −∂H_T/∂q and dz = (−H₀ + p_a ∂H₀/∂p_a) + v_μ(−H_μ + p_a ∂H_μ/∂p_a).
        """
        a, mu = np.asarray(self.split.regular, int), np.asarray(self.split.singular, int)

        def HT(q_, p_):
            return self.hamiltonian(q_, p_) + jnp.dot(v, self.primary(q_, p_))

        dHq, dHp = jax.grad(HT, argnums=(0, 1))(q, p)
        # Regular parts for dz: H₀ and H_μ = H'_μ − p_μ.
        H0, dH0p = jax.value_and_grad(self.hamiltonian, argnums=1)(q, p)
        Hmu = self.primary(q, p) - p[mu]
        dHmup = jax.jacfwd(self.primary, argnums=1)(q, p)
        dz = (-H0 + jnp.dot(p[a], dH0p[a])) + jnp.dot(v, -Hmu + dHmup[:, a] @ p[a])
        return dHp, -dHq, dz


def guler_system(
    L: Lagrangian,
    q: Float[Array, " n"],
    qdot: Float[Array, " n"],
    *,
    singular: Sequence[int] | None = None,
    rtol: float = RANK_RTOL,
    atol: float = 1e-9,
    max_generations: int = MAX_GENERATIONS,
    samples: int = 3,
    seed: int = 0,
) -> GulerSystem:
    """Analyse a (possibly singular) Lagrangian at a state and build its complete
    Hamilton–Jacobi system (§1.9).

    1. Rank of the Hessian (1.78) and the split q = (q_a, q_μ) (`singular_split`).
    2. Primary constraints H'_μ = p_μ + H_μ (1.79), (1.84) and H₀ (1.81).
    3. Generation by generation, the integrability conditions dφ = 0 for every constraint φ
       found so far, by brackets: h + C v = 0 with h = {φ, H'₀}, C = {φ, H'_μ}, v = dt_μ/dt
       ((1.82) with the v_μ of (1.80) as the dt_μ/dt). Where rank C < m, the conditions left
       after fixing v (ψ = h_N − C_NK C_RK⁻¹ h_R) that do not vanish on the constraint surface
       are the next generation; a condition that vanishes there is identically satisfied.
       "Vanishes on the surface" is tested at the reference point and at `samples` points
       near it projected onto the surface (seeded by `seed`), to `atol` × (1 + |∇ψ||x|).
    4. When no new constraint appears, the set is complete: the v_K the conditions fix and
       the free v_F (gauge) are recorded, and the set is classified (first/second class).

    **Arguments:** `L(q, qdot)` scalar, at most quadratic in q̇; `q`, `qdot` `(n,)`: the
    state (p = ∂L/∂q̇ there); `singular`: indices of q_μ, for a null space not spanned by
    coordinate directions; `rtol`: rank tolerance; `max_generations`: the bound.

    **Raises:** `ValueError` for a non-scalar L, a non-finite state, a split that does not
    match the Hessian's null space, a Hessian whose rank is not constant near the state,
    contradictory conditions (a constraint 1 ≈ 0), or conditions that do not close within
    `max_generations` generations.
    """
    check_lagrangian(L, q, qdot)
    q = jnp.asarray(q, dtype=jnp.result_type(float))
    qdot = jnp.asarray(qdot, dtype=q.dtype)
    n = q.shape[0]
    if not (isinstance(max_generations, int) and max_generations >= 1):
        raise ValueError(f"max_generations must be a positive integer, got {max_generations!r}")
    hr = hessian_rank(L, q, qdot, rtol=rtol)
    split = singular_split(L, q, qdot, singular, rtol=rtol, rank=hr)
    p = run_once_jit(lambda q_, v_: momenta(L, q_, v_))(q, qdot)
    x0 = jnp.concatenate([q, p])
    r = len(split.singular)
    H0 = canonical_hamiltonian(L, split)
    H0_qp = lambda q_, p_: H0(q_, p_)  # noqa: E731

    if r == 0:
        empty = lambda q_, p_: jnp.zeros(0, q_.dtype)  # noqa: E731
        return GulerSystem(
            n=n, hessian=hr, split=split, lagrangian=L, hamiltonian=H0_qp, primary=empty,
            constraints=empty, generations=(), fixed_times=(), free_times=(), rows_fixed=(),
            classes=_classes(np.zeros((0, 2 * n)), n, rtol, atol), reference=x0,
            integrable=True,
        )  # fmt: skip

    primary = primary_constraints(L, split)
    functions: list[PhaseFunction] = [primary]
    sizes = [r]
    generations = [(1, "primary: H'_mu = p_mu + H_mu (1.79), (1.84)")]
    rng = np.random.default_rng(seed)
    scale = 1.0 + float(jnp.max(jnp.abs(x0)))
    schur_scale = max(float(hr.singular_values[0]), np.finfo(float).tiny) if n else 1.0

    # Constant rank near the state: the Schur complement of W_aa vanishes at nearby q.
    near = q + 0.1 * (1.0 + float(jnp.max(jnp.abs(q)))) * jnp.asarray(rng.standard_normal((4, n)))
    S = np.asarray(run_once_jit(jax.vmap(lambda q_: schur_complement(L, split, q_)))(near))
    if np.max(np.abs(S)) > 1e3 * rtol * schur_scale:
        raise ValueError(
            "the rank of the Hessian (1.78) is not constant near this state (the Schur complement "
            f"W_mumu − W_mua W_aa⁻¹ W_amu reaches {float(np.max(np.abs(S))):.3g} nearby): this is a "
            "singular set of a regular Lagrangian, not a singular Lagrangian"
        )

    for generation in range(1, max_generations + 1):
        current = _concat(tuple(functions))
        project = run_once_jit(jax.vmap(lambda x_, c=current: _project(c, n, x_)))
        starts = [x0] + [x0 + 0.1 * scale * jnp.asarray(rng.standard_normal(2 * n)) for _ in range(samples)]
        points, residuals = project(jnp.stack(starts))
        residuals = np.asarray(residuals)
        ok = np.max(np.abs(residuals), axis=1) <= 1e-10 * scale
        if not ok[0]:
            raise ValueError(
                f"the constraint surface of generation {generation} could not be reached from the given "
                f"state (residual {float(np.max(np.abs(residuals[0]))):.3g})"
            )
        points = points[np.asarray(ok)]
        # Central differences about the reference give the gradients of the conditions.
        eps = FD_STEP * scale
        offsets_fd = eps * np.concatenate([np.eye(2 * n), -np.eye(2 * n)])
        fd_points = jnp.concatenate([points, points[0] + jnp.asarray(offsets_fd)])
        st = _generation_stats(L, split, current, primary, H0_qp, n)(fd_points)
        Phi, J, C, h = (np.asarray(a) for a in st)
        npts = points.shape[0]
        Cfd, hfd = C[npts:], h[npts:]
        Phi, J, C, h = Phi[:npts], J[:npts], C[:npts], h[:npts]
        ref = points[0]
        m = Phi.shape[1]
        rankC, _ = numerical_rank(np.linalg.svd(C[0], compute_uv=False), rtol, atol * scale)
        K = _pivots(C[0], rankC)
        R = _pivots(C[0][:, K].T, rankC) if rankC else []
        N = [i for i in range(m) if i not in R]
        free = [j for j in range(r) if j not in K]

        # ψ = h_N − C_NK C_RK⁻¹ h_R at every point, and its gradient at the reference.
        def reduce(Cs, hs):
            if not R:
                return hs[:, N]
            X = np.linalg.solve(Cs[:, R][:, :, K], hs[:, R][..., None])[..., 0]
            return hs[:, N] - np.einsum("snk,sk->sn", Cs[:, N][:, :, K], X)

        psi = reduce(C, h)
        psi_fd = reduce(Cfd, hfd)
        dpsi = ((psi_fd[: 2 * n] - psi_fd[2 * n :]) / (2 * eps)).T  # (|N|, 2n)
        new: list[int] = []
        if len(N):
            tol = atol * (1.0 + np.linalg.norm(dpsi, axis=1) * scale)
            fd_tol = FD_RANK_RTOL
            vanish = np.all(np.abs(psi) <= tol, axis=0)
            rank_cur, _ = numerical_rank(np.linalg.svd(J[0], compute_uv=False), rtol, atol)
            for i in np.flatnonzero(~vanish):
                grad = dpsi[i]
                if np.linalg.norm(grad) <= atol and abs(psi[0, i]) > tol[i]:
                    raise ValueError(
                        f"the integrability conditions of generation {generation} are contradictory: "
                        f"they require {psi[0, i]:.6g} = 0 (no motion satisfies them)"
                    )
                trial = np.vstack([J[0]] + [dpsi[j][None] for j in new] + [grad[None]])
                rank_new, _ = numerical_rank(np.linalg.svd(trial, compute_uv=False), fd_tol, atol)
                if rank_new > rank_cur + len(new):
                    new.append(int(i))
        if not new:
            classes = _classes(J[0], n, rtol, atol * scale)
            offsets = np.cumsum([0] + sizes)
            gens = tuple(
                ConstraintGeneration(
                    generation=g,
                    indices=tuple(range(int(offsets[g - 1]), int(offsets[g]))),
                    origin=origin,
                    values=jnp.asarray(Phi[0][offsets[g - 1] : offsets[g]]),
                )
                for g, origin in generations
            )
            return GulerSystem(
                n=n, hessian=hr, split=split, lagrangian=L, hamiltonian=H0_qp, primary=primary,
                constraints=current, generations=gens, fixed_times=tuple(K), free_times=tuple(free),
                rows_fixed=tuple(R), classes=classes, reference=ref, integrable=True,
            )  # fmt: skip
        reduced = _reduced_conditions(_conditions(current, primary, H0_qp), R, K, N)
        chosen = np.asarray(new, int)
        functions.append(lambda q_, p_, f=reduced, c=chosen: f(q_, p_)[c])
        sizes.append(len(new))
        generations.append(
            (generation + 1, f"integrability conditions of generation {generation}: dH'_alpha = 0")
        )
        x0 = ref
    raise ValueError(
        f"the integrability conditions did not close within {max_generations} generations of "
        f"constraints ({sum(1 for _ in functions)} generations found so far); raise max_generations "
        "or check the Lagrangian"
    )
