"""`PredictiveController` (Gustafsson's predictive step-size control), against its
formula worked out by hand and against the exact solution of y' = y² near its pole."""

import diffrax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake.simulation import PredictiveState

RTOL = ATOL = 1e-8
ORDER = 5


def _adapt(controller, h, y0, y1, y_error, state):
    keep, t0, t1, jump, new, result = controller.adapt_step_size(
        0.5, 0.5 + h, jnp.asarray(y0), jnp.asarray(y1), None, jnp.asarray(y_error), ORDER, state
    )
    return bool(keep), float(t0), float(t1), new


def _state(step, error, rejected):
    return PredictiveState(step=jnp.asarray(step), error=jnp.asarray(error), rejected=jnp.asarray(rejected))


def _scaled_error(y0, y1, y_error):
    # the RMS norm of y_err / (atol + rtol max(|y0|, |y1|)), by hand
    scale = ATOL + RTOL * np.maximum(np.abs(y0), np.abs(y1))
    return float(np.sqrt(np.mean((np.asarray(y_error) / scale) ** 2)))


Y0, Y1 = np.array([1.0, -2.0, 0.5]), np.array([1.1, -2.2, 0.4])


@pytest.mark.parametrize(
    "errors, earlier, why",
    [
        ((0.3, 0.1, 0.2), (0.0, 1.0, False), "first accepted step: the standard factor"),
        ((0.3, 0.1, 0.2), (0.2, 0.5, False), "an earlier accepted step, longer: the trend shrinks it"),
        ((0.03, 0.01, 0.02), (0.05, 0.5, False), "an earlier, shorter step: the standard factor wins"),
        ((0.3, 0.1, 0.2), (0.2, 0.5, True), "after a rejection: no growth"),
        ((4.0, 2.0, 3.0), (0.2, 0.5, False), "a rejected step"),
        ((400.0, 200.0, 300.0), (0.2, 0.5, False), "a rejected step, by far: the least factor"),
        ((1e-6, 1e-6, 1e-6), (0.0, 1.0, False), "a tiny error: the largest factor"),
    ],
)
def test_the_next_step_follows_gustafssons_formula(errors, earlier, why):
    controller = js.PredictiveController(rtol=RTOL, atol=ATOL)
    y_error = np.asarray(errors) * (ATOL + RTOL * np.maximum(np.abs(Y0), np.abs(Y1)))  # scaled: `errors`
    h = 0.1
    keep, t0, t1, new = _adapt(controller, h, Y0, Y1, y_error, _state(*earlier))

    eps = _scaled_error(Y0, Y1, y_error)
    h_prev, eps_prev, rejected = earlier
    standard = 0.9 * eps ** (-1 / ORDER)
    if eps < 1:
        factor = standard
        if h_prev > 0:
            factor = min(factor, standard * (h / h_prev) * (eps_prev / eps) ** (1 / ORDER))
        factor = min(max(factor, 0.2), 1.0 if rejected else 10.0)
        expected = (True, 0.5 + h, 0.5 + h + h * factor)
    else:
        factor = min(max(standard, 0.2), 0.9)
        expected = (False, 0.5, 0.5 + h * factor)
    assert keep == expected[0], why
    np.testing.assert_allclose([t0, t1], expected[1:], rtol=1e-14, atol=0)
    assert bool(new.rejected) == (not keep)
    if keep:
        assert float(new.step) == pytest.approx(h, rel=1e-14)
        assert float(new.error) == pytest.approx(max(eps, 0.01), rel=1e-14)
    else:  # a rejection keeps the last accepted step's record
        assert (float(new.step), float(new.error)) == (h_prev, eps_prev)


def test_a_nan_step_is_rejected_with_the_least_factor():
    controller = js.PredictiveController(rtol=RTOL, atol=ATOL)
    nan = np.full(3, np.nan)
    keep, t0, t1, _ = _adapt(controller, 0.1, Y0, nan, nan, _state(0.2, 0.5, False))
    assert not keep
    np.testing.assert_allclose([t0, t1], [0.5, 0.5 + 0.1 * 0.2], rtol=1e-14)


POLE_END = 0.999


@pytest.fixture(scope="module")
def pole_runs():
    """y' = y², y(0) = 1, on [0, 0.999]: y = 1/(1 − t), a pole at t = 1 that makes each
    step shorter than the last; per solver, (PID, predictive) as (steps, rejected, relative error)."""
    term = diffrax.ODETerm(lambda t, y, args: y**2)
    exact = 1.0 / (1.0 - POLE_END)
    runs = {}
    for solver in (diffrax.Tsit5(), diffrax.Dopri8()):
        row = []
        for controller in (
            diffrax.PIDController(rtol=RTOL, atol=ATOL),
            js.PredictiveController(rtol=RTOL, atol=ATOL),
        ):
            sol = diffrax.diffeqsolve(
                term, solver, 0.0, POLE_END, None, jnp.ones(1), stepsize_controller=controller, max_steps=9999
            )
            steps, rejected = int(sol.stats["num_steps"]), int(sol.stats["num_rejected_steps"])
            row.append((steps, rejected, abs(float(sol.ys[-1, 0]) - exact) / exact))
        runs[type(solver).__name__] = row
    return runs


@pytest.mark.parametrize("solver", ["Tsit5", "Dopri8"])
def test_near_a_pole_it_is_as_accurate_as_pid_with_few_rejected_steps(pole_runs, solver):
    (pid_steps, pid_rejected, pid_error), (steps, rejected, error) = pole_runs[solver]
    # the exact solution, to the accuracy the same tolerance gives diffrax's controller
    assert error < 1e-4
    assert error < 2 * pid_error
    # PID rejects about every other step on the way to the pole (31 of 65 with Dopri8)
    assert pid_rejected > 0.3 * pid_steps
    assert rejected <= 3
    assert steps < 0.75 * pid_steps


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(rtol=0.0, atol=1e-8), "rtol"),
        (dict(rtol=1e-8, atol=float("inf")), "atol"),
        (dict(rtol=1e-8, atol=1e-8, safety=1.0), "factors"),
        (dict(rtol=1e-8, atol=1e-8, factormin=0.95), "factors"),
        (dict(rtol=1e-8, atol=1e-8, factormax=0.5), "factors"),
    ],
)
def test_bad_settings_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        js.PredictiveController(**kwargs)


def test_it_is_the_default_and_follows_the_tolerances():
    controller = js.SimulationOptions(t1=1.0, rtol=1e-7, atol=1e-9).stepsize_controller
    assert isinstance(controller, js.PredictiveController)
    assert (float(controller.rtol), float(controller.atol)) == (1e-7, 1e-9)


def test_a_new_tolerance_reuses_the_compiled_solve_and_gives_the_static_tolerances_result():
    """Oracles: JAX's compile events, and a second formulation bit for bit. The default
    controller holds its tolerances as arrays, so a solve at another tolerance (a
    convergence study) runs the program compiled for the first; its outputs equal, bit for
    bit, those of the controller given with the tolerances as Python floats (static parts
    of a program compiled for them alone)."""
    from jax import monitoring

    compiles = []

    def listen(event, _, **kw):
        name = kw.get("fun_name", "")
        if event.endswith("backend_compile_duration") and "solve_initial_value_problem" in name:
            compiles.append(name)

    tolerances = (1e-4, 1e-12)
    q0, qdot0 = jnp.array([0.1, 0.2, 0.0]), jnp.array([0.3, -0.2, 0.0])
    options = dict(t1=0.9, ts=jnp.linspace(0.0, 0.9, 5))  # shapes of this test only
    monitoring.register_event_duration_secs_listener(listen)
    try:
        runs = [js.simulate(js.Heisenberg(), q0, qdot0, rtol=tol, atol=tol, **options) for tol in tolerances]
    finally:
        monitoring.unregister_event_duration_listener(listen)
    assert len(compiles) == 1, compiles
    assert int(runs[1].num_steps) > int(runs[0].num_steps)  # the tolerance reached the run
    for tol, run in zip(tolerances, runs, strict=True):
        floats = js.PredictiveController(rtol=tol, atol=tol)
        static = js.simulate(js.Heisenberg(), q0, qdot0, stepsize_controller=floats, **options)
        assert int(static.num_steps) == int(run.num_steps)
        np.testing.assert_array_equal(np.asarray(static.q), np.asarray(run.q))
        np.testing.assert_array_equal(np.asarray(static.qdot), np.asarray(run.qdot))
