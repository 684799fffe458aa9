"""`simulate`: one trajectory of a `SimulationProblem`, integrated by `diffeqsolve`."""

import inspect

import diffrax
import equinox as eqx

from .. import mechanics
from .._programs import cached_program
from ..inputs import AbstractInput
from ._events import end_code, singularity_event, with_stop_time_derivative
from ._options import SimulationOptions, checks_key, runtime_checks_off
from ._problem import (
    SimulationProblem,
    check_initial_state,
    checked_arguments,
    control_argument,
    initial_state,
    problem_from,
)
from ._solvers import initial_solver_state, initial_step
from ._trajectory import STATUS_NAMES, Trajectory, assemble_trajectory
from ._unit_time import LoopTime


def simulate(
    system,
    q0,
    qdot0=None,
    *,
    p0=None,
    control: AbstractInput | None = None,
    inputs: AbstractInput | None = None,
    **options,
) -> Trajectory:
    """Integrate a mechanical system with diffrax.

    **Models** (`model`):
    - `"extended"`: the thesis's L₁ = L + λ̇·W(q)q̇ (2.7)–(2.8) with λ as coordinates; the
      state has N = n + k coordinates (2.9). `formulation="lagrangian"` integrates
      (q, q̇) with q̈ from the Euler–Lagrange equations (2.10) of L₁ by autodiff;
      `formulation="hamiltonian"` integrates (q, p) by Hamilton's equations (2.29) with
      H = ½ pᵀa⁻¹p (2.28).
    - `"nonholonomic"`: Lagrange–d'Alembert (1.47), M q̈ = f + Wᵀλ + F with
      W q̈ + Ẇ q̇ = −α W q̇ (α = `stabilization`, Baumgarte), state (q, q̇), N = n.

    **Arguments:**
    - `system`: an `AbstractSystem` (or `SnakeboardParams`, meaning `Snakeboard(params)`).
    - `q0`, `qdot0`: initial coordinates and velocities, shape (N,) (for "extended" also
      (n,), the λ's and λ̇'s then start at 0). Or `p0` (N,) instead of `qdot0`.
    - `control`: `None`, a torque (`Torque`, `FeedbackTorque`) or a `PrescribedShape`
      (whose coordinates then start on the prescribed motion; the torques it needs are
      reported). `inputs=` is its deprecated former name.
    - `**options`: the keyword arguments of `SimulationOptions` — `t1` (required), `t0`,
      `ts`, `model`, `formulation`, `solver`, `stepsize_controller`, `rtol`, `atol`,
      `dt0`, `adjoint`, `max_steps`, `stop_at_singularity`, `stabilization`,
      `progress_meter`, `linear_solver` — documented there.

    **Returns:** a `Trajectory`.

    **Raises:** `ValueError` for a state of the wrong length or with NaN/inf, an
    unsupported combination, an inconsistent nonholonomic initial velocity, a singular
    initial configuration, and every bad option `SimulationOptions` names.

    **Example:** a Chaplygin sleigh (m = 1 kg, I = 0.2 kg·m², a = 0.5 m) set turning at
    θ̇ = 1 rad/s about its knife edge (ẏ = a θ̇, the edge at rest). Its energy
    E = ½(m(ẋ² + ẏ²) + Iθ̇²) = 0.225 J is conserved:

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> traj = js.simulate(js.ChaplyginSleigh(), jnp.zeros(3), jnp.array([0.0, 0.5, 1.0]),
    ...                    t1=1.0, ts=jnp.array([0.0, 1.0]), model="nonholonomic")
    >>> traj.status_name, traj.energy().round(9).tolist()
    ('success', [0.225, 0.225])

    ```
    """
    control = control_argument(control, inputs)
    options = SimulationOptions(**options)
    system, q0, qdot0, p0 = checked_arguments(system, q0, qdot0, p0, control, options)
    args = (system, control, q0, qdot0, p0, options, checks_key(options.times_checked))
    locate = not defers_the_stop(options, system, control, q0, qdot0, p0)
    trajectory, state = cached_solve_initial_value_problem(*args, locate)
    check_initial_state(state, options)
    if not locate and (not mechanics.is_concrete(trajectory) or int(trajectory.status) in STOPPED_AT_EVENT):
        # it met a singular set: the same steps again, with the stop located (also where
        # the status is not concrete after all, inside a caller's trace)
        trajectory, _ = cached_solve_initial_value_problem(*args, True)
    return trajectory


# The `Trajectory.status` codes of a run that the singularity event ended.
STOPPED_AT_EVENT = (STATUS_NAMES.index("singular_mass_matrix"), STATUS_NAMES.index("constraint_rank_loss"))


def defers_the_stop(options: SimulationOptions, *arguments) -> bool:
    """Whether `simulate` integrates first without locating the singularity event's stop
    (`singularity_event(locate=False)`): where every argument is concrete (the status can
    be read on the host before returning), the event is on, and no progress meter would
    show the run twice. A run that does not stop is then the whole answer; one that stops
    is integrated again with the stop located (the program of `locate=True`, the same
    steps). Either way the event checks the same condition after every step. `arguments`:
    the system, control and initial state of the run."""
    return (
        options.stop_at_singularity
        and isinstance(options.progress_meter, diffrax.NoProgressMeter)
        and mechanics.is_concrete(options, *arguments)
    )


@eqx.filter_jit
def solve_initial_value_problem(
    system, control, q0, qdot0, p0, options: SimulationOptions, checks: str, locate: bool = True
):
    """(`Trajectory`, `InitialState`): the initial state of `simulate`'s arguments and the
    integration from it, in one compiled program (one compilation and one cache entry on a
    first call, not two). The caller checks the initial state's diagnostics afterwards
    (`check_initial_state`); where they fail, the trajectory is discarded unread. `checks`
    is `checks_key(options.times_checked)` (a static key: see `runtime_checks_mode`);
    `locate=False` leaves the singularity event's root find out (`singularity_event`)."""
    state = initial_state(system, control, q0, qdot0, p0, options)
    return _integrate(problem_from(system, control, state, options), checks, locate), state


# With its times checked on the host the solve has no host callbacks: its program can be
# kept across processes (`_programs`), so that a warm first call skips the trace.
cached_solve_initial_value_problem = cached_program(
    solve_initial_value_problem,
    when=lambda *args: args[5].times_checked,  # the options
)


def integrate(problem: SimulationProblem) -> Trajectory:
    """The `Trajectory` of a checked problem, by `diffrax.diffeqsolve` with
    `SaveAt(ts=ts, t1=True)` and the singularity event (compiled once per problem
    structure and check mode, `runtime_checks_mode`)."""
    return _integrate(problem, checks_key(problem.options.times_checked))


@eqx.filter_jit
def _integrate(problem: SimulationProblem, checks: str, locate: bool = True) -> Trajectory:
    del checks  # only a key of the trace cache
    o = problem.options
    dynamics = problem.dynamics
    args = (problem.system, problem.control, o.stabilization)
    event = (
        singularity_event(problem.dimension, problem.signs, o.linear_solver, o.scalarize, locate)
        if o.stop_at_singularity
        else None
    )
    # The initial step and the solver's first state (FSAL: f(t0, y0)) are evaluated once,
    # outside the loop: by LAPACK (`Dynamics.solved_by_lapack`), the same to round-off.
    once = dynamics.solved_by_lapack()
    dt0 = initial_step(once, o.solver, o.stepsize_controller, o.t0, o.t1, problem.y0, args, o.dt0)
    # In unit time the loop's t1 is a constant (`LoopTime`).
    time = LoopTime.of(o.t0, o.t1, o.stepsize_controller)
    field, step = time.vector_field(dynamics), time.step(dt0)
    solver_state = None
    if once is not dynamics:
        solver_state = initial_solver_state(
            time.vector_field(once), o.solver, o.adjoint, *time.bounds, problem.y0, args, step
        )
    with runtime_checks_off(o.times_checked):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(field),
            o.solver,
            *time.bounds,
            step,
            problem.y0,
            args=args,
            saveat=diffrax.SaveAt(ts=time.unit(o.ts), t1=True),
            stepsize_controller=time.controller(o.stepsize_controller),
            adjoint=o.adjoint,
            event=event,
            max_steps=o.max_steps,
            solver_state=solver_state,
            throw=False,
            progress_meter=o.progress_meter,
        )
    code = end_code(sol.result)
    ts, ys = time.saved_times(sol.ts), sol.ys
    if event is not None:
        ts, ys = with_stop_time_derivative(dynamics, args, ts, ys, code, problem.dimension, problem.signs)
    return assemble_trajectory(problem, ts, ys, code, sol.stats["num_accepted_steps"])


def with_options_signature(fn):
    """Show `SimulationOptions`' keywords in `fn`'s signature (for `help` and notebooks),
    in place of its `**options`; the keywords are defined once, there."""
    sig = inspect.signature(fn)
    own = [p for p in sig.parameters.values() if p.kind is not inspect.Parameter.VAR_KEYWORD]
    extra = [
        p for name, p in inspect.signature(SimulationOptions.__init__).parameters.items() if name != "self"
    ]
    fn.__signature__ = sig.replace(parameters=own + extra)
    return fn


with_options_signature(simulate)
