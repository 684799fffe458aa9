"""How an integration ends: the singularity event, the end codes and the status.

An integration stops, by a diffrax event located by bisection, just short of where the
constraint one-forms lose rank or the system matrix K(q) (for L₁ the aᵢⱼ of (2.27))
becomes singular (`singularity_indicators`). Both the single run (`diffeqsolve`) and the
lane pool of a batch report how they ended as an end code, which `status` turns into the
`Trajectory.status` of `STATUS_NAMES`.

The derivative of the stop time is not left to the root find: its condition reads the
state and the system without gradient, and `with_stop_time_derivative` puts dt* on the
last save by the implicit function theorem (`diffrax`'s root find would differentiate it
by optimistix's implicit adjoint, through lineax and a host callback).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from ..systems import num_coordinates
from ._dynamics import singularity_indicators, without_gradient

# Where |indicator| (see `singularity_indicators`) falls below these, a configuration
# counts as singular; integration stops there, just short of the singular set.
RANK_TOLERANCE = 1e-9
SINGULAR_TOLERANCE = 1e-9
# det K also vanishes (doubly) where the constraints lose rank, so its margin is met
# first near such points; a stop with |rank indicator| below this is a rank loss.
RANK_CLASSIFICATION = 1e-3

# How an integration ended (shared by `simulate`'s `diffeqsolve` and the pool).
ENDED_SUCCESSFULLY, ENDED_AT_EVENT, ENDED_AT_MAX_STEPS, ENDED_OTHERWISE = 0, 1, 2, 3

# flip=True: the margin always decreases through its root. (The default "detect" checks
# the bracket, which under vmap fails for the elements without an event.)
SINGULARITY_ROOT_FINDER = optx.Bisection(rtol=1e-12, atol=1e-12, flip=True)


def end_code(result):
    """The end code of a `diffrax.RESULTS` value."""
    R = diffrax.RESULTS
    code = jnp.where(result == R.successful, ENDED_SUCCESSFULLY, ENDED_OTHERWISE)
    code = jnp.where(result == R.event_occurred, ENDED_AT_EVENT, code)
    return jnp.where(result == R.max_steps_reached, ENDED_AT_MAX_STEPS, code)


def singularity_margins(system, y, N: int, signs, linear_solver: str = "lu", scalarize: bool = False):
    """How far the state is from each singular set: sign(indicator at t0) · indicator −
    tol, which crosses zero before the indicator does, however large the step."""
    rank, matrix = singularity_indicators(system, y[:N], linear_solver, scalarize)
    return signs[0] * rank - RANK_TOLERANCE, signs[1] * matrix - SINGULAR_TOLERANCE


def singularity_condition(system, y, N: int, signs, linear_solver: str = "lu", scalarize: bool = False):
    """The event condition: the nearer of the two margins (one scalar, so bisection can
    locate the crossing)."""
    return jnp.minimum(*singularity_margins(system, y, N, signs, linear_solver, scalarize))


def singularity_event(
    N: int, signs, linear_solver: str = "lu", scalarize: bool = False, locate: bool = True
) -> diffrax.Event:
    """The diffrax event that stops at the singular sets; its condition reads the system
    from `args[0]`, both without gradient: the stop time's derivative is
    `with_stop_time_derivative`'s.

    `locate=False` leaves out the root find: the run then ends at the end of the step in
    which the condition changed sign, after the same steps. (`simulate` compiles that
    program first and integrates again with the located event only where it stopped: a
    root find is about a fifth of a first call's compilation.)"""

    def condition(t, y, args, **kwargs):
        return singularity_condition(*without_gradient((args[0], y)), N, signs, linear_solver, scalarize)

    return diffrax.Event(condition, root_finder=SINGULARITY_ROOT_FINDER if locate else None)


def last_save_index(saved_ts):
    """The index of the final state among the saves of `SaveAt(ts=ts, t1=True)`: diffrax
    packs them, the ts reached first, then the t1 (or event) save, then inf."""
    return jnp.sum(jnp.isfinite(saved_ts)) - 1


def with_stop_time_derivative(dynamics, args, saved_ts, saved_ys, code, N: int, signs):
    """`(saved_ts, saved_ys)` of `SaveAt(ts=ts, t1=True)`, unchanged, whose derivative
    carries the stop time's where the run ended at the singularity event.

    At the stop the condition c(θ, y(t*; θ)) = 0 (`singularity_condition`; θ the system's
    parameters and whatever y depends on), so by the implicit function theorem

        dt* = −dc / (∇_y c · f(t*, y*)),   dy(t*) = ∂y/∂θ|_t dθ + f(t*, y*) dt*,

    with dc the derivative of c at fixed t and f the vector field. The save at t* carries
    ∂y/∂θ|_t (diffrax interpolates there at the root find's time, which has no derivative:
    `singularity_event`); the derivative rule (`jax.custom_jvp`, so the forward program
    holds none of it) adds the dt* terms to the last save. Elsewhere nothing changes. Where
    the trajectory meets the singular set tangentially (∇_y c · f = 0) the derivative is
    not finite.

    **Arguments:** `dynamics` the vector field f(t, y, args), a `Dynamics` (its linear
    solver and `scalarize` also give the condition's); `args` its arguments (the system
    first); `saved_ts` (T + 1,), `saved_ys` (T + 1, D); `code` the end code; `N`, `signs`
    as for `singularity_condition`.
    """

    # only floating arrays pass through the custom_jvp; the rest of args (integers,
    # functions, Python numbers of a user's system or control) is closed over
    arrays, rest = eqx.partition(args, eqx.is_inexact_array)
    # evaluated once, after the loop: by LAPACK (`Dynamics.solved_by_lapack`)
    dynamics = dynamics.solved_by_lapack()
    linear_solver, scalarize = dynamics.linear_solver, dynamics.scalarize

    def condition(arrays_, y, signs_):
        return singularity_condition(eqx.combine(arrays_, rest)[0], y, N, signs_, linear_solver, scalarize)

    @jax.custom_jvp
    def saves(ts, ys, code_, signs_, arrays_):
        return ts, ys

    @saves.defjvp
    def saves_jvp(primals, tangents):
        ts, ys, code_, signs_, arrays_ = primals
        dts, dys, _, _, darrays = tangents
        last = last_save_index(ts)
        at_last = jnp.arange(ts.shape[0]) == last
        t_stop, y_stop = ts[last], ys[last]
        # one linearisation of c at the stop: dc along the tangents, ∇_y c · f along f
        _, linear = jax.linearize(lambda a, y: condition(a, y, signs_), arrays_, y_stop)
        velocity = dynamics(t_stop, y_stop, eqx.combine(arrays_, rest))
        dc = linear(darrays, dys[last])
        rate = linear(jax.tree.map(jnp.zeros_like, arrays_), velocity)
        stopped = code_ == ENDED_AT_EVENT
        dt = jnp.where(stopped, -dc / jnp.where(stopped, rate, 1.0), 0.0)
        return (ts, ys), (
            dts + jnp.where(at_last, dt, 0.0),
            dys + jnp.where(at_last[:, None], velocity[None, :] * dt, 0.0),
        )

    return saves(saved_ts, saved_ys, code, signs, arrays)


def rank_margin(system, y, signs):
    """The first of `singularity_margins`, sign(rank indicator at t0) · rank indicator −
    tol, alone (it reads the system's coordinates, the first n entries of y): all that
    `status` needs of the final state."""
    n = num_coordinates(system)
    return signs[0] * system.constraint_rank_indicator(y[:n]) - RANK_TOLERANCE


def status(code, rank):
    """The `Trajectory.status` (an index into `STATUS_NAMES`) of an end code and the
    final state's `rank_margin`, `rank`.

    Where the event stopped the run, the nearer margin (`singularity_condition`) is zero
    to the root find's tolerance, so the rank margin tells which set was met: below
    `RANK_CLASSIFICATION` the constraints lose rank (det K vanishes there too, doubly, so
    its margin may be the one met first), above it the rank margin is not the zero one and
    K is singular. (The matrix margin at the stop adds nothing, and its det K is a second
    LU factorisation of the final state to compile.)"""
    out = jnp.where(code == ENDED_SUCCESSFULLY, 0, 4)
    event = jnp.where(rank < RANK_CLASSIFICATION, 2, 1)
    out = jnp.where(code == ENDED_AT_EVENT, event, out)
    out = jnp.where(code == ENDED_AT_MAX_STEPS, 3, out)
    return out.astype(jnp.int32)
