"""`ProjectedLBFGS`: a bound-aware limited-memory quasi-Newton method, run on a batch of
starts in lockstep (one batched value-and-gradient call per round).

The method (Bertsekas's two-metric projection with an L-BFGS metric, the active-set
part of L-BFGS-B, Byrd, Lu, Nocedal & Zhu, SIAM J. Sci. Comput. 16(5), 1995):

1. the active set A = {i : xᵢ at its lower bound with gᵢ > 0, or at its upper bound
   with gᵢ < 0}; the variables in A leave the curvature model (their components of the
   stored pairs (s, y) and of the gradient are zeroed) and do not move;
2. the direction d = −H_F g_F on the free variables F by the L-BFGS two-loop recursion
   (Nocedal & Wright, Algorithm 7.4) over the stored pairs restricted to F, H₀ = γI with
   γ = sᵀy / yᵀy of the newest pair; steepest descent when d is not a descent direction;
3. a backtracking (Armijo) line search along the projected path x(α) = P(x + αd), P the
   projection onto the box: accept when f(x(α)) ≤ f(x) + c₁ gᵀ(x(α) − x); a rejected α is
   replaced by the minimiser of the quadratic through f(x), its slope and f(x(α)),
   safeguarded to [0.1α, 0.5α];
4. stop when the projected-gradient norm ‖x − P(x − g)‖₂ ≤ `gtol` (zero exactly at a
   point satisfying the KKT conditions of the box), on the iteration limit, or when the
   line search cannot decrease f (`linesearch_failed`: typically the noise floor of
   the simulated objective). Where f changes by less than its rounding, a trial is
   also accepted on the approximate Wolfe condition of Hager & Zhang (the slope along
   the step has not turned past (1 − 2c₁) of the initial one), so the search is steered
   by the gradient where f no longer resolves the progress.

Every lane of the batch is its own state machine: a lane whose step was accepted
computes its next trial point at once, so no lane waits for another's line search; each
round evaluates every lane's trial point in one `vmap` of the value and gradient.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Bool, Float, Int

RUNNING, GTOL, MAX_ITERS, LINESEARCH_FAILED, NON_FINITE, FROZEN = range(6)
STATUS_NAMES = ("running", "gtol", "max_iters", "linesearch_failed", "non_finite", "frozen")


class ProjectedLBFGS(eqx.Module):
    """Options of the bound-aware quasi-Newton method (see the module docstring).

    - `memory_size`: stored pairs (s, y) (default 20: more than the park task's 12
      parameters, so the model is a full-rank BFGS one there);
    - `c1`: Armijo constant (default 1e-4);
    - `max_linesearch`: rejected trials before the memory is dropped and steepest
      descent tried; a second failure in a row stops the run (default 12);
    - `first_step`: length of the first (steepest-descent) step in parameter units
      (default 0.5).

    Pass an instance as `optimizer=` to `optimize_gait` and friends; it is their default.
    """

    memory_size: int = eqx.field(static=True, default=20)
    c1: float = eqx.field(static=True, default=1e-4)
    max_linesearch: int = eqx.field(static=True, default=12)
    first_step: float = eqx.field(static=True, default=0.5)

    def __check_init__(self):
        if self.memory_size < 1:
            raise ValueError(f"memory_size must be at least 1, got {self.memory_size}")
        if not 0 < self.c1 < 0.5:
            raise ValueError(f"c1 must lie in (0, 0.5), got {self.c1}")
        if self.max_linesearch < 1:
            raise ValueError(f"max_linesearch must be at least 1, got {self.max_linesearch}")
        if not self.first_step > 0:
            raise ValueError(f"first_step must be positive, got {self.first_step}")

    name = "projected_lbfgs"


def projected_gradient(x, g, lower, upper):
    """x − P(x − g): zero exactly where x satisfies the first-order (KKT) conditions of
    min f over the box lower ≤ x ≤ upper."""
    return x - optax.projections.projection_box(x - g, lower, upper)


class LaneState(eqx.Module):
    """The state of one start (a leading batch axis when batched)."""

    x: Float[Array, " n"]  # accepted iterate
    f: Float[Array, ""]
    g: Float[Array, " n"]
    S: Float[Array, "m n"]  # pairs, oldest first
    Y: Float[Array, "m n"]
    stored: Bool[Array, " m"]
    d: Float[Array, " n"]
    alpha: Float[Array, ""]
    trial: Float[Array, " n"]
    first: Bool[Array, ""]  # the trial is the start itself
    steepest: Bool[Array, ""]  # the current direction is steepest descent
    ls_steps: Int[Array, ""]
    iterations: Int[Array, ""]
    evaluations: Int[Array, ""]
    status: Int[Array, ""]
    pg_norm: Float[Array, ""]


def init_state(x0, memory_size: int, frozen=False, memory=None) -> LaneState:
    """A fresh lane at x0; `memory` = (S, Y, stored) of an earlier run warm-starts the
    curvature model (used between the outer steps of the method of multipliers)."""
    n = x0.shape[0]
    f = jnp.result_type(float)
    zeros = jnp.zeros((memory_size, n), f)
    S, Y, stored = (zeros, zeros, jnp.zeros(memory_size, bool)) if memory is None else memory
    return LaneState(
        x=x0,
        f=jnp.asarray(jnp.inf, f),
        g=jnp.zeros(n, f),
        S=S,
        Y=Y,
        stored=stored,
        d=jnp.zeros(n, f),
        alpha=jnp.ones((), f),
        trial=x0,
        first=jnp.asarray(True),
        steepest=jnp.asarray(True),
        ls_steps=jnp.zeros((), jnp.int32),
        iterations=jnp.zeros((), jnp.int32),
        evaluations=jnp.zeros((), jnp.int32),
        status=jnp.asarray(FROZEN if frozen else RUNNING, jnp.int32),
        pg_norm=jnp.asarray(jnp.inf, f),
    )


def _free(x, g, lower, upper):
    scale = 1e-12 * (1.0 + jnp.abs(x))
    active = ((x <= lower + scale) & (g > 0)) | ((x >= upper - scale) & (g < 0))
    return ~active


def _steepest(x, g, lower, upper, opts: ProjectedLBFGS):
    """−γ₀ g on the free variables, γ₀ = min(1, first_step / ‖g_F‖)."""
    gf = jnp.where(_free(x, g, lower, upper), g, 0.0)
    gnorm = jnp.linalg.norm(gf)
    return -jnp.minimum(1.0, opts.first_step / jnp.maximum(gnorm, 1e-300)) * gf


def _direction(x, g, S, Y, stored, lower, upper, opts: ProjectedLBFGS):
    """(d, steepest): the quasi-Newton direction on the free variables (zero on the
    active set), or the scaled steepest descent when there is no usable pair or the
    quasi-Newton direction does not descend."""
    free = _free(x, g, lower, upper)
    q = jnp.where(free, g, 0.0)
    Sf, Yf = jnp.where(free, S, 0.0), jnp.where(free, Y, 0.0)
    sy = jnp.sum(Sf * Yf, -1)
    yy = jnp.sum(Yf * Yf, -1)
    ss = jnp.sum(Sf * Sf, -1)
    ok = stored & (sy > 1e-10 * jnp.sqrt(ss * yy))
    rho = jnp.where(ok, 1.0 / jnp.where(ok, sy, 1.0), 0.0)

    def first_loop(q, pair):  # newest to oldest
        s, y, r = pair
        a = r * (s @ q)
        return q - a * y, a

    q, alphas = jax.lax.scan(first_loop, q, (Sf, Yf, rho), reverse=True)
    m = S.shape[0]
    newest = jnp.maximum(jnp.max(jnp.where(ok, jnp.arange(m), -1)), 0)
    gamma = sy[newest] / jnp.maximum(yy[newest], 1e-300)

    def second_loop(r, pair):  # oldest to newest
        s, y, rh, a = pair
        return r + (a - rh * (y @ r)) * s, None

    r, _ = jax.lax.scan(second_loop, gamma * q, (Sf, Yf, rho, alphas))
    d_qn = -jnp.where(free, r, 0.0)
    d_sd = _steepest(x, g, lower, upper, opts)
    gnorm = jnp.linalg.norm(jnp.where(free, g, 0.0))
    descent = (d_qn @ g) < -1e-14 * jnp.linalg.norm(d_qn) * gnorm
    use_qn = jnp.any(ok) & descent & jnp.all(jnp.isfinite(d_qn))
    return jnp.where(use_qn, d_qn, d_sd), ~use_qn


def advance(state: LaneState, ft, gt, lower, upper, opts: ProjectedLBFGS, gtol, max_iters):
    """One round for one lane, given f and ∇f at its trial point."""
    running = state.status == RUNNING
    finite = jnp.isfinite(ft) & jnp.all(jnp.isfinite(gt))
    step = state.trial - state.x
    slope = state.g @ step
    # Armijo, or its form through derivatives (Hager & Zhang's approximate Wolfe
    # condition, SIAM J. Optim. 16(1), 2005) when f changes by no more than its rounding:
    # the slope at the trial has not turned past (1 − 2c₁) of the initial one.
    noise = 1e-12 * (1.0 + jnp.abs(state.f))
    approx = (ft <= state.f + noise) & (gt @ step <= -(1.0 - 2.0 * opts.c1) * slope)
    decrease = (ft <= state.f + opts.c1 * slope) | approx
    accept = running & finite & (state.first | decrease)
    reject = running & ~accept & ~state.first
    evaluations = state.evaluations + running.astype(jnp.int32)

    # --- accepted: store the pair, new direction, new trial ---
    s, y = state.trial - state.x, gt - state.g
    good_pair = ~state.first & (s @ y > 1e-10 * jnp.linalg.norm(s) * jnp.linalg.norm(y))
    S = jnp.where(good_pair, jnp.roll(state.S, -1, 0).at[-1].set(s), state.S)
    Y = jnp.where(good_pair, jnp.roll(state.Y, -1, 0).at[-1].set(y), state.Y)
    stored = jnp.where(good_pair, jnp.roll(state.stored, -1).at[-1].set(True), state.stored)
    iterations = state.iterations + (~state.first).astype(jnp.int32)
    pg = jnp.linalg.norm(projected_gradient(state.trial, gt, lower, upper))
    d_new, steep_new = _direction(state.trial, gt, S, Y, stored, lower, upper, opts)
    trial_new = jnp.clip(state.trial + d_new, lower, upper)
    acc_status = jnp.where(pg <= gtol, GTOL, jnp.where(iterations >= max_iters, MAX_ITERS, RUNNING)).astype(
        jnp.int32
    )

    # --- rejected: shrink α along the projected path (or restart from steepest descent) ---
    fa = jnp.where(jnp.isfinite(ft), ft, jnp.inf)
    denom = 2.0 * (fa - state.f - slope)
    a_quad = jnp.where(denom > 0, -slope * state.alpha / jnp.where(denom > 0, denom, 1.0), 0.1 * state.alpha)
    alpha_new = jnp.clip(a_quad, 0.1 * state.alpha, 0.5 * state.alpha)
    ls_steps = state.ls_steps + 1
    exhausted = ls_steps >= opts.max_linesearch
    d_sd = _steepest(state.x, state.g, lower, upper, opts)
    restart = exhausted & ~state.steepest
    give_up = exhausted & state.steepest
    rej_d = jnp.where(restart, d_sd, state.d)
    rej_alpha = jnp.where(restart, 1.0, alpha_new)
    rej_trial = jnp.clip(state.x + rej_alpha * rej_d, lower, upper)
    stalled = jnp.all(rej_trial == state.x)  # the step fell below rounding
    rej_status = jnp.where(give_up | stalled, LINESEARCH_FAILED, RUNNING).astype(jnp.int32)

    first_bad = running & state.first & ~finite
    status = jnp.where(
        first_bad,
        NON_FINITE,
        jnp.where(accept, acc_status, jnp.where(reject, rej_status, state.status)),
    ).astype(jnp.int32)

    def pick(a, r, keep):
        return jnp.where(accept, a, jnp.where(reject, r, keep))

    return LaneState(
        x=pick(state.trial, state.x, state.x),
        f=pick(ft, state.f, state.f),
        g=pick(gt, state.g, state.g),
        S=pick(S, jnp.where(restart, jnp.zeros_like(S), state.S), state.S),
        Y=pick(Y, jnp.where(restart, jnp.zeros_like(Y), state.Y), state.Y),
        stored=pick(stored, jnp.where(restart, False, state.stored), state.stored),
        d=pick(d_new, rej_d, state.d),
        alpha=pick(jnp.ones_like(state.alpha), rej_alpha, state.alpha),
        trial=pick(trial_new, rej_trial, state.trial),
        first=jnp.where(accept | reject, False, state.first),
        steepest=pick(steep_new, jnp.where(restart, True, state.steepest), state.steepest),
        ls_steps=pick(jnp.zeros_like(ls_steps), jnp.where(restart, 0, ls_steps), state.ls_steps),
        iterations=pick(iterations, state.iterations, state.iterations),
        evaluations=evaluations,
        status=status,
        pg_norm=pick(pg, state.pg_norm, state.pg_norm),
    ), accept


def check_box(x0: np.ndarray, lower: np.ndarray, upper: np.ndarray):
    """ValueError for lower > upper or a start outside the box (x0 of shape (B, n))."""
    bad = np.flatnonzero(lower > upper)
    if bad.size:
        raise ValueError(
            f"bounds with lower > upper at free parameter {int(bad[0])}: "
            f"{float(lower[bad[0]])} > {float(upper[bad[0]])}"
        )
    for b, x in enumerate(x0):
        out = np.flatnonzero((x < lower - 1e-12) | (x > upper + 1e-12))
        if out.size:
            i = int(out[0])
            raise ValueError(
                f"start {b} lies outside the bounds: free parameter {i} = {float(x[i])} "
                f"not in [{float(lower[i])}, {float(upper[i])}]"
            )
