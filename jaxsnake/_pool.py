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

from collections.abc import Callable

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import optimistix as optx

# How an integration ended (shared by `simulate`'s `diffeqsolve` and the pool).
ENDED_SUCCESSFULLY, ENDED_AT_EVENT, ENDED_AT_MAX_STEPS, ENDED_OTHERWISE = 0, 1, 2, 3


def end_code(result):
    """The end code of a `diffrax.RESULTS` value."""
    R = diffrax.RESULTS
    code = jnp.where(result == R.successful, ENDED_SUCCESSFULLY, ENDED_OTHERWISE)
    code = jnp.where(result == R.event_occurred, ENDED_AT_EVENT, code)
    return jnp.where(result == R.max_steps_reached, ENDED_AT_MAX_STEPS, code)


def initial_step(vector_field, solver, controller, t0, t1, y0, args, dt0):
    """dt0 as given, or for an adaptive controller the step its initial-step selection
    picks (Hairer, Nørsett & Wanner I, II.4) for the `ODETerm` itself. (`diffeqsolve`
    wraps its terms, for which that selection falls back to 0.01 whatever the problem.)"""
    if dt0 is not None or not isinstance(controller, diffrax.AbstractAdaptiveStepSizeController):
        return dt0
    term = diffrax.ODETerm(vector_field)
    tnext, _ = controller.init(term, t0, t1, y0, None, args, solver.func, solver.error_order(term))
    return jax.lax.stop_gradient(tnext - t0)


def _select(pred, new, old):
    """Leafwise `where(pred, new, old)`, `pred` broadcast along the trailing axes."""

    def pick(a, b):
        a = jnp.asarray(a)  # e.g. the FSAL flag, a Python bool after the first step
        return jnp.where(jnp.reshape(pred, pred.shape + (1,) * (a.ndim - pred.ndim)), a, b)

    return jax.tree.map(pick, new, old)


NARROWING = 8
"""When the queue is empty and at most `lanes // NARROWING` lanes are still running, they
move to a pool that narrow, and the last one to a pool of one lane."""


def _narrowings(lanes: int) -> list[int]:
    """The widths the pool narrows to, in turn."""
    widths = []
    for width in (lanes // NARROWING, 1):
        if 1 <= width < (widths[-1] if widths else lanes):
            widths.append(width)
    return widths


def _zeros(shape):
    return jnp.zeros(shape.shape, shape.dtype)


def _clip_floor(t1):
    # diffeqsolve rounds a step end within 100 ULPs of t1 to t1
    floor = t1
    for _ in range(100):
        floor = eqxi.prevbefore(floor)
    return floor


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

    **Returns:** `(saved_ts (Q, T + 1), saved_ys (Q, T + 1, D), code (Q,),
    num_accepted_steps (Q,))`, laid out as `diffeqsolve`'s `sol.ts`, `sol.ys` for
    `SaveAt(ts=ts, t1=True)` (outputs reached, then the final state, then inf).
    """
    Q, D = y0s.shape
    T = ts.shape[0]
    W = lanes
    count = Q if count is None else count
    term = diffrax.ODETerm(vector_field)
    order = solver.error_order(term)
    floor = _clip_floor(t1)
    arg_arrays, arg_static = eqx.partition(element_args, eqx.is_array)
    dtype = y0s.dtype

    def element(e):
        e = jnp.minimum(e, Q - 1)
        return y0s[e], eqx.combine(jax.tree.map(lambda x: x[e], arg_arrays), arg_static)

    def start(e):
        """A lane's state at t0 for element e (`diffeqsolve`'s initial state)."""
        y0, args = element(e)
        step0 = initial_step(vector_field, solver, controller, t0, t1, y0, args, dt0)
        tnext, cstate = controller.init(term, t0, t1, y0, step0, args, solver.func, order)
        tnext = jnp.minimum(tnext, t1)
        solver_state = solver.init(term, t0, tnext, y0, args)
        shapes = eqx.filter_eval_shape(solver.step, term, t0, tnext, y0, args, solver_state, False)
        lane = dict(
            e=e,
            tprev=jnp.asarray(t0, dtype),
            tnext=jnp.asarray(tnext, dtype),
            y=y0,
            solver=solver_state,
            controller=cstate,
            k=jnp.zeros((), jnp.int32),  # the next output time
            steps=jnp.zeros((), jnp.int32),
            accepted=jnp.zeros((), jnp.int32),
            failed=jnp.zeros((), bool),
            event=jnp.zeros((), bool),
            # the last step (its interval and dense output): outputs and the event root
            keep=jnp.zeros((), bool),
            last=(jnp.asarray(t0, dtype), jnp.asarray(t0, dtype), jax.tree.map(_zeros, shapes[2])),
        )
        if condition is not None:
            lane["value"] = condition(t0, y0, args)
        return lane

    def running(lane):
        return (lane["tprev"] < t1) & ~lane["failed"] & ~lane["event"] & (lane["steps"] < max_steps)

    def step(lane):
        """One pass of `diffeqsolve`'s loop body, but for the outputs."""
        _, args = element(lane["e"])
        tprev, tnext, y = lane["tprev"], lane["tnext"], lane["y"]
        y1, y_error, dense, solver_state, solver_result = solver.step(
            term, tprev, tnext, y, args, lane["solver"], False
        )
        y_error = jnp.where(jnp.isnan(y_error), jnp.inf, y_error)
        keep, new_tprev, new_tnext, _, cstate, cresult = controller.adapt_step_size(
            tprev, tnext, y, y1, args, y_error, order, lane["controller"]
        )
        new_tprev = jnp.minimum(new_tprev, t1)
        clipped = jnp.where(keep, t1, new_tprev + 0.5 * (t1 - new_tprev))
        new_tnext = jnp.where(new_tnext > floor, clipped, new_tnext)
        y_new = jnp.where(keep, y1, y)
        ok = diffrax.RESULTS.successful
        failed = (keep & (solver_result != ok)) | (cresult != ok)
        new = dict(
            lane,
            tprev=new_tprev,
            tnext=new_tnext,
            y=y_new,
            solver=_select(keep, solver_state, lane["solver"]),
            controller=cstate,
            steps=lane["steps"] + 1,
            accepted=lane["accepted"] + keep.astype(jnp.int32),
            failed=lane["failed"] | failed,
            keep=keep,
            last=(tprev, tnext, dense),
        )
        if condition is not None:
            value = condition(new_tprev, y_new, args)
            new["event"] = jnp.sign(lane["value"]) != jnp.sign(value)
            new["value"] = value
        return new

    def interpolate(last, t):
        tprev, tnext, dense = last
        return solver.interpolation_cls(t0=tprev, t1=tnext, **dense).evaluate(t)

    def save_outputs(pool, active, out_ts, out_ys):
        """The output times in the lanes' last steps, written straight into the chunk's
        buffers (row Q takes the writes of lanes with nothing to save)."""

        def pending(k):
            return active & pool["keep"] & (k < T) & (ts[jnp.minimum(k, T - 1)] <= pool["last"][1])

        def save(carry):
            k, out_ts, out_ys = carry
            now = pending(k)
            t = ts[jnp.minimum(k, T - 1)]
            rows = jnp.where(now, pool["e"], Q)
            out_ts = out_ts.at[rows, k].set(t)
            out_ys = out_ys.at[rows, k].set(jax.vmap(interpolate)(pool["last"], t))
            return k + now.astype(jnp.int32), out_ts, out_ys

        k, out_ts, out_ys = jax.lax.while_loop(
            lambda c: jnp.any(pending(c[0])), save, (pool["k"], out_ts, out_ys)
        )
        return dict(pool, k=k), out_ts, out_ys

    def locate(e, last):
        """The event time of element e by `root_finder` on the interpolant of its last
        step, and the state there (as `diffeqsolve` after its loop)."""
        _, args = element(e)
        tprev, tnext, _ = last
        sol = optx.root_find(
            lambda t, _: condition(t, interpolate(last, t), args),
            root_finder,
            y0=tnext,
            options=dict(lower=tprev, upper=tnext),
            throw=False,
        )
        return sol.value, interpolate(last, sol.value), sol.result == optx.RESULTS.successful

    def finish(lane):
        """The final time, state and end code of a lane whose element has ended (an
        event is located after the loop)."""
        code = jnp.where(lane["failed"], ENDED_OTHERWISE, ENDED_SUCCESSFULLY)
        # the loop's condition still held when the step budget ran out
        unfinished = (lane["tprev"] < t1) & ~lane["failed"] & ~lane["event"]
        code = jnp.where(unfinished, ENDED_AT_MAX_STEPS, code)
        return lane["tprev"], lane["y"], jnp.where(lane["event"], ENDED_AT_EVENT, code)

    def refill(carry):
        """Record the lanes whose elements have ended and start them on the next ones."""
        pool, ends, queued, ended = carry
        t_end, y_end, code = jax.vmap(finish)(pool)
        rows = jnp.where(ended, pool["e"], Q)
        ends = dict(
            ends,
            t=ends["t"].at[rows].set(t_end),
            y=ends["y"].at[rows].set(y_end),
            code=ends["code"].at[rows].set(code),
            accepted=ends["accepted"].at[rows].set(pool["accepted"]),
        )
        if condition is not None:
            ends["last"] = jax.tree.map(lambda b, x: b.at[rows].set(x), ends["last"], pool["last"])
        following = queued + jnp.cumsum(ended) - 1
        following = jnp.where(following < count, following, Q)
        fresh = jax.vmap(start)(following)
        fresh["e"] = following
        return _select(ended, fresh, pool), ends, queued + jnp.sum(ended)

    def body(carry):
        pool, out_ts, out_ys, ends, queued = carry
        active = pool["e"] < Q
        pool = _select(active, jax.vmap(step)(pool), pool)
        pool, out_ts, out_ys = save_outputs(pool, active, out_ts, out_ys)
        ended = active & ~jax.vmap(running)(pool)
        carry = (pool, ends, queued, ended)
        pool, ends, queued = jax.lax.cond(jnp.any(ended), refill, lambda c: c[:3], carry)
        return pool, out_ts, out_ys, ends, queued

    pool = jax.vmap(start)(jnp.where(jnp.arange(W) < count, jnp.arange(W), Q))
    ends = dict(
        t=jnp.zeros(Q + 1, dtype),
        y=jnp.zeros((Q + 1, D), dtype),
        code=jnp.zeros(Q + 1, jnp.int32),
        accepted=jnp.zeros(Q + 1, jnp.int32),
    )
    if condition is not None:
        ends["last"] = jax.tree.map(lambda x: jnp.zeros((Q + 1,) + x.shape[1:], x.dtype), pool["last"])
    outputs = (jnp.full((Q + 1, T), jnp.inf, dtype), jnp.full((Q + 1, T, D), jnp.inf, dtype))  # row Q: idle
    carry = (pool, *outputs, ends, jnp.asarray(W))
    for width in _narrowings(W):
        # until the queue is empty and at most `width` lanes still run; they move on
        # to a pool that narrow (a wide one would step all its lanes for each of their
        # steps)

        def wide(carry, width=width):
            active = carry[0]["e"] < Q
            return jnp.any(active) & ((carry[4] < count) | (jnp.sum(active) > width))

        carry = jax.lax.while_loop(wide, body, carry)
        keep = jnp.argsort(~(carry[0]["e"] < Q), stable=True)[:width]
        carry = (jax.tree.map(lambda x: x[keep], carry[0]),) + carry[1:]
    _, out_ts, out_ys, ends, _ = jax.lax.while_loop(lambda c: jnp.any(c[0]["e"] < Q), body, carry)
    t_end, y_end, code = ends["t"][:Q], ends["y"][:Q], ends["code"][:Q]
    if condition is not None:
        hit = code == ENDED_AT_EVENT
        last = jax.tree.map(lambda x: x[:Q], ends["last"])
        t_root, y_root, found = jax.lax.cond(
            jnp.any(hit),
            lambda: jax.vmap(locate)(jnp.arange(Q), last),
            lambda: (t_end, y_end, jnp.ones(Q, bool)),
        )
        t_end = jnp.where(hit, t_root, t_end)
        y_end = jnp.where(hit[:, None], y_root, y_end)
        code = jnp.where(hit & ~found, ENDED_OTHERWISE, code)

    # diffeqsolve's layout: the outputs up to the final time (those after an event's
    # root are dropped), then the final state, then inf.
    out_ts, out_ys = out_ts[:Q], out_ys[:Q]
    after = out_ts > t_end[:, None]
    out_ts = jnp.where(after, jnp.inf, out_ts)
    out_ys = jnp.where(after[:, :, None], jnp.inf, out_ys)
    saved_ts = jnp.concatenate([out_ts, jnp.full((Q, 1), jnp.inf, dtype)], axis=1)
    saved_ys = jnp.concatenate([out_ys, jnp.full((Q, 1, D), jnp.inf, dtype)], axis=1)
    k = jnp.sum(jnp.isfinite(out_ts), axis=1)
    rows = jnp.arange(Q)
    saved_ts = saved_ts.at[rows, k].set(t_end)
    saved_ys = saved_ys.at[rows, k].set(y_end)
    return saved_ts, saved_ys, code, ends["accepted"][:Q]
