"""A pool of integration lanes for a batch: each lane integrates one element of a queue
and, when that element ends, takes the next one.

A `vmap` of `diffrax.diffeqsolve` runs every element for as many steps as the slowest
element of its chunk needs; in the thesis benchmark (issue 4 §1) half the work of a
chunked batch was spent on elements that had already ended. Here a lane that ends is
refilled at once, so the work is the sum of the elements' steps, not the chunk's
maximum times its width.

The steps are diffrax's own, taken in the order of `diffeqsolve`'s loop:
`solver.step`, `controller.adapt_step_size` (with the same clipping to t1), the solver's
dense interpolation at the output times, the event's sign test after every step and
`optimistix.root_find` on the last step's interpolant. Each element's saved values
therefore equal those of `diffeqsolve` with `SaveAt(ts=ts, t1=True)` to round-off (the
batch tests check 1e-12). Forward only: the pool is not differentiable (use `simulate`
for gradients).
"""

import dataclasses
import functools
from collections.abc import Callable

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int, PyTree

from ._controllers import PredictiveController
from ._events import ENDED_AT_EVENT, ENDED_AT_MAX_STEPS, ENDED_OTHERWISE, ENDED_SUCCESSFULLY
from ._solvers import LoopedRungeKutta, UnrolledRungeKutta, initial_step

NARROWING = 8
"""When the queue is empty and at most `lanes // NARROWING` lanes are still running, they
move to a pool that narrow, and the last one to a pool of one lane."""


def _select(pred, new, old):
    """Leafwise `where(pred, new, old)`, `pred` broadcast along the trailing axes."""

    def pick(a, b):
        a = jnp.asarray(a)  # e.g. the FSAL flag, a Python bool after the first step
        return jnp.where(jnp.reshape(pred, pred.shape + (1,) * (a.ndim - pred.ndim)), a, b)

    return jax.tree.map(pick, new, old)


def _narrowings(lanes: int) -> list[int]:
    """The widths the pool narrows to, in turn."""
    widths = []
    for width in (lanes // NARROWING, 1):
        if 1 <= width < (widths[-1] if widths else lanes):
            widths.append(width)
    return widths


def _zeros(shape):
    return jnp.zeros(shape.shape, shape.dtype)


def _on_platform(platform: str | None, *args, cpu, default):
    """`cpu(*args)` or `default(*args)`: chosen now where the caller knows the `platform`
    the program is compiled for, else by `jax.lax.platform_dependent` at lowering (which
    traces, lowers and compiles both)."""
    if platform is None:
        return jax.lax.platform_dependent(*args, cpu=cpu, default=default)
    return (cpu if platform == "cpu" else default)(*args)


def _write_rows(buffer, index, values, platform: str | None = None):
    """`buffer.at[index].set(values)`: lane i writes `values[i]` at `buffer[index_i]`,
    where `index` is a tuple of (L,) integer arrays addressing the leading axes of
    `buffer` (lanes with nothing to write all address the spare row, where the last
    one wins).

    On a CPU the writes are a loop of `dynamic_update_slice`s, not a scatter: XLA:CPU
    compiles a while loop without scatters (and without custom calls) into a single
    kernel (its small-while-loop hoisting, see `jaxsnake._xla`), and a
    scatter in the pool's body would keep its ~700 fusions separate kernels. Elsewhere
    (a GPU) the scatter is the parallel write."""
    values = jnp.asarray(values, buffer.dtype)
    lanes = values.shape[0]

    def scatter(buffer, index, values):
        return buffer.at[index].set(values)

    def loop(buffer, index, values):
        index = tuple(jnp.asarray(ix, jnp.int32) for ix in index)
        trailing = (jnp.zeros((), jnp.int32),) * (buffer.ndim - len(index))

        def write(i, b):
            start = tuple(ix[i] for ix in index) + trailing
            update = jnp.reshape(values[i], (1,) * len(index) + values.shape[1:])
            return jax.lax.dynamic_update_slice(b, update, start)

        return jax.lax.fori_loop(0, lanes, write, buffer)

    return _on_platform(platform, buffer, index, values, cpu=loop, default=scatter)


def _clip_floor(t1):
    # diffeqsolve rounds a step end within 100 ULPs of t1 to t1. A loop, not 100 copies
    # of `prevbefore` (1,200 of the batch's 8,900 HLO operations, each compiled)
    return jax.lax.fori_loop(0, 100, lambda _, t: eqxi.prevbefore(t), jnp.asarray(t1))


class Lane(eqx.Module):
    """The state of one lane: the element it integrates (`e`; Q for an idle lane) and
    that element's place in `diffeqsolve`'s loop."""

    e: Int[Array, ""]
    tprev: Float[Array, ""]
    tnext: Float[Array, ""]
    y: Float[Array, " D"]
    solver_state: PyTree
    controller_state: PyTree
    k: Int[Array, ""]  # the next output time
    steps: Int[Array, ""]
    accepted: Int[Array, ""]
    failed: Bool[Array, ""]
    event: Bool[Array, ""]
    keep: Bool[Array, ""]  # whether the last step was accepted
    last: tuple  # the last step (tprev, tnext, dense output): outputs and the event root
    value: Float[Array, ""] | None  # the event condition after the last step


class Ends(eqx.Module):
    """How each element ended (row Q takes the writes of lanes with nothing to record)."""

    t: Float[Array, " Q+1"]
    y: Float[Array, "Q+1 D"]
    code: Int[Array, " Q+1"]
    accepted: Int[Array, " Q+1"]
    last: tuple | None  # each element's last step, for locating its event


class PoolState(eqx.Module):
    """The carry of the pool's while loops: the lanes, the output buffers (row Q: idle),
    the end records, the number of elements taken from the queue, and whether the lanes
    are still to be started (the first pass of the loop starts them, so that `start`,
    with its right-hand sides, is compiled once, in the loop)."""

    lanes: Lane
    out_ts: Float[Array, "Q+1 T"]
    out_ys: Float[Array, "Q+1 T D"]
    ends: Ends
    queued: Int[Array, ""]
    unstarted: Bool[Array, ""]


@dataclasses.dataclass(frozen=True, eq=False)
class _Pool:
    """The fixed data of one pool run and the steps of `diffeqsolve`'s loop on a lane.

    A plain frozen dataclass, not a PyTree: it lives only at trace time, and its bound
    methods are the bodies of the pool's while loops (hashed by identity)."""

    vector_field: Callable
    condition: Callable | None
    root_finder: optx.AbstractRootFinder | None
    solver: diffrax.AbstractSolver
    controller: diffrax.AbstractStepSizeController
    t0: Float[Array, ""]
    t1: Float[Array, ""]
    ts: Float[Array, " T"]
    dt0: float | None
    max_steps: int
    y0s: Float[Array, "Q D"]
    arg_arrays: PyTree
    arg_static: PyTree
    count: Int[Array, ""]
    floor: Float[Array, ""]  # step ends above it are rounded to t1 (`_clip_floor`)
    platform: str | None  # what the program is compiled for, where known (`_on_platform`)
    sign_at_t0: float | None  # the condition's sign at t0, where known

    def write(self, buffer, index, values):
        return _write_rows(buffer, index, values, self.platform)

    @functools.cached_property
    def started(self) -> Callable:
        """`start`, jitted: the idle lanes' template (`eval_shape`) and the refill then
        share one trace of it (and of its right-hand sides and condition)."""
        return jax.jit(self.start)

    @property
    def Q(self) -> int:
        return self.y0s.shape[0]

    @property
    def term(self):
        return diffrax.ODETerm(self.vector_field)

    def element(self, e):
        e = jnp.minimum(e, self.Q - 1)
        return self.y0s[e], eqx.combine(jax.tree.map(lambda x: x[e], self.arg_arrays), self.arg_static)

    def start(self, e) -> Lane:
        """A lane's state at t0 for element e (`diffeqsolve`'s initial state)."""
        y0, args = self.element(e)
        term, solver, t0, t1 = self.term, self.solver, self.t0, self.t1
        dtype = y0.dtype
        step0 = initial_step(self.vector_field, solver, self.controller, t0, t1, y0, args, self.dt0)
        order = solver.error_order(term)
        tnext, cstate = self.controller.init(term, t0, t1, y0, step0, args, solver.func, order)
        tnext = jnp.minimum(tnext, t1)
        solver_state = solver.init(term, t0, tnext, y0, args)
        shapes = eqx.filter_eval_shape(solver.step, term, t0, tnext, y0, args, solver_state, False)
        t0_ = jnp.asarray(t0, dtype)
        return Lane(
            e=e,
            tprev=t0_,
            tnext=jnp.asarray(tnext, dtype),
            y=y0,
            solver_state=solver_state,
            controller_state=cstate,
            k=jnp.zeros((), jnp.int32),
            steps=jnp.zeros((), jnp.int32),
            accepted=jnp.zeros((), jnp.int32),
            failed=jnp.zeros((), bool),
            event=jnp.zeros((), bool),
            keep=jnp.zeros((), bool),
            last=(t0_, t0_, jax.tree.map(_zeros, shapes[2])),
            value=self.value_at_t0(t0, y0, args),
        )

    def value_at_t0(self, t0, y0, args):
        """The condition at t0 (only its sign is used): its known sign, if given, saves
        an evaluation in every refill and a compiled copy of the condition."""
        if self.condition is None:
            return None
        if self.sign_at_t0 is not None:
            return jnp.asarray(self.sign_at_t0, y0.dtype)
        return self.condition(t0, y0, args)

    def running(self, lane: Lane):
        return (lane.tprev < self.t1) & ~lane.failed & ~lane.event & (lane.steps < self.max_steps)

    def step(self, lane: Lane) -> Lane:
        """One pass of `diffeqsolve`'s loop body, but for the outputs."""
        _, args = self.element(lane.e)
        term, solver, t1 = self.term, self.solver, self.t1
        tprev, tnext, y = lane.tprev, lane.tnext, lane.y
        y1, y_error, dense, solver_state, solver_result = solver.step(
            term, tprev, tnext, y, args, lane.solver_state, False
        )
        y_error = jnp.where(jnp.isnan(y_error), jnp.inf, y_error)
        keep, new_tprev, new_tnext, _, cstate, cresult = self.controller.adapt_step_size(
            tprev, tnext, y, y1, args, y_error, solver.error_order(term), lane.controller_state
        )
        new_tprev = jnp.minimum(new_tprev, t1)
        clipped = jnp.where(keep, t1, new_tprev + 0.5 * (t1 - new_tprev))
        new_tnext = jnp.where(new_tnext > self.floor, clipped, new_tnext)
        y_new = jnp.where(keep, y1, y)
        ok = diffrax.RESULTS.successful
        failed = (keep & (solver_result != ok)) | (cresult != ok)
        event, value = lane.event, lane.value
        if self.condition is not None:
            value = self.condition(new_tprev, y_new, args)
            event = jnp.sign(lane.value) != jnp.sign(value)
        return dataclasses.replace(
            lane,
            tprev=new_tprev,
            tnext=new_tnext,
            y=y_new,
            solver_state=_select(keep, solver_state, lane.solver_state),
            controller_state=cstate,
            steps=lane.steps + 1,
            accepted=lane.accepted + keep.astype(jnp.int32),
            failed=lane.failed | failed,
            keep=keep,
            last=(tprev, tnext, dense),
            event=event,
            value=value,
        )

    def interpolate(self, last, t):
        tprev, tnext, dense = last
        return self.solver.interpolation_cls(t0=tprev, t1=tnext, **dense).evaluate(t)

    def save_outputs(self, state: PoolState, active) -> PoolState:
        """The output times in the lanes' last steps, written straight into the chunk's
        buffers (row Q takes the writes of lanes with nothing to save)."""
        ts, T, Q, lanes = self.ts, self.ts.shape[0], self.Q, state.lanes

        def pending(k):
            return active & lanes.keep & (k < T) & (ts[jnp.minimum(k, T - 1)] <= lanes.last[1])

        def save(carry):
            k, out_ts, out_ys = carry
            now = pending(k)
            t = ts[jnp.minimum(k, T - 1)]
            rows = jnp.where(now, lanes.e, Q)
            column = jnp.broadcast_to(k, rows.shape)
            out_ts = self.write(out_ts, (rows, column), jnp.broadcast_to(t, rows.shape))
            out_ys = self.write(out_ys, (rows, column), jax.vmap(self.interpolate)(lanes.last, t))
            return k + now.astype(jnp.int32), out_ts, out_ys

        k, out_ts, out_ys = jax.lax.while_loop(
            lambda c: jnp.any(pending(c[0])), save, (lanes.k, state.out_ts, state.out_ys)
        )
        return dataclasses.replace(state, lanes=dataclasses.replace(lanes, k=k), out_ts=out_ts, out_ys=out_ys)

    def locate(self, e, last):
        """The event time of element e by the root finder on the interpolant of its last
        step, and the state there (as `diffeqsolve` after its loop)."""
        _, args = self.element(e)
        tprev, tnext, _ = last
        sol = optx.root_find(
            lambda t, _: self.condition(t, self.interpolate(last, t), args),
            self.root_finder,
            y0=tnext,
            options=dict(lower=tprev, upper=tnext),
            throw=False,
        )
        return sol.value, self.interpolate(last, sol.value), sol.result == optx.RESULTS.successful

    def locate_all(self, hit, last, t_end, y_end):
        """`locate` for the elements that were `hit` (the others keep `t_end`, `y_end`).
        On a CPU one element after the other, only where hit (the loop is one XLA:CPU
        kernel, and the root find's iterations are not run for every element); elsewhere
        a `vmap` over all of them."""
        Q = hit.shape[0]

        def everywhere(hit, last, t_end, y_end):
            return jax.vmap(self.locate)(jnp.arange(Q), last)

        def where_hit(hit, last, t_end, y_end):
            def one(e, carry):
                t_root, y_root, found = carry
                here = jax.tree.map(lambda x: x[e], last)
                t, y, ok = jax.lax.cond(
                    hit[e], lambda: self.locate(e, here), lambda: (t_root[e], y_root[e], found[e])
                )
                put = jax.lax.dynamic_update_index_in_dim  # not .at[e].set: no scatter
                return put(t_root, t, e, 0), put(y_root, y, e, 0), put(found, ok, e, 0)

            return jax.lax.fori_loop(0, Q, one, (t_end, y_end, jnp.ones(Q, bool)))

        return _on_platform(self.platform, hit, last, t_end, y_end, cpu=where_hit, default=everywhere)

    def finish(self, lane: Lane):
        """The final time, state and end code of a lane whose element has ended (an
        event is located after the loop)."""
        code = jnp.where(lane.failed, ENDED_OTHERWISE, ENDED_SUCCESSFULLY)
        # the loop's condition still held when the step budget ran out
        unfinished = (lane.tprev < self.t1) & ~lane.failed & ~lane.event
        code = jnp.where(unfinished, ENDED_AT_MAX_STEPS, code)
        return lane.tprev, lane.y, jnp.where(lane.event, ENDED_AT_EVENT, code)

    def refill(self, state: PoolState, ended) -> PoolState:
        """Record the lanes whose elements have ended and start them on the next ones."""
        lanes, ends, Q = state.lanes, state.ends, self.Q
        t_end, y_end, code = jax.vmap(self.finish)(lanes)
        rows = jnp.where(ended, lanes.e, Q)
        last = ends.last
        if self.condition is not None:
            last = jax.tree.map(lambda b, x: self.write(b, (rows,), x), ends.last, lanes.last)
        ends = Ends(
            t=self.write(ends.t, (rows,), t_end),
            y=self.write(ends.y, (rows,), y_end),
            code=self.write(ends.code, (rows,), code),
            accepted=self.write(ends.accepted, (rows,), lanes.accepted),
            last=last,
        )
        # a scan, not `cumsum`: XLA:CPU lowers that to a reduce-window, which (like a
        # scatter) keeps the loop from being compiled into one kernel
        following = state.queued + jax.lax.associative_scan(jnp.add, ended.astype(jnp.int32)) - 1
        following = jnp.where(following < self.count, following, Q)
        fresh = jax.vmap(self.started)(following)
        return dataclasses.replace(
            state,
            lanes=_select(ended, fresh, lanes),
            ends=ends,
            queued=state.queued + jnp.sum(ended),
            unstarted=jnp.zeros((), bool),
        )

    def body(self, state: PoolState) -> PoolState:
        active = state.lanes.e < self.Q
        state = dataclasses.replace(
            state, lanes=_select(active, jax.vmap(self.step)(state.lanes), state.lanes)
        )
        state = self.save_outputs(state, active)
        # before the first pass every lane is idle (element Q) and taken as ended
        ended = (active & ~jax.vmap(self.running)(state.lanes)) | state.unstarted
        return jax.lax.cond(jnp.any(ended), self.refill, lambda s, _: s, state, ended)


_NORMED = (PredictiveController, diffrax.PIDController)
"""The controllers whose only use of the state's size is their `norm`."""


class _LeadingNorm(eqx.Module):
    """A step-size controller's norm of the leading `size` entries (the rest is padding)."""

    norm: Callable
    size: int = eqx.field(static=True)

    def __call__(self, x):
        return self.norm(x[: self.size])


def padded_size(size: int, multiple: int, solver, controller) -> int:
    """The state size the pool integrates for `size` entries: the next multiple of
    `multiple` where padding cannot change a step (an explicit Runge–Kutta solver, whose
    stages are entrywise, and a controller whose only use of the state's size is its
    `norm`: `PredictiveController`, `PIDController`, or `ConstantStepSize`, which has none),
    else `size`."""
    explicit = isinstance(solver, (diffrax.AbstractERK, UnrolledRungeKutta, LoopedRungeKutta))
    sized = isinstance(controller, (*_NORMED, diffrax.ConstantStepSize))
    if multiple <= 1 or not (explicit and sized):
        return size
    return -(-size // multiple) * multiple


def _padded(vector_field, condition, controller, size: int, width: int):
    """The problem on states padded with zeros from `size` to `width` entries: the
    padding's derivative is zero, so it stays zero, and the controller's norm and the
    condition read the leading `size` entries only."""

    def padded_field(t, y, args):
        f = vector_field(t, y[:size], args)
        return jnp.concatenate([f, jnp.zeros(width - size, f.dtype)])

    padded_condition = None
    if condition is not None:

        def padded_condition(t, y, args):
            return condition(t, y[:size], args)

    if isinstance(controller, _NORMED):
        controller = eqx.tree_at(lambda c: c.norm, controller, _LeadingNorm(controller.norm, size))
    return padded_field, padded_condition, controller


def integrate_pool(
    vector_field: Callable,
    condition: Callable | None,
    root_finder,
    solver: diffrax.AbstractSolver,
    controller: diffrax.AbstractStepSizeController,
    t0,
    t1,
    ts,
    dt0,
    max_steps: int,
    y0s,
    element_args,
    lanes: int,
    count=None,
    multiple: int = 1,
    platform: str | None = None,
    sign_at_t0: float | None = None,
):
    """Integrate Q initial value problems y' = f(t, y, args_e), y(t0) = y0_e, on a pool
    of `lanes` lanes.

    **Arguments:**
    - `vector_field(t, y, args)`; `condition(t, y, args)` a scalar that ends the
      integration where it changes sign (located by `root_finder`), or `None`.
    - `solver`, `controller`, `dt0`, `max_steps`: as for `diffeqsolve`.
    - `t0`, `t1` scalars, `ts` (T,) output times in [t0, t1].
    - `y0s` (Q, D), `element_args` a PyTree whose array leaves have a leading axis Q.
    - `count`: integrate only the first `count` elements (a traced integer; default Q),
      the rest is padding whose outputs are left unset.
    - `lanes`: elements integrated at once (1 ≤ lanes ≤ Q). Put the costliest elements
      first: lanes are refilled in queue order, and the last elements to end finish in
      a pool of `lanes // NARROWING` lanes, the very last in a pool of one.
    - `multiple`: integrate the states padded with zeros to a multiple of this many
      entries (`padded_size`). The steps are the same to round-off: XLA may round the
      padded error estimate's last bits differently, so a borderline accept can go either
      way, as between two lanes and one. Why: on a CPU, XLA's dot of a stage's tableau
      row with the stages computes the entries past the last full SIMD vector one by
      one, each accumulated through memory. At D = 14 (the thesis board) that took a
      quarter of the pool's time (`perf`, 2026-12-18); padded to 16, the batch's
      throughput rose by a fifth.
    - `platform`: the platform the program is compiled for ("cpu", "gpu", …), where
      the caller knows it: the pool's CPU and other forms (`_write_rows`, `locate_all`)
      are then chosen when tracing, and only one is traced, lowered and compiled
      (`None`: both, chosen at lowering).
    - `sign_at_t0`: the sign of `condition` at t0 where the caller knows it for every
      element (`None`: it is evaluated, as `diffeqsolve` does).

    **Returns:** `(saved_ts (Q, T + 1), saved_ys (Q, T + 1, D), code (Q,),
    num_accepted_steps (Q,))`, laid out as `diffeqsolve`'s `sol.ts`, `sol.ys` for
    `SaveAt(ts=ts, t1=True)` (outputs reached, then the final state, then inf).
    """
    Q, size = y0s.shape
    T = ts.shape[0]
    D = padded_size(size, multiple, solver, controller)
    if D != size:
        vector_field, condition, controller = _padded(vector_field, condition, controller, size, D)
        y0s = jnp.pad(y0s, ((0, 0), (0, D - size)))
    arg_arrays, arg_static = eqx.partition(element_args, eqx.is_array)
    pool = _Pool(
        vector_field, condition, root_finder, solver, controller, t0, t1, ts, dt0, max_steps, y0s,
        arg_arrays, arg_static, Q if count is None else count, _clip_floor(t1), platform, sign_at_t0,
    )  # fmt: skip
    dtype = y0s.dtype
    # idle lanes (element Q, zeros), started by the loop's first pass (`PoolState.unstarted`)
    shapes = jax.eval_shape(jax.vmap(pool.started), jnp.arange(lanes))
    first = dataclasses.replace(jax.tree.map(_zeros, shapes), e=jnp.full(lanes, Q, shapes.e.dtype))
    last = None
    if condition is not None:
        last = jax.tree.map(lambda x: jnp.zeros((Q + 1,) + x.shape[1:], x.dtype), first.last)
    state = PoolState(
        lanes=first,
        out_ts=jnp.full((Q + 1, T), jnp.inf, dtype),
        out_ys=jnp.full((Q + 1, T, D), jnp.inf, dtype),
        ends=Ends(
            t=jnp.zeros(Q + 1, dtype),
            y=jnp.zeros((Q + 1, D), dtype),
            code=jnp.zeros(Q + 1, jnp.int32),
            accepted=jnp.zeros(Q + 1, jnp.int32),
            last=last,
        ),
        queued=jnp.asarray(0),
        unstarted=jnp.ones((), bool),
    )
    for width in _narrowings(lanes):
        # until the queue is empty and at most `width` lanes still run; they move on
        # to a pool that narrow (a wide one would step all its lanes for each of their
        # steps)

        def wide(state, width=width):
            active = state.lanes.e < Q
            going = jnp.any(active) | state.unstarted
            return going & ((state.queued < pool.count) | (jnp.sum(active) > width))

        state = jax.lax.while_loop(wide, pool.body, state)
        keep = jnp.argsort(~(state.lanes.e < Q), stable=True)[:width]
        state = dataclasses.replace(state, lanes=jax.tree.map(lambda x: x[keep], state.lanes))
    state = jax.lax.while_loop(lambda s: jnp.any(s.lanes.e < Q) | s.unstarted, pool.body, state)
    ends = state.ends
    t_end, y_end, code = ends.t[:Q], ends.y[:Q], ends.code[:Q]
    if condition is not None:
        hit = code == ENDED_AT_EVENT
        last = jax.tree.map(lambda x: x[:Q], ends.last)
        t_root, y_root, found = jax.lax.cond(
            jnp.any(hit),
            lambda: pool.locate_all(hit, last, t_end, y_end),
            lambda: (t_end, y_end, jnp.ones(Q, bool)),
        )
        t_end = jnp.where(hit, t_root, t_end)
        y_end = jnp.where(hit[:, None], y_root, y_end)
        code = jnp.where(hit & ~found, ENDED_OTHERWISE, code)

    # diffeqsolve's layout: the outputs up to the final time (those after an event's
    # root are dropped), then the final state, then inf.
    out_ts, out_ys = state.out_ts[:Q], state.out_ys[:Q]
    after = out_ts > t_end[:, None]
    out_ts = jnp.where(after, jnp.inf, out_ts)
    out_ys = jnp.where(after[:, :, None], jnp.inf, out_ys)
    saved_ts = jnp.concatenate([out_ts, jnp.full((Q, 1), jnp.inf, dtype)], axis=1)
    saved_ys = jnp.concatenate([out_ys, jnp.full((Q, 1, D), jnp.inf, dtype)], axis=1)
    k = jnp.sum(jnp.isfinite(out_ts), axis=1)
    rows = jnp.arange(Q)
    saved_ts = saved_ts.at[rows, k].set(t_end)
    saved_ys = saved_ys.at[rows, k].set(y_end)
    return saved_ts, saved_ys[..., :size], code, ends.accepted[:Q]
