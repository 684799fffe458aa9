"""`optimize_gait`: gradient-based gait optimisation with any optax optimiser."""

import functools
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
import optax.tree_utils as otu
from jaxtyping import Array, Float, Int, PyTree
from tqdm.auto import tqdm

from ._bounds import Box
from ._objectives import AbstractObjective, AugmentedLagrangian, TargetPose
from ._problem import GaitProblem

STOP_REASONS = ("max_iters", "gtol", "no_improvement", "non_finite", "constraint_tol")


class History(eqx.Module):
    """One row per evaluated iterate: `loss` (n,), `grad_norm` (n,) (Euclidean norm of the
    gradient with respect to the optimiser's free variables), `params` (the gait at each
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
    evaluations in all) and `stop_reason` (one of `STOP_REASONS`)."""

    gait: PyTree
    loss: Float[Array, ""]
    initial_gait: PyTree
    initial_loss: Float[Array, ""]
    history: History
    num_iterations: int = eqx.field(static=True)
    num_evaluations: int = eqx.field(static=True)
    stop_reason: str = eqx.field(static=True)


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


def optimize_gait(
    problem: GaitProblem | None,
    objective,
    gait,
    optimizer: optax.GradientTransformation | None = None,
    *,
    bounds: Box | None = None,
    trainable: PyTree | None = None,
    max_iters: int = 200,
    gtol: float = 1e-8,
    ftol: float = 1e-12,
    patience: int = 25,
    progress: bool = True,
    desc: str = "optimize_gait",
) -> OptimizationResult:
    """Minimise J(simulate(gait)) over the gait parameters with an optax optimiser.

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
    - `optimizer`: any optax `GradientTransformation` (default `optax.lbfgs()`). The
      step is compiled once per optimiser object: reuse the object across calls;
    - `bounds`: a `Box` (tanh reparametrisation or projection); the initial gait must lie
      in it;
    - `trainable`: a PyTree like `gait` with 1 for entries to optimise and 0 for fixed
      ones (default: all entries);
    - `max_iters`; early stopping when the gradient norm falls below `gtol`, or when the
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
    optimizer = _default_lbfgs() if optimizer is None else optimizer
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
    for it in range(max_iters + 1):
        value, gnorm, z_new, new_state, steps, grad = _step(z, opt_state, loss, optimizer)
        value, gnorm = float(value), float(gnorm)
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
    )


@eqx.filter_jit
def _cost_and_residual(problem, cost, constraint, gait):
    traj = problem.simulate(gait)
    return cost(traj), constraint.residual(traj)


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
    J + λ·c + ½μ|c|² with `optimize_gait` (default L-BFGS), then λ ← λ + μc, raising μ by
    `penalty_growth` when |c| has not fallen by a factor 4, until max |cᵢ| ≤ `tol`.

    **Returns:** `(result, residual)`: the result's `loss` is the cost J of its gait and
    `history` joins the inner runs; `residual` is c at the returned gait.

    **Raises:** `ValueError` as `optimize_gait`, or for non-positive `tol`/`penalty`.
    """
    if not (tol > 0 and penalty > 0):
        raise ValueError(f"tol and penalty must be positive, got {tol}, {penalty}")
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
