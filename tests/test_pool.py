"""The lane pool of `simulate_batch` (`jaxsnake.simulation.integrate_pool`).

Oracles: `diffrax.diffeqsolve` on each element (the pool must take the same steps, so
the saved values agree to round-off), and the closed form of the harmonic oscillator,
x = a cos(ω t), v = −a ω sin(ω t), with the event x = a/2 at ω t = π/3."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
import pytest

import jaxsnake as js
from jaxsnake.simulation import initial_step, integrate_pool
from jaxsnake.simulation._events import ENDED_AT_EVENT, ENDED_AT_MAX_STEPS, ENDED_SUCCESSFULLY, end_code

TS = jnp.linspace(0.0, 3.0, 7)
ROOT = optx.Bisection(rtol=1e-12, atol=1e-12, flip=True)
# Two vmapped lanes round differently from one solve (measured: one lane alone equals
# diffeqsolve bitwise), so the step sequences may part at a borderline accept/reject;
# the states then agree to the tolerance, not to round-off. (The thesis batch tests
# hold 1e-12.) Where the step budget ends, the end times differ by as much (2e-6).
RTOL, ATOL = 1e-7, 1e-9


def oscillator(t, y, args):
    omega, _ = args
    return jnp.stack([y[1], -(omega**2) * y[0]])


def half_amplitude(t, y, args):
    # positive at t0, zero where x falls to the level (a/2, or below -a: never)
    _, level = args
    return y[0] - level


def closed_form(omegas, amps, t):
    """(x, v) of each oscillator at the times t: a cos(ω t) and −a ω sin(ω t), (elements, times)."""
    w, a, t = np.asarray(omegas)[:, None], np.asarray(amps)[:, None], np.asarray(t)[None, :]
    return a * np.cos(w * t), -a * w * np.sin(w * t)


def event_condition(t, y, args, **kwargs):
    return half_amplitude(t, y, args)


@eqx.filter_jit
def reference(y0, args, solver, controller, max_steps=40, event=True):
    """One `diffeqsolve`, set up as `simulate` sets it up (compiled, as the pool is)."""
    dt0 = initial_step(oscillator, solver, controller, 0.0, 3.0, y0, args, None)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(oscillator),
        solver,
        0.0,
        3.0,
        dt0,
        y0,
        args=args,
        saveat=diffrax.SaveAt(ts=TS, t1=True),
        stepsize_controller=controller,
        max_steps=max_steps,
        throw=False,
        event=diffrax.Event(event_condition, root_finder=ROOT) if event else None,
    )
    return sol.ts, sol.ys, end_code(sol.result), sol.stats["num_accepted_steps"]


@pytest.mark.parametrize("multiple", [1, 4], ids=["D=2", "padded to 4"])
@pytest.mark.parametrize("solver", [diffrax.Tsit5(), diffrax.Dopri8()], ids=["Tsit5", "Dopri8"])
def test_pool_takes_diffeqsolves_steps_with_refills_events_step_limits_and_padding(solver, multiple):
    """Nine oscillators on two lanes (so lanes are refilled seven times and the last
    ones finish in the narrow pool), the last two of them padding, and the state (D = 2)
    integrated as it is and padded with zeros to 4 entries: frequencies from 0.3
    to 3 rad/s so that some reach x = a/2 before t = 3 s and stop there, and one at
    9 rad/s without an event that exhausts the step budget of 40. Every saved value of
    every real element equals `diffeqsolve`'s (to `RTOL`, `ATOL`; the end of a step
    budget aside), the codes and step counts match, and the event time equals the
    closed form π/(3ω). The padded case also takes the caller's knowledge: the platform
    (only its form of the pool traced) and the condition's sign at t0 (not evaluated)."""
    omegas = jnp.array([0.3, 3.0, 0.5, 2.0, 1.0, 9.0, 2.5, 9.0, 9.0])
    amps = jnp.array([1.0, 2.0, 0.5, 1.5, 1.0, 3.0, 0.7, 1.0, 1.0])
    levels = (0.5 * amps).at[5].set(-10.0)
    y0s = jnp.stack([amps, jnp.zeros(9)], axis=1)
    controller = diffrax.PIDController(rtol=1e-9, atol=1e-9)
    pool = jax.jit(
        lambda y0s, args: integrate_pool(
            oscillator,
            half_amplitude,
            ROOT,
            solver,
            controller,
            0.0,
            3.0,
            TS,
            None,
            40,
            y0s,
            args,
            2,
            count=7,
            multiple=multiple,
            platform=None if multiple == 1 else jax.default_backend(),
            sign_at_t0=None if multiple == 1 else 1.0,  # x(0) = a > a/2, and > -10
        )
    )
    saved_ts, saved_ys, codes, steps = pool(y0s, (omegas, levels))
    assert saved_ys.shape == (9, TS.shape[0] + 1, 2)  # the padding is not returned
    seen = set()
    for i in range(7):
        ref = reference(y0s[i], (omegas[i], levels[i]), solver, controller)
        reached = int(jnp.sum(jnp.isfinite(ref[0]))) - 1  # the output times, then the end
        assert int(jnp.sum(jnp.isfinite(saved_ts[i]))) - 1 == reached
        np.testing.assert_allclose(saved_ys[i, :reached], ref[1][:reached], rtol=RTOL, atol=ATOL)
        if int(ref[2]) != ENDED_AT_MAX_STEPS:
            np.testing.assert_allclose(saved_ts[i, reached], ref[0][reached], rtol=RTOL, atol=ATOL)
            np.testing.assert_allclose(saved_ys[i, reached], ref[1][reached], rtol=RTOL, atol=ATOL)
        assert int(codes[i]) == int(ref[2]) and int(steps[i]) == int(ref[3])
        seen.add(int(codes[i]))
        if int(codes[i]) == ENDED_AT_EVENT:
            t_event = saved_ts[i][jnp.isfinite(saved_ts[i])][-1]
            # located on the dense interpolant, less accurate than the steps
            assert abs(float(t_event) - np.pi / (3 * float(omegas[i]))) < 1e-6
    assert seen == {ENDED_SUCCESSFULLY, ENDED_AT_EVENT, ENDED_AT_MAX_STEPS}


def test_the_state_is_padded_only_where_padding_cannot_change_a_step():
    """Oracle: the rule of `padded_size` (explicit Runge–Kutta stages are entrywise and a
    PID controller's only use of the size is its norm, which is given the leading
    entries; an implicit solver's Newton norm would count the padding)."""
    from jaxsnake.simulation._pool import padded_size

    pid = diffrax.PIDController(rtol=1e-9, atol=1e-9)
    assert padded_size(14, 4, diffrax.Dopri8(), pid) == 16
    assert padded_size(2, 8, js.UnrolledRungeKutta(diffrax.Tsit5()), diffrax.ConstantStepSize()) == 8
    assert padded_size(16, 4, diffrax.Dopri8(), pid) == 16
    assert padded_size(14, 4, diffrax.Kvaerno5(), pid) == 14
    assert padded_size(14, 1, diffrax.Dopri8(), pid) == 14


def test_a_wide_pool_narrows_and_keeps_every_element_exact():
    """48 oscillators on 32 lanes, frequencies 0.2–12 rad/s so that their step counts spread
    over two orders of magnitude: the last ones finish in the pools of 4 and 1 lanes
    (`_narrowings(32)`). Oracles: the closed form x = a cos(ω t), v = −a ω sin(ω t) at every
    output time (1e-7) and `diffeqsolve`'s accepted step count for each element (±1: two
    vmapped lanes may part from one solve at a borderline accept, see `RTOL`)."""
    from jaxsnake.simulation._pool import _narrowings

    assert _narrowings(32) == [4, 1]
    rng = np.random.default_rng(3)
    omegas = jnp.asarray(rng.permutation(np.geomspace(0.2, 12.0, 48)))
    amps = jnp.asarray(rng.uniform(0.5, 2.0, 48))
    y0s = jnp.stack([amps, jnp.zeros(48)], axis=1)
    args = (omegas, jnp.full(48, -10.0))
    solver, controller = diffrax.Tsit5(), diffrax.PIDController(rtol=1e-10, atol=1e-10)
    saved_ts, saved_ys, codes, steps = jax.jit(
        lambda y0s, args: integrate_pool(
            oscillator, None, None, solver, controller, 0.0, 3.0, TS, None, 4096, y0s, args, 32
        )
    )(y0s, args)
    assert np.all(np.asarray(codes) == ENDED_SUCCESSFULLY)
    x, v = closed_form(omegas, amps, TS)
    np.testing.assert_allclose(saved_ys[:, :-1, 0], x, atol=1e-7)
    np.testing.assert_allclose(saved_ys[:, :-1, 1], v, atol=1e-7)
    counts = np.asarray(steps)
    assert counts.max() > 20 * counts.min()  # a real tail
    for i in range(48):
        ref = reference(y0s[i], (omegas[i], args[1][i]), solver, controller, max_steps=4096, event=False)
        assert abs(int(counts[i]) - int(ref[3])) <= 1


def test_pool_without_event_matches_the_closed_form():
    """Oracle: x = a cos(ω t), v = −a ω sin(ω t) at the output times (rtol = atol =
    1e-10), and the final entry is the state at t1 = 3."""
    omegas = jnp.array([0.5, 1.0, 2.0])
    amps = jnp.array([1.0, 2.0, 0.5])
    y0s = jnp.stack([amps, jnp.zeros(3)], axis=1)
    controller = diffrax.PIDController(rtol=1e-10, atol=1e-10)
    saved_ts, saved_ys, codes, _ = integrate_pool(
        oscillator, None, None, diffrax.Tsit5(), controller, 0.0, 3.0, TS, None, 4096, y0s, (omegas, -amps), 2
    )
    np.testing.assert_array_equal(np.asarray(codes), ENDED_SUCCESSFULLY)
    t = np.concatenate([np.asarray(TS), [3.0]])
    np.testing.assert_allclose(saved_ts, np.broadcast_to(t, (3, 8)), rtol=0, atol=1e-12)
    x, v = closed_form(omegas, amps, t)
    np.testing.assert_allclose(saved_ys[..., 0], x, atol=1e-8)
    np.testing.assert_allclose(saved_ys[..., 1], v, atol=1e-8)


def test_batch_on_a_pool_with_refills_equals_single_runs_at_the_step_limit():
    """Oracle: `simulate` element by element. Five thesis boards on one lane each way
    (lanes=1) with a step budget some of them exhaust: statuses (success, step limit)
    and every leaf agree to 1e-12."""
    params = js.SnakeboardParams.thesis()
    states = jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2])
    q0, qdot0 = states(jnp.array([0.2, -0.3, 0.35, 0.05, -0.1]), jnp.array([0.0, 0.15, -0.2, 0.3, 0.1]))
    kw = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 5), rtol=1e-8, atol=1e-8, max_steps=30)
    batch = js.simulate_batch(params, q0, qdot0, lanes=1, cost_hint="speed", progress=False, **kw)
    statuses = set()
    for i in range(5):
        single = js.simulate(params, q0[i], qdot0[i], **kw)
        statuses.add(int(single.status))
        for b, s in zip(
            jax.tree.leaves(jax.tree.map(lambda x: x[i], batch)), jax.tree.leaves(single), strict=True
        ):
            np.testing.assert_allclose(np.asarray(b), np.asarray(s), rtol=0, atol=1e-12, equal_nan=True)
    assert statuses == {0, 3}


def test_batch_rejects_bad_lanes_and_a_constant_step_without_dt0():
    """Oracle: the documented ValueErrors."""
    params = js.SnakeboardParams.thesis()
    q0, qdot0 = js.initial_state_from_momenta(params, phi=0.2, phidot=0.0)[:2]
    q0, qdot0 = jnp.stack([q0, q0]), jnp.stack([qdot0, qdot0])
    with pytest.raises(ValueError, match="lanes must be a positive integer"):
        js.simulate_batch(params, q0, qdot0, t1=1.0, lanes=0, progress=False)
    with pytest.raises(ValueError, match="needs dt0"):
        js.simulate_batch(
            params, q0, qdot0, t1=1.0, stepsize_controller=diffrax.ConstantStepSize(), progress=False
        )
