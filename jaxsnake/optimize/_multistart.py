"""Running `ProjectedLBFGS` on gaits: the free parameters as one flat vector per start,
all starts' values and gradients in one batched (`vmap`) call per round, a host loop
that records each start's accepted iterates."""

import dataclasses
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from tqdm.auto import tqdm

from .._programs import cached_program
from ._problem import checked_times, compiled_step_checks_off
from ._quasi_newton import (
    FROZEN,
    NON_FINITE,
    RUNNING,
    STATUS_NAMES,
    ProjectedLBFGS,
    advance,
    check_box,
    init_state,
)


class Layout(eqx.Module):
    """Where the free entries of a gait sit in its flattened leaves."""

    treedef: object = eqx.field(static=True)
    shapes: tuple = eqx.field(static=True)
    free: tuple = eqx.field(static=True)

    def flatten(self, tree) -> np.ndarray:
        leaves = jax.tree_util.tree_leaves(tree)
        return np.concatenate([np.ravel(np.asarray(x, float)) for x in leaves])

    def unflatten(self, flat):
        out, start = [], 0
        for shape in self.shapes:
            size = int(np.prod(shape, dtype=int))
            out.append(flat[start : start + size].reshape(shape))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, out)


def layout_of(gait, trainable) -> Layout:
    leaves, treedef = jax.tree_util.tree_flatten(gait)
    shapes = tuple(tuple(np.shape(x)) for x in leaves)
    if trainable is None:
        mask = np.ones(sum(int(np.prod(s, dtype=int)) for s in shapes), bool)
    else:
        if jax.tree_util.tree_structure(trainable) != treedef:
            raise ValueError("trainable must have the structure of the gait")
        mask = np.concatenate(
            [
                np.ravel(np.broadcast_to(np.asarray(m) > 0, s))
                for m, s in zip(jax.tree_util.tree_leaves(trainable), shapes, strict=True)
            ]
        )
    return Layout(treedef, shapes, tuple(int(i) for i in np.flatnonzero(mask)))


def _stack(trees):
    return jax.tree_util.tree_map(
        lambda *xs: jnp.stack([jnp.asarray(x) for x in xs]) if eqx.is_array(xs[0]) else xs[0], *trees
    )


def _lane_value(problem, objective, layout: Layout, full, x):
    flat = full.at[jnp.asarray(layout.free, int)].set(x)
    gait = layout.unflatten(flat)
    return objective(gait) if problem is None else objective(problem.simulate(gait))


def _lane_value_and_grad(problem, objective, layout, full, x):
    fn = lambda x_: _lane_value(problem, objective, layout, full, x_)  # noqa: E731
    if problem is not None and problem.mode == "forward":
        # diffrax.ForwardMode: jacfwd (one tangent per free parameter)
        grad, value = jax.jacfwd(lambda x_: (fn(x_), fn(x_)), has_aux=True)(x)
        return value, grad
    return jax.value_and_grad(fn)(x)


@eqx.filter_jit
def _round(problem, objectives, layout, fulls, state, lower, upper, opts, gtol, max_iters):
    """Every lane's value and gradient at its trial point (one batched call), then one
    `advance` of each lane's state machine."""
    axes = jax.tree_util.tree_map(lambda x: 0 if eqx.is_array(x) else None, objectives)
    values, grads = eqx.filter_vmap(
        lambda o, fu, x: _lane_value_and_grad(problem, o, layout, fu, x), in_axes=(axes, 0, 0)
    )(objectives, fulls, state.trial)
    step = lambda s, f, g: advance(s, f, g, lower, upper, opts, gtol, max_iters)  # noqa: E731
    return jax.vmap(step)(state, values, grads)


# Kept across processes where the times were checked (no host callbacks).
_kept_round = cached_program(_round, when=lambda problem, *_: checked_times(problem))


@dataclasses.dataclass
class LaneRun:
    """One start's run: accepted iterates (x, f, projected-gradient norm, gradient,
    cumulative evaluations), final status, counts."""

    xs: list
    fs: list
    pgs: list
    grads: list
    evals: list
    status: str
    iterations: int
    evaluations: int


def minimize_projected(
    problem,
    objectives,
    gaits,
    opts: ProjectedLBFGS,
    *,
    bounds=None,
    trainable=None,
    max_iters: int,
    gtol: float,
    frozen=None,
    memory=None,
    progress: bool = True,
    desc: str = "optimize",
):
    """Run `opts` from every gait of `gaits` (one objective each) in lockstep.

    `memory`: per-start (S, Y, stored) curvature pairs of an earlier run (a warm start).

    **Returns:** `(layout, fulls, runs, seconds_per_round, rounds, memory)`: the flat
    layout, each start's full flat vector, one `LaneRun` per start (None for a frozen
    one), the median wall time of one batched round after the first (which compiles),
    the number of rounds (batched calls) and the final curvature pairs.

    **Raises:** `ValueError` for starts of another structure than the first, bounds with
    lower > upper, a start outside the bounds, or a non-finite objective at a start."""
    gaits = list(gaits)
    layout = layout_of(gaits[0], trainable)
    for i, g in enumerate(gaits[1:], 1):
        if jax.tree_util.tree_structure(g) != layout.treedef:
            raise ValueError(f"start {i} has another structure than start 0")
    free = np.asarray(layout.free, int)
    fulls = np.stack([layout.flatten(g) for g in gaits])
    for b, full in enumerate(fulls):
        if not np.all(np.isfinite(full)):
            raise ValueError(f"the objective is not finite at start {b}: its gait has non-finite parameters")
    x0 = fulls[:, free]
    n = free.size
    if bounds is None:
        lower, upper = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        lower = layout.flatten(bounds.lower)[free]
        upper = layout.flatten(bounds.upper)[free]
    check_box(x0, lower, upper)
    frozen = np.zeros(len(gaits), bool) if frozen is None else np.asarray(frozen, bool)
    state = _stack(
        [init_state(jnp.asarray(x), opts.memory_size, bool(fz)) for x, fz in zip(x0, frozen, strict=True)]
    )
    if memory is not None:
        state = eqx.tree_at(lambda s: (s.S, s.Y, s.stored), state, tuple(jnp.asarray(m) for m in memory))
    objectives = _stack(list(objectives))
    fulls_j = jnp.asarray(fulls)
    lower_j, upper_j = jnp.asarray(lower), jnp.asarray(upper)
    gtol_j, max_iters_j = jnp.asarray(gtol, float), jnp.asarray(max_iters, jnp.int32)

    runs = [None if fz else LaneRun([], [], [], [], [], "running", 0, 0) for fz in frozen]
    bar = tqdm(total=max_iters, desc=desc, disable=not progress, leave=False, file=sys.stderr)
    times, rounds = [], 0
    while True:
        t = time.perf_counter()
        try:
            with compiled_step_checks_off(problem):
                state, accepted = _kept_round(
                    problem, objectives, layout, fulls_j, state, lower_j, upper_j, opts, gtol_j, max_iters_j
                )
            status = np.asarray(state.status)
        except eqx.EquinoxRuntimeError as err:  # a check inside the solve (e.g. a NaN input)
            bar.close()
            where = "at a start" if rounds == 0 else f"in round {rounds + 1}"
            raise ValueError(f"the simulation failed {where}: {str(err).strip().splitlines()[-1]}") from err
        times.append(time.perf_counter() - t)
        rounds += 1
        accepted = np.asarray(accepted)
        if rounds == 1:
            bad = np.flatnonzero(status == NON_FINITE)
            if bad.size:
                bar.close()
                raise ValueError(f"the objective is not finite at start {int(bad[0])}")
        if accepted.any():
            xs, fs, pgs, gs = (np.asarray(v) for v in (state.x, state.f, state.pg_norm, state.g))
            evals = np.asarray(state.evaluations)
            for b in np.flatnonzero(accepted):
                run = runs[b]
                run.xs.append(xs[b])
                run.fs.append(float(fs[b]))
                run.pgs.append(float(pgs[b]))
                run.grads.append(gs[b])
                run.evals.append(int(evals[b]))
        live = [r for r in runs if r is not None]
        if live:
            bar.n = int(np.max(np.asarray(state.iterations)))
            bar.set_postfix(
                best=f"{min(r.fs[-1] for r in live if r.fs):.8g}",
                done=f"{int(np.sum((status != RUNNING) & (status != FROZEN)))}/{len(live)}",
            )
            bar.refresh()
        if not np.any(status == RUNNING):
            break
    bar.close()
    iterations, evaluations = np.asarray(state.iterations), np.asarray(state.evaluations)
    for b, run in enumerate(runs):
        if run is not None:
            run.status = STATUS_NAMES[int(status[b])]
            run.iterations = int(iterations[b])
            run.evaluations = int(evaluations[b])
    per_round = float(np.median(times[1:])) if len(times) > 1 else float(times[0])
    return layout, fulls, runs, per_round, rounds, (state.S, state.Y, state.stored)
