"""`optimize_gait`: gradient-based gait optimisation, by `ProjectedLBFGS` or any optax optimiser."""

import functools
import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optax.tree_utils as otu
from jaxtyping import Array, Float, Int, PyTree
from tqdm.auto import tqdm

from .._programs import cached_program
from ._bounds import Box
from ._multistart import LaneRun, minimize_projected
from ._objectives import AbstractObjective, AugmentedLagrangian, TargetPose
from ._problem import GaitProblem, checked_times, compiled_step_checks_off
from ._quasi_newton import ProjectedLBFGS

STOP_REASONS = (
    "max_iters",
    "gtol",
    "no_improvement",
    "non_finite",
    "constraint_tol",
    "linesearch_failed",
    "max_outer",
)
"""Why an optimisation stopped (`OptimizationResult.stop_reason`): the iteration limit, the
projected-gradient tolerance, no improvement, a non-finite loss, the constraint tolerance
(constrained tasks), a failed line search, the outer-step limit of the method of
multipliers. Only "gtol" and "constraint_tol" count as converged."""
CONVERGED = ("gtol", "constraint_tol")


class History(eqx.Module):
    """One row per evaluated iterate (for `ProjectedLBFGS`: per accepted iterate, its
    rejected line-search trials counted in `evaluations` only): `loss` (n,), `grad_norm`
    (n,) (Euclidean norm of the gradient with respect to the optimiser's free variables;
    the projected gradient for `ProjectedLBFGS` and for projection bounds), `params` (the gait at each
    iterate, a gait whose leaves have a leading axis n), `grad` (the gradient with respect
    to the optimiser's variables, like `params`; for no bounds or projection these are the
    gait parameters themselves), `evaluations` (n,) cumulative
    number of gradient evaluations (one simulation and its adjoint each; line-search
    trials included)."""

    loss: Float[Array, " n"]
    grad_norm: Float[Array, " n"]
    params: PyTree
    evaluations: Int[Array, " n"]
    grad: PyTree = None

    def __len__(self):
        return int(self.loss.shape[0])

    @staticmethod
    def concatenate(histories) -> "History":
        histories = list(histories)
        offsets = np.cumsum([0] + [int(h.evaluations[-1]) for h in histories[:-1]])
        return History(
            loss=jnp.concatenate([h.loss for h in histories]),
            grad_norm=jnp.concatenate([h.grad_norm for h in histories]),
            params=jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *[h.params for h in histories]),
            evaluations=jnp.concatenate([h.evaluations + o for h, o in zip(histories, offsets, strict=True)]),
            grad=jax.tree_util.tree_map(lambda *x: jnp.concatenate(x), *[h.grad for h in histories]),
        )


class OptimizationResult(eqx.Module):
    """What `optimize_gait` found: the best `gait` and its `loss`, the `initial_gait` and
    `initial_loss`, the `history`, `num_iterations`, `num_evaluations` (gradient
    evaluations in all, line-search trials included) and `stop_reason` (one of
    `STOP_REASONS`; `converged` is True only for "gtol" and "constraint_tol", never for
    an iteration limit), and:

    - `optimizer`: "projected_lbfgs" or "optax" (any optax transformation);
    - `projected_grad_norm`: ‖x − P(x − ∇f)‖₂ at the returned gait over the free
      parameters (P the projection onto the bounds; the plain gradient norm without
      bounds); for a constrained run, the norm of the gradient of the Lagrangian
      ∇J + Jcᵀλ at the returned gait and `multipliers` λ;
    - `num_forward`: forward-only simulations besides the gradients (constrained runs);
    - `seconds_per_evaluation`: median wall time of one gradient evaluation (one lane of
      a batched call) after compilation, for turning evaluations into simulation
      equivalents (NaN where not measured);
    - `multipliers`, `residual`: constrained runs only (else None).
    """

    gait: PyTree
    loss: Float[Array, ""]
    initial_gait: PyTree
    initial_loss: Float[Array, ""]
    history: History
    num_iterations: int = eqx.field(static=True)
    num_evaluations: int = eqx.field(static=True)
    stop_reason: str = eqx.field(static=True)
    optimizer: str = eqx.field(static=True, default="optax")
    projected_grad_norm: float = eqx.field(static=True, default=float("nan"))
    num_forward: int = eqx.field(static=True, default=0)
    seconds_per_evaluation: float = eqx.field(static=True, default=float("nan"))
    multipliers: Float[Array, " c"] | None = None
    residual: Float[Array, " c"] | None = None

    @property
    def converged(self) -> bool:
        return self.stop_reason in CONVERGED


class MultiStartResult(eqx.Module):
    """Runs from several starts: `results` (one `OptimizationResult` per start, in the
    order of the starts), `best_index` (the converged run with the least loss, else the
    least loss of all) and `rounds` (batched value-and-gradient calls made)."""

    results: tuple
    best_index: int = eqx.field(static=True)
    rounds: int = eqx.field(static=True, default=0)

    @property
    def best(self) -> OptimizationResult:
        return self.results[self.best_index]

    @property
    def losses(self) -> np.ndarray:
        return np.asarray([float(r.loss) for r in self.results])


class GaitLoss(eqx.Module):
    """z ↦ J(simulate(gait(z))): the scalar the optimiser sees.

    z are unconstrained variables for the free entries of the gait (`mask` = 1); the
    fixed entries keep the values of `raw0`; `bounds` maps z into the box."""

    problem: GaitProblem | None
    objective: PyTree
    bounds: Box | None
    mask: PyTree
    raw0: PyTree

    def gait(self, z):
        raw = jax.tree_util.tree_map(lambda zi, ri, mi: jnp.where(mi > 0, zi, ri), z, self.raw0, self.mask)
        return raw if self.bounds is None else self.bounds.from_raw(raw)

    def __call__(self, z):
        gait = self.gait(z)
        if self.problem is None:
            return self.objective(gait)
        return self.objective(self.problem.simulate(gait))


@functools.cache
def _default_lbfgs():
    return optax.lbfgs()


def _uses_linesearch(opt_state) -> bool:
    return otu.tree_get(opt_state, "num_linesearch_steps", default=None) is not None


@eqx.filter_jit
def _step(z, opt_state, loss: GaitLoss, optimizer):
    if _uses_linesearch(opt_state):
        value, grad = optax.value_and_grad_from_state(loss)(z, state=opt_state)
    else:
        value, grad = jax.value_and_grad(loss)(z)
    updates, opt_state = optimizer.update(grad, opt_state, z, value=value, grad=grad, value_fn=loss)
    z_new = optax.apply_updates(z, updates)
    if loss.bounds is not None:
        z_new = loss.bounds.after_update(z_new)
    steps = otu.tree_get(opt_state, "num_linesearch_steps", default=jnp.ones((), jnp.int32))
    raw_grad = grad
    if loss.bounds is not None and loss.bounds.method == "project":
        # Projected gradient z − P(z − g): zero at a constrained stationary point.
        grad = jax.tree_util.tree_map(
            jnp.subtract, z, loss.bounds.project(jax.tree_util.tree_map(jnp.subtract, z, grad))
        )
    return value, otu.tree_norm(grad), z_new, opt_state, steps, raw_grad


_kept_step = cached_program(_step, when=lambda z, opt_state, loss, optimizer: checked_times(loss.problem))


def optimize_gait(
    problem: GaitProblem | None,
    objective,
    gait,
    optimizer: optax.GradientTransformation | None = None,
    *,
    bounds: Box | None = None,
    trainable: PyTree | None = None,
    max_iters: int = 200,
    gtol: float | None = None,
    ftol: float = 1e-12,
    patience: int = 25,
    progress: bool = True,
    desc: str = "optimize_gait",
) -> OptimizationResult:
    """Minimise J(simulate(gait)) over the gait parameters, by default with the
    bound-aware quasi-Newton method `ProjectedLBFGS`, or with any optax optimiser.

    With `ProjectedLBFGS` (the default) the bounds are handled by the method itself
    (active set and projected line search, whatever the `Box`'s method) and the run
    stops when the projected-gradient norm is below `gtol` (default 1e-6), on
    `max_iters` accepted steps, or when its line search fails; `ftol`/`patience` do not
    apply. The rest of this docstring describes the optax path.

    Each iteration is one jit-compiled step (value and gradient by reverse-mode autodiff
    through the diffrax solve, checkpointed adjoint; then the optimiser update). L-BFGS
    (`optax.lbfgs`, or any optimiser with a line search) is driven with
    `optax.value_and_grad_from_state`, so the line search's last evaluation is reused.

    **Arguments:**
    - `problem`: a `GaitProblem` (board, model, input kind, start, horizon), or `None`
      when `objective` is itself a function of the gait;
    - `objective`: an `AbstractObjective` of the trajectory (compose pieces with `+`,
      `*`; to maximise, negate), or with `problem=None` any scalar function of the gait;
    - `gait`: the initial gait (`SinusoidalGait`, `FourierGait`, any signal);
    - `optimizer`: a `ProjectedLBFGS` (default) or any optax `GradientTransformation`.
      The optax step is compiled once per optimiser object: reuse the object across calls;
    - `bounds`: a `Box` (tanh reparametrisation or projection); the initial gait must lie
      in it;
    - `trainable`: a PyTree like `gait` with 1 for entries to optimise and 0 for fixed
      ones (default: all entries);
    - `max_iters`; early stopping when the gradient norm falls below `gtol` (default
      1e-8 here), or when the
      best loss has not improved by more than `ftol`·(1 + |loss|) for `patience`
      iterations, or when the loss is not finite;
    - `progress`: show a tqdm bar.

    **Returns:** an `OptimizationResult` with the best gait seen.

    **Raises:** `ValueError` for an infeasible initial gait, a `trainable` of another
    structure, `max_iters` < 1, or a non-finite initial loss.
    """
    if max_iters < 1:
        raise ValueError(f"max_iters must be at least 1, got {max_iters}")
    if problem is not None and not isinstance(objective, AbstractObjective):
        raise ValueError("with a problem, objective must be an AbstractObjective of the trajectory")
    if optimizer is None or isinstance(optimizer, ProjectedLBFGS):
        return optimize_gait_multistart(
            problem,
            objective,
            [gait],
            optimizer,
            bounds=bounds,
            trainable=trainable,
            max_iters=max_iters,
            gtol=1e-6 if gtol is None else gtol,
            progress=progress,
            desc=desc,
        ).best
    gtol = 1e-8 if gtol is None else gtol
    if bounds is not None and not bounds.contains(gait, tol=1e-12):
        raise ValueError("the initial gait lies outside the bounds")
    ones = jax.tree_util.tree_map(jnp.ones_like, gait)
    if trainable is None:
        mask = ones
    else:
        if jax.tree_util.tree_structure(trainable) != jax.tree_util.tree_structure(gait):
            raise ValueError("trainable must have the structure of the gait")
        mask = jax.tree_util.tree_map(
            lambda m, x: jnp.broadcast_to(jnp.asarray(m, x.dtype), x.shape), trainable, gait
        )
    raw0 = gait if bounds is None else bounds.to_raw(gait)
    loss = GaitLoss(problem, objective, bounds, mask, raw0)
    z = raw0
    opt_state = optimizer.init(z)

    losses, norms, params, evals, grads = [], [], [], [], []
    count = 0
    best, since_best, reason = math.inf, 0, "max_iters"
    bar = tqdm(total=max_iters, desc=desc, disable=not progress, leave=False)
    step_times, timed_evals = [], 0
    for it in range(max_iters + 1):
        t_step = time.perf_counter()
        with compiled_step_checks_off(problem):
            value, gnorm, z_new, new_state, steps, grad = _kept_step(z, opt_state, loss, optimizer)
        value, gnorm = float(value), float(gnorm)
        if it > 0:  # the first call compiles
            step_times.append(time.perf_counter() - t_step)
            timed_evals += int(steps) if _uses_linesearch(opt_state) else 1
        # value_and_grad_from_state reuses the line search's last evaluation after step 0.
        count += 1 if (it == 0 or not _uses_linesearch(opt_state)) else 0
        count += int(steps) if _uses_linesearch(opt_state) else 0
        losses.append(value)
        norms.append(gnorm)
        params.append(loss.gait(z))
        grads.append(grad)
        evals.append(count)
        if it == 0 and not math.isfinite(value):
            bar.close()
            raise ValueError(
                f"the initial loss is not finite ({value}); if the trajectory stops early, an "
                "objective that reads its rows after the stop (Trajectory.valid False, NaN there) "
                "must mask them, as the shipped objectives do"
            )
        if not (math.isfinite(value) and math.isfinite(gnorm)):
            reason = "non_finite"
            break
        if value < best - ftol * (1.0 + abs(best) if math.isfinite(best) else 0.0):
            best, since_best = value, 0
        else:
            since_best += 1
        if gnorm < gtol:
            reason = "gtol"
            break
        if since_best >= patience:
            reason = "no_improvement"
            break
        if it == max_iters:
            break
        z, opt_state = z_new, new_state
        bar.update(1)
        bar.set_postfix(loss=f"{value:.6g}", grad=f"{gnorm:.2g}")
    bar.close()

    history = History(
        loss=jnp.asarray(losses),
        grad_norm=jnp.asarray(norms),
        params=jax.tree_util.tree_map(lambda *x: jnp.stack(x), *params),
        evaluations=jnp.asarray(evals),
        grad=jax.tree_util.tree_map(lambda *x: jnp.stack(x), *grads),
    )
    finite = np.where(np.isfinite(losses), losses, np.inf)
    i = int(np.argmin(finite))
    return OptimizationResult(
        gait=params[i],
        loss=jnp.asarray(losses[i]),
        initial_gait=gait,
        initial_loss=jnp.asarray(losses[0]),
        history=history,
        num_iterations=len(losses) - 1,
        num_evaluations=count,
        stop_reason=reason,
        projected_grad_norm=float(norms[i]),
        seconds_per_evaluation=sum(step_times) / timed_evals if timed_evals else float("nan"),
    )


def _terms(problem, cost, constraint, gait):
    traj = problem.simulate(gait)
    return cost(traj), constraint.residual(traj)


_cost_and_residual = eqx.filter_jit(_terms)


def optimize_gait_constrained(
    problem: GaitProblem,
    cost: AbstractObjective,
    constraint: TargetPose,
    gait,
    optimizer: optax.GradientTransformation | None = None,
    *,
    tol: float = 1e-4,
    penalty: float = 10.0,
    penalty_growth: float = 10.0,
    max_outer: int = 10,
    max_iters: int = 100,
    bounds: Box | None = None,
    trainable: PyTree | None = None,
    progress: bool = True,
    **inner,
) -> tuple[OptimizationResult, Float[Array, " c"]]:
    """min J(traj) subject to c(traj) = 0 (c = `constraint.residual`, e.g. reaching a
    pose) by the method of multipliers: repeatedly minimise the augmented Lagrangian
    J + λ·c + ½μ|c|² with `optimize_gait` (default `ProjectedLBFGS`), then λ ← λ + μc,
    raising μ by `penalty_growth` when |c| has not fallen by a factor 4, until
    max |cᵢ| ≤ `tol` (with `ProjectedLBFGS`: and the inner run converged, so that the
    gradient of the Lagrangian J + λ·c at the returned gait, with λ the final estimate
    λ + μc, is below the inner `gtol`, default 1e-6; see
    `optimize_gait_constrained_multistart`).

    **Returns:** `(result, residual)`: the result's `loss` is the cost J of its gait and
    `history` joins the inner runs; `residual` is c at the returned gait.

    **Raises:** `ValueError` as `optimize_gait`, or for non-positive `tol`/`penalty`.
    """
    if not (tol > 0 and penalty > 0):
        raise ValueError(f"tol and penalty must be positive, got {tol}, {penalty}")
    if optimizer is None or isinstance(optimizer, ProjectedLBFGS):
        unknown = set(inner) - {"gtol"}
        if unknown:
            raise ValueError(f"ProjectedLBFGS takes no inner options {sorted(unknown)} (only gtol)")
        res = optimize_gait_constrained_multistart(
            problem, cost, constraint, [gait], optimizer, tol=tol, penalty=penalty,
            penalty_growth=penalty_growth, max_outer=max_outer, max_iters=max_iters, bounds=bounds,
            trainable=trainable, progress=progress, **inner,
        ).best  # fmt: skip
        return res, res.residual
    # One optimiser object for all inner runs: a new one would recompile the step.
    optimizer = _default_lbfgs() if optimizer is None else optimizer
    lam = jnp.zeros_like(constraint.target)
    mu = float(penalty)
    histories, evaluations, iterations = [], 0, 0
    start, current = gait, gait
    c_norm = math.inf
    reason = "max_iters"
    initial_cost, _ = _cost_and_residual(problem, cost, constraint, gait)
    for outer in range(max_outer):
        objective = AugmentedLagrangian(cost, constraint, lam, jnp.asarray(mu))
        res = optimize_gait(
            problem,
            objective,
            current,
            optimizer,
            bounds=bounds,
            trainable=trainable,
            max_iters=max_iters,
            progress=progress,
            desc=f"augmented Lagrangian {outer + 1}/{max_outer} (mu={mu:.3g})",
            **inner,
        )
        histories.append(res.history)
        evaluations += res.num_evaluations + 1
        iterations += res.num_iterations
        current = res.gait
        final_cost, c = _cost_and_residual(problem, cost, constraint, current)
        new_norm = float(jnp.max(jnp.abs(c)))
        if new_norm <= tol:
            reason = "constraint_tol"
            break
        lam = lam + mu * c
        if new_norm > 0.25 * c_norm:
            mu *= penalty_growth
        c_norm = new_norm
    history = History.concatenate(histories)
    return (
        OptimizationResult(
            gait=current,
            loss=final_cost,
            initial_gait=start,
            initial_loss=initial_cost,
            history=history,
            num_iterations=iterations,
            num_evaluations=evaluations,
            stop_reason=reason,
        ),
        c,
    )


# --- ProjectedLBFGS: single and multiple starts ---


def _lane_result(layout, full, start, run: LaneRun, per_eval: float, name: str) -> OptimizationResult:
    free = np.asarray(layout.free, int)

    def gait_of(x, base=full):
        flat = np.array(base, float)
        flat[free] = x
        return layout.unflatten(jnp.asarray(flat))

    def grad_of(g):
        flat = np.zeros_like(np.asarray(full, float))
        flat[free] = g
        return layout.unflatten(jnp.asarray(flat))

    def stack(trees):
        return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *trees)

    history = History(
        loss=jnp.asarray(run.fs),
        grad_norm=jnp.asarray(run.pgs),
        params=stack([gait_of(x) for x in run.xs]),
        evaluations=jnp.asarray(run.evals),
        grad=stack([grad_of(g) for g in run.grads]),
    )
    # The last accepted iterate: f decreases along accepted steps up to the rounding
    # allowance of the approximate-Wolfe acceptance, and the stopping test is made there.
    i = len(run.fs) - 1
    return OptimizationResult(
        gait=gait_of(run.xs[i]),
        loss=jnp.asarray(run.fs[i]),
        initial_gait=start,
        initial_loss=jnp.asarray(run.fs[0]),
        history=history,
        num_iterations=run.iterations,
        num_evaluations=run.evaluations,
        stop_reason=run.status,
        optimizer=name,
        projected_grad_norm=run.pgs[i],
        seconds_per_evaluation=per_eval,
    )


def _best_index(results) -> int:
    losses = np.asarray([float(r.loss) for r in results])
    ok = np.asarray([r.converged for r in results])
    pool = np.where(ok, losses, np.inf) if ok.any() else losses
    return int(np.argmin(np.where(np.isfinite(pool), pool, np.inf)))


def _check_starts(gaits, max_iters):
    gaits = list(gaits)
    if not gaits:
        raise ValueError("at least one start is needed (got 0)")
    if max_iters < 1:
        raise ValueError(f"max_iters must be at least 1, got {max_iters}")
    return gaits


def optimize_gait_multistart(
    problem: GaitProblem | None,
    objective,
    gaits,
    optimizer: ProjectedLBFGS | None = None,
    *,
    bounds: Box | None = None,
    trainable: PyTree | None = None,
    max_iters: int = 200,
    gtol: float = 1e-6,
    progress: bool = True,
    desc: str = "optimize_gait",
) -> MultiStartResult:
    """`optimize_gait` with `ProjectedLBFGS` from every gait of `gaits` at once: all
    starts advance in lockstep and each round evaluates every start's value and gradient
    in one batched call (a `vmap` of the gradient through the simulation), so N starts
    cost about one compilation and N lanes per call. The best converged run is kept.

    **Arguments:** as `optimize_gait`; `gaits` a sequence of gaits of one structure.

    **Returns:** a `MultiStartResult` (`.best`, `.results`, `.best_index`).

    **Raises:** `ValueError` for no starts, starts of different structures, bounds with
    lower > upper, a start outside the bounds, or a non-finite objective at a start.
    """
    gaits = _check_starts(gaits, max_iters)
    if problem is not None and not isinstance(objective, AbstractObjective):
        raise ValueError("with a problem, objective must be an AbstractObjective of the trajectory")
    opts = ProjectedLBFGS() if optimizer is None else optimizer
    layout, fulls, runs, per_round, rounds, _ = minimize_projected(
        problem, [objective] * len(gaits), gaits, opts, bounds=bounds, trainable=trainable,
        max_iters=max_iters, gtol=gtol, progress=progress, desc=desc,
    )  # fmt: skip
    per_eval = per_round / len(gaits)
    results = tuple(
        _lane_result(layout, fulls[b], gaits[b], run, per_eval, opts.name) for b, run in enumerate(runs)
    )
    return MultiStartResult(results, _best_index(results), rounds)


@eqx.filter_jit
def _costs_and_residuals(problem, cost, constraint, gaits):
    return jax.vmap(lambda g: _terms(problem, cost, constraint, g))(gaits)


# Kept across processes where the times were checked (no host callbacks).
_kept_costs_and_residuals = cached_program(
    _costs_and_residuals, when=lambda problem, *_: checked_times(problem)
)


def _stack_gaits(gaits):
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *gaits)


def optimize_gait_constrained_multistart(
    problem: GaitProblem,
    cost: AbstractObjective,
    constraint: TargetPose,
    gaits,
    optimizer: ProjectedLBFGS | None = None,
    *,
    tol: float = 1e-4,
    penalty: float = 10.0,
    penalty_growth: float = 10.0,
    max_outer: int = 10,
    max_iters: int = 100,
    gtol: float = 1e-6,
    bounds: Box | None = None,
    trainable: PyTree | None = None,
    progress: bool = True,
) -> MultiStartResult:
    """min J subject to c = 0 (the method of multipliers of `optimize_gait_constrained`)
    from every gait of `gaits` at once, each start with its own multipliers λ and
    penalty μ; each inner minimisation of J + λ·c + ½μ|c|² runs all starts still open in
    one batched `ProjectedLBFGS` (starts already done wait, frozen).

    A start is done (`stop_reason` "constraint_tol", `converged`) when max |cᵢ| ≤ `tol`
    and its inner run stopped on `gtol`: then, with λ* = λ + μc (reported as
    `multipliers`), ∇J + ∂cᵀλ* is the gradient of the inner objective, so its norm
    (`projected_grad_norm`, the projected one with bounds) is at most `gtol`: the
    first-order (KKT) conditions of the constrained problem hold to `gtol`. A start still
    open after `max_outer` steps stops with "max_outer" (or "max_iters" when its last
    inner run hit the iteration limit) and is not converged.

    **Returns:** a `MultiStartResult`; each result has `loss` = J, `residual` = c and
    `multipliers` at its gait; `num_forward` counts the extra forward simulations.

    **Raises:** `ValueError` as `optimize_gait_multistart`, or for non-positive
    `tol`/`penalty`.
    """
    gaits = _check_starts(gaits, max_iters)
    if not (tol > 0 and penalty > 0):
        raise ValueError(f"tol and penalty must be positive, got {tol}, {penalty}")
    if max_outer < 1:
        raise ValueError(f"max_outer must be at least 1, got {max_outer}")
    opts = ProjectedLBFGS() if optimizer is None else optimizer
    B = len(gaits)
    c_dim = int(np.size(constraint.target))
    lams = np.zeros((B, c_dim))
    mus = np.full(B, float(penalty))
    c_norm = np.full(B, np.inf)
    done = np.zeros(B, bool)
    current = list(gaits)
    histories = [[] for _ in range(B)]
    evaluations = np.zeros(B, int)
    iterations = np.zeros(B, int)
    forward = np.ones(B, int)
    final = [None] * B
    reasons = ["max_outer"] * B
    multipliers = [None] * B
    residuals = [None] * B
    with compiled_step_checks_off(problem):  # cacheable where the times were checked
        costs0, _ = _kept_costs_and_residuals(problem, cost, constraint, _stack_gaits(gaits))
    rounds, per_eval, memory = 0, float("nan"), None
    for outer in range(max_outer):
        objectives = [
            AugmentedLagrangian(cost, constraint, jnp.asarray(lams[b]), jnp.asarray(mus[b])) for b in range(B)
        ]
        # The curvature pairs carry over: λ and μ change the Hessian of the augmented
        # Lagrangian little between outer steps, and a cold start would begin each inner
        # run with steepest descent on a problem of condition ~μ.
        layout, fulls, runs, per_round, n_rounds, memory = minimize_projected(
            problem, objectives, current, opts, bounds=bounds, trainable=trainable, max_iters=max_iters,
            gtol=gtol, frozen=done, memory=memory, progress=progress,
            desc=f"augmented Lagrangian {outer + 1}/{max_outer} (mu={float(np.min(mus[~done])):.3g})",
        )  # fmt: skip
        rounds += n_rounds
        per_eval = per_round / B
        for b, run in enumerate(runs):
            if run is None:
                continue
            res = _lane_result(layout, fulls[b], current[b], run, per_eval, opts.name)
            histories[b].append(res.history)
            evaluations[b] += res.num_evaluations
            iterations[b] += res.num_iterations
            current[b] = res.gait
            final[b] = res
        with compiled_step_checks_off(problem):
            costs, cs = _kept_costs_and_residuals(problem, cost, constraint, _stack_gaits(current))
        costs, cs = np.asarray(costs), np.asarray(cs)
        for b in np.flatnonzero(~done):
            forward[b] += 1
            c = cs[b]
            lam_star = lams[b] + mus[b] * c
            multipliers[b], residuals[b] = lam_star, c
            new_norm = float(np.max(np.abs(c)))
            if new_norm <= tol and final[b].stop_reason == "gtol":
                done[b], reasons[b] = True, "constraint_tol"
                continue
            reasons[b] = "max_iters" if final[b].stop_reason == "max_iters" else "max_outer"
            lams[b] = lam_star
            if new_norm > tol and new_norm > 0.25 * c_norm[b]:
                mus[b] *= penalty_growth
            c_norm[b] = new_norm
        if done.all():
            break
    results = tuple(
        OptimizationResult(
            gait=current[b],
            loss=jnp.asarray(costs[b]),
            initial_gait=gaits[b],
            initial_loss=jnp.asarray(costs0[b]),
            history=History.concatenate(histories[b]),
            num_iterations=int(iterations[b]),
            num_evaluations=int(evaluations[b]),
            stop_reason=reasons[b],
            optimizer=opts.name,
            projected_grad_norm=final[b].projected_grad_norm,
            num_forward=int(forward[b]),
            seconds_per_evaluation=per_eval,
            multipliers=jnp.asarray(multipliers[b]),
            residual=jnp.asarray(residuals[b]),
        )
        for b in range(B)
    )
    return MultiStartResult(results, _best_index(results), rounds)
