"""`SimulationOptions`: how to integrate — times, model, formulation, solver settings —
checked once and shared by `simulate`, `simulate_batch` and the gradient code."""

import contextlib

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..mechanics import as_float, check_linear_solver, is_concrete
from ._controllers import PredictiveController

MODELS = ("extended", "nonholonomic")
FORMULATIONS = ("lagrangian", "hamiltonian")


def default_output_times(t0, t1, num: int):
    """`num` evenly spaced output times on [t0, t1]: by NumPy where the times are concrete
    (`jnp.linspace` would compile its own small programs eagerly there, a few tenths of a
    second of every first call), else `jnp.linspace`."""
    if is_concrete(t0, t1):
        return as_float(np.linspace(float(t0), float(t1), num))
    return jnp.linspace(t0, t1, num)


def check_times(t0, t1, ts):
    """`ValueError` for non-finite or unordered times, or output times `ts` outside [t0, t1]
    or not strictly increasing (each check where its values are concrete)."""
    if is_concrete(t0, t1):
        t0_, t1_ = float(t0), float(t1)
        if not (np.isfinite(t0_) and np.isfinite(t1_)):
            raise ValueError(f"t0 and t1 must be finite, got t0={t0_}, t1={t1_}")
        if t1_ <= t0_:
            raise ValueError(f"t1 must be greater than t0, got t0={t0_}, t1={t1_}")
    if ts.ndim != 1 or ts.shape[0] < 1:
        raise ValueError(f"ts must be a non-empty vector of output times, got shape {ts.shape}")
    if is_concrete(ts, t0, t1):
        a = np.asarray(ts)
        if not np.all(np.isfinite(a)):
            raise ValueError("output times ts contain NaN or inf")
        if np.any(np.diff(a) <= 0):
            raise ValueError("output times ts must be strictly increasing")
        if a[0] < float(t0) or a[-1] > float(t1):
            raise ValueError(
                f"output times ts must lie in [t0, t1] = [{float(t0)}, {float(t1)}], got [{a[0]}, {a[-1]}]"
            )


def _check_positive_finite(name: str, value, allow_zero: bool = False):
    if value is None or not is_concrete(value):
        return
    arr = np.asarray(value, dtype=float)
    if arr.shape != ():
        raise ValueError(f"{name} must be a scalar, got shape {arr.shape}")
    v = float(arr)
    if not (np.isfinite(v) and (v >= 0 if allow_zero else v > 0)):
        raise ValueError(f"{name} must be {'non-negative' if allow_zero else 'positive'} and finite, got {v}")


class SimulationOptions(eqx.Module):
    """How a simulation integrates: the arguments of `simulate` other than the system, the
    initial state and the control (and, for a batch, shared by every element).

    **Arguments:**
    - `t1`, `t0`: time span [s]; `ts`: output times in [t0, t1] (default 101 evenly
      spaced).
    - `model`: `"extended"` (the thesis's L₁ (2.7)–(2.8), λ as coordinates) or
      `"nonholonomic"` (Lagrange–d'Alembert (1.47)).
    - `formulation`: `"lagrangian"` (state (q, q̇), (2.10)) or `"hamiltonian"` (state
      (q, p), (2.29); extended model only).
    - `solver`, `stepsize_controller`, `adjoint`, `dt0`, `max_steps`, `progress_meter`:
      passed to `diffrax.diffeqsolve`; defaults Tsit5 and `PredictiveController`
      (Gustafsson's predictive control: where the step must shrink step after step, as
      near a singular configuration, it rejects few steps, which diffrax's
      `PIDController` does every other step) at `rtol` = `atol` = 1e-10, and for `dt0`
      the controller's initial-step selection. The default controller holds `rtol` and
      `atol` as arrays, values of the compiled solve rather than parts of it: a run at
      another tolerance (a convergence study) reuses the program compiled for the first.
      A controller passed in keeps its fields as given (Python floats there are static:
      one compilation per tolerance).
    - `stop_at_singularity`: stop, by a diffrax event located by bisection, where the
      constraints lose rank or the system matrix (2.27) becomes singular. (`simulate`
      called on concrete arrays locates the stop only where the run stopped: it
      integrates again then, with the same steps; see `singularity_event`.)
    - `stabilization`: Baumgarte α ≥ 0 [1/s] of the nonholonomic model.
    - `linear_solver`: `"lu"` (default, LAPACK, `mechanics.lu_solve`), `"schur"` (the
      saddle-point matrices by the Schur complement in elementwise operations, several
      times faster in a batch on CPU; needs non-vanishing leading principal minors of M)
      or `"pivoted"` (LU with partial pivoting in elementwise operations,
      `mechanics.pivoted_solve`: LAPACK's pivots, any nonsingular matrix; no LAPACK call
      in the loop, so that XLA:CPU compiles it into one kernel). With `"schur"` or `"pivoted"` the
      checkpointed adjoint differentiates the solve by its adjoint rule; another adjoint
      differentiates their arithmetic. What `simulate` evaluates once, outside the loop (the
      initial step, the solver's first state, the stop time's derivative), solves by LAPACK
      whatever the option (`Dynamics.solved_by_lapack`): the same values to round-off, a
      smaller program.
    - `scalarize`: evaluate the right-hand side and the singularity indicators as the
      scalar programs of their entries (`jaxsnake.scalarize`): the same values to
      round-off, with the structural zeros of the mass matrix folded at trace time: about
      a third of the cost of an evaluation on CPU. Use it with a solver that evaluates
      the stages in a loop, `LoopedRungeKutta` (what the batch benchmark runs, with
      `Dopri8`) or diffrax's own Runge–Kutta methods (with `Dopri8`: 1.5–1.9× the
      throughput of the array right-hand side under `UnrolledRungeKutta`, compiled in a
      quarter of the time); `UnrolledRungeKutta` inlines the program once a stage and
      runs it ~3× slower an evaluation.
      Needs `linear_solver="schur"`, and a right-hand side without control flow
      (`cond`, `while`) or indices known only at run time.

    **Raises:** `ValueError` for t1 ≤ t0 or non-finite times, output times outside
    [t0, t1] or not increasing, non-positive tolerances, a non-positive `dt0`, a
    `max_steps` that is not a positive integer, a negative or non-finite
    `stabilization`, an unknown model, formulation or linear solver, the Hamiltonian
    formulation of the nonholonomic model, a constant step size without `dt0`, and
    `scalarize` that is not a bool or comes without the Schur solve.
    """

    t0: Float[Array, ""]
    t1: Float[Array, ""]
    ts: Float[Array, " T"]
    stabilization: Float[Array, ""]
    solver: diffrax.AbstractSolver
    stepsize_controller: diffrax.AbstractStepSizeController
    adjoint: diffrax.AbstractAdjoint
    progress_meter: diffrax.AbstractProgressMeter
    dt0: float | None
    model: str = eqx.field(static=True)
    formulation: str = eqx.field(static=True)
    linear_solver: str = eqx.field(static=True)
    scalarize: bool = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    stop_at_singularity: bool = eqx.field(static=True)
    times_checked: bool = eqx.field(static=True)  # t0, t1, ts were concrete and checked

    def __init__(
        self,
        *,
        t1,
        t0=0.0,
        ts=None,
        model: str = "extended",
        formulation: str = "lagrangian",
        solver: diffrax.AbstractSolver | None = None,
        stepsize_controller: diffrax.AbstractStepSizeController | None = None,
        rtol: float = 1e-10,
        atol: float = 1e-10,
        dt0=None,
        adjoint: diffrax.AbstractAdjoint | None = None,
        max_steps: int = 16384,
        stop_at_singularity: bool = True,
        stabilization: float = 1.0,
        progress_meter: diffrax.AbstractProgressMeter | None = None,
        linear_solver: str = "lu",
        scalarize: bool = False,
    ):
        if model not in MODELS:
            raise ValueError(f"model must be one of {MODELS}, got {model!r}")
        if formulation not in FORMULATIONS:
            raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
        if formulation == "hamiltonian" and model != "extended":
            raise ValueError("the hamiltonian formulation is available for the extended model only")
        check_linear_solver(linear_solver)
        for name, tol in (("rtol", rtol), ("atol", atol)):
            _check_positive_finite(name, tol)
        _check_positive_finite("dt0", dt0)
        _check_positive_finite("stabilization", stabilization, allow_zero=True)
        if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
            raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
        if stepsize_controller is not None and not isinstance(
            stepsize_controller, diffrax.AbstractAdaptiveStepSizeController
        ):
            if dt0 is None:
                raise ValueError("a stepsize_controller that is not adaptive needs dt0=")
        # Concrete times stay concrete under a caller's trace (jit, grad of a loss): there
        # a cast would stage them as tracers, and then neither these checks nor
        # `times_checked` (a cacheable solve) would apply.
        concrete = is_concrete(t0, t1, ts)
        with jax.ensure_compile_time_eval() if concrete else contextlib.nullcontext():
            self.t0 = as_float(t0)
            self.t1 = as_float(t1)
            self.ts = as_float(ts) if ts is not None else default_output_times(self.t0, self.t1, 101)
        check_times(self.t0, self.t1, self.ts)
        self.stabilization = as_float(stabilization)
        self.solver = diffrax.Tsit5() if solver is None else solver
        if stepsize_controller is None:
            # Tolerances as arrays, not Python floats: a float would be a static part of
            # every compiled solve, so that each tolerance compiled a program of its own.
            with jax.ensure_compile_time_eval():
                stepsize_controller = PredictiveController(rtol=as_float(rtol), atol=as_float(atol))
        self.stepsize_controller = stepsize_controller
        self.adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
        self.progress_meter = diffrax.NoProgressMeter() if progress_meter is None else progress_meter
        self.dt0 = dt0
        self.model = model
        self.formulation = formulation
        self.linear_solver = linear_solver
        if not isinstance(scalarize, (bool, np.bool_)):
            raise ValueError(f"scalarize must be True or False, got {scalarize!r}")
        if scalarize and linear_solver != "schur":
            raise ValueError(
                "scalarize=True needs linear_solver='schur' (an LU factorisation has no scalar form)"
            )
        self.scalarize = bool(scalarize)
        self.max_steps = int(max_steps)
        self.stop_at_singularity = bool(stop_at_singularity)
        self.times_checked = is_concrete(self.t0, self.t1, self.ts) and (dt0 is None or is_concrete(dt0))


@contextlib.contextmanager
def runtime_checks_off(off: bool):
    """Trace with equinox's run-time checks off (`EQX_ON_ERROR=off`) when `off`.

    `diffeqsolve` checks the sign of dt0 and the order and range of the output times
    again inside the compiled solve, by host callbacks, and an executable with host
    callbacks is never written to JAX's persistent compilation cache. Where the caller
    has made those checks on concrete values (`SimulationOptions.times_checked`, dt0
    positive by construction; `integrate_guler` by `check_times`), they are redundant,
    and leaving them out makes the solve cacheable. equinox reads the mode from a module
    global at trace time (its private `equinox._errors.EQX_ON_ERROR`); without it the
    checks stay.

    The checks are traced unjitted meanwhile (`branched_error_if_impl` for its jitted
    twin): the jitted one's trace cache does not key on the mode, so a check traced "off"
    here would be reused, with no check, by a later solve that needs it (and a check
    cached earlier would bring its host callbacks in here)."""
    import equinox._errors as errors

    names = ("EQX_ON_ERROR", "branched_error_if_impl_jit", "branched_error_if_impl")
    if not off or not all(hasattr(errors, name) for name in names):
        yield
        return
    saved = errors.EQX_ON_ERROR, errors.branched_error_if_impl_jit
    errors.EQX_ON_ERROR, errors.branched_error_if_impl_jit = "off", errors.branched_error_if_impl
    try:
        yield
    finally:
        errors.EQX_ON_ERROR, errors.branched_error_if_impl_jit = saved


def runtime_checks_mode() -> str:
    """equinox's run-time check mode as a trace sees it now ("raise" by default, "off"
    inside `runtime_checks_off(True)`). A jitted function whose trace holds such checks
    takes it as a static argument: JAX's trace cache does not see the mode, so a trace
    made with the checks off (inside an optimiser's step) would otherwise be reused,
    without them, by a later call that needs them, and the other way round."""
    import equinox._errors as errors

    return str(getattr(errors, "EQX_ON_ERROR", "raise"))


def checks_key(times_checked: bool) -> str:
    """The check mode a solve is traced in, as the static key of its jitted function: "off"
    where its times were checked on the host (it leaves diffrax's checks out, under
    `runtime_checks_off`), else `runtime_checks_mode()`."""
    return "off" if times_checked else runtime_checks_mode()
