"""`simulate`: integrate a system with diffrax and return a `Trajectory`."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx

from . import mechanics
from ._dynamics import (
    FORMULATIONS,
    MODELS,
    Dynamics,
    model_dimension,
    model_lagrangian,
    shape_indices,
    singularity_indicators,
)
from ._pool import ENDED_AT_EVENT, ENDED_AT_MAX_STEPS, ENDED_SUCCESSFULLY, end_code, initial_step
from ._trajectory import Trajectory, mask_after_stop
from .inputs import AbstractInput, AbstractTorque, PrescribedShape, signal_derivatives
from .mechanics._checks import is_concrete
from .mechanics._linalg import check_linear_solver
from .systems import (
    AbstractSystem,
    Snakeboard,
    SnakeboardParams,
    num_constraints,
    num_coordinates,
)

# Where |indicator| (see `singularity_indicators`) falls below these, a configuration
# counts as singular; integration stops there, just short of the singular set.
RANK_TOLERANCE = 1e-9
SINGULAR_TOLERANCE = 1e-9
# det K also vanishes (doubly) where the constraints lose rank, so its margin is met
# first near such points; a stop with |rank indicator| below this is a rank loss.
RANK_CLASSIFICATION = 1e-3
# Largest constraint residual |W q̇| accepted in a nonholonomic initial state.
INITIAL_RESIDUAL_TOLERANCE = 1e-9


def _as_system(system) -> AbstractSystem:
    if isinstance(system, SnakeboardParams):
        return Snakeboard(system)
    if not isinstance(system, AbstractSystem):
        raise ValueError(f"system must be an AbstractSystem or SnakeboardParams, got {type(system).__name__}")
    return system


def _vector(x, name: str, lengths: tuple[int, ...]):
    x = jnp.asarray(x, dtype=jnp.result_type(float))
    if x.ndim != 1 or x.shape[0] not in lengths:
        raise ValueError(
            f"{name} must be a vector of length {' or '.join(map(str, lengths))}, got shape {x.shape}"
        )
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} contains NaN or inf: {np.asarray(x)}")
    return x


def _pad(x, N):
    return x if x.shape[0] == N else jnp.concatenate([x, jnp.zeros(N - x.shape[0], x.dtype)])


def _check_times(t0, t1, ts):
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


def simulate(
    system,
    q0,
    qdot0=None,
    *,
    p0=None,
    t1,
    t0=0.0,
    ts=None,
    model: str = "extended",
    formulation: str = "lagrangian",
    inputs: AbstractInput | None = None,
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
    - `t1`, `t0`: time span [s]; `ts`: output times in [t0, t1] (default 101 evenly
      spaced).
    - `inputs`: `None`, a torque (`Torque`, `FeedbackTorque`) or a `PrescribedShape`
      (whose coordinates then start on the prescribed motion; the torques it needs are
      reported).
    - `solver`, `stepsize_controller`, `adjoint`, `dt0`, `max_steps`, `progress_meter`:
      passed to `diffrax.diffeqsolve`; defaults Tsit5 and a PID controller at
      `rtol` = `atol` = 1e-10, and for `dt0` the controller's initial-step selection
      (`_pool.initial_step`).
    - `stop_at_singularity`: stop, by a diffrax event located by bisection, where
      the constraints lose rank or the system matrix (2.27) becomes singular.
    - `linear_solver`: `"lu"` (default, `jnp.linalg.solve`) or `"schur"`: the
      saddle-point matrices [[M, C], [A, 0]] solved by the Schur complement in
      elementwise operations (`mechanics._linalg.schur_solve`), several times faster in
      a `vmap`/batch on CPU; it needs non-vanishing leading principal minors of the
      mass matrix M of L (true for a positive definite kinetic energy and for (2.25)).

    **Returns:** a `Trajectory`.

    **Raises:** `ValueError` for a state of the wrong length or with NaN/inf, t1 ≤ t0,
    output times outside [t0, t1] or not increasing, non-positive tolerances, an unknown
    model or formulation, an unsupported combination, an inconsistent nonholonomic
    initial velocity, or a singular initial configuration.
    """
    return _integrate(**_problem(**locals()))


def _problem(
    system,
    q0,
    qdot0=None,
    *,
    p0=None,
    t1,
    t0=0.0,
    ts=None,
    model: str = "extended",
    formulation: str = "lagrangian",
    inputs: AbstractInput | None = None,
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
) -> dict:
    """The checked arguments of `_integrate` for `simulate`'s arguments (raises as
    `simulate` documents)."""
    system = _as_system(system)
    if model not in MODELS:
        raise ValueError(f"model must be one of {MODELS}, got {model!r}")
    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    if formulation == "hamiltonian" and model != "extended":
        raise ValueError("the hamiltonian formulation is available for the extended model only")
    if formulation == "hamiltonian" and isinstance(inputs, PrescribedShape):
        raise ValueError("prescribed shape inputs need formulation='lagrangian'")
    check_linear_solver(linear_solver)
    if inputs is not None and not isinstance(inputs, AbstractInput):
        raise ValueError(f"inputs must be a Torque, FeedbackTorque or PrescribedShape, got {inputs!r}")
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if is_concrete(tol) and not (np.isfinite(float(tol)) and float(tol) > 0):
            raise ValueError(f"{name} must be positive and finite, got {tol}")
    if qdot0 is None and p0 is None:
        raise ValueError("give the initial velocities qdot0 or the initial momenta p0")
    if qdot0 is not None and p0 is not None:
        raise ValueError("give qdot0 or p0, not both")

    n, k = num_coordinates(system), num_constraints(system)
    N = model_dimension(system, model)
    lengths = (N, n) if model == "extended" else (N,)
    q0 = _pad(_vector(q0, "q0", lengths), N)
    if p0 is not None:
        p0 = _vector(p0, "p0", (N,))
    else:
        qdot0 = _pad(_vector(qdot0, "qdot0", lengths), N)

    t0 = jnp.asarray(t0, dtype=q0.dtype)
    t1 = jnp.asarray(t1, dtype=q0.dtype)
    ts = jnp.linspace(t0, t1, 101) if ts is None else jnp.asarray(ts, dtype=q0.dtype)
    _check_times(t0, t1, ts)

    m = len(system.inputs)
    if isinstance(inputs, PrescribedShape):
        s = jax.eval_shape(inputs.signal, t0)
        if s.shape != (m,):
            raise ValueError(f"the prescribed shape must have {m} components {system.inputs}, got {s.shape}")
    elif isinstance(inputs, AbstractTorque):
        u = jax.eval_shape(inputs, t0, q0[:n], jnp.zeros(n, q0.dtype))
        if u.shape != (m,):
            raise ValueError(f"the torque must have {m} components {system.inputs}, got {u.shape}")

    q0, qdot0, y0, signs, lu_indicators, residual = _initial_state(
        system, model, formulation, linear_solver, inputs, q0, qdot0, p0, t0
    )
    if is_concrete(y0, lu_indicators, residual):
        rank, matrix = (abs(float(v)) for v in lu_indicators)
        if rank < RANK_TOLERANCE:
            raise ValueError(
                "the initial configuration is singular: the constraint one-forms lose rank there"
            )
        if matrix < SINGULAR_TOLERANCE:
            raise ValueError(
                "the initial configuration is singular: the system matrix (2.27) is singular there"
            )
        if not np.all(np.isfinite(np.asarray(y0))):
            raise ValueError("the initial state is not finite (singular Legendre map for p0?)")
        if model == "nonholonomic" and k:
            if float(residual) > INITIAL_RESIDUAL_TOLERANCE * (1.0 + float(jnp.max(jnp.abs(qdot0)))):
                raise ValueError(
                    f"qdot0 violates the constraints (|W q̇| = {float(residual):.3g}); use "
                    "jaxsnake.project_velocities to make it consistent"
                )

    solver = diffrax.Tsit5() if solver is None else solver
    if stepsize_controller is None:
        stepsize_controller = diffrax.PIDController(rtol=rtol, atol=atol)
    adjoint = diffrax.RecursiveCheckpointAdjoint() if adjoint is None else adjoint
    progress_meter = diffrax.NoProgressMeter() if progress_meter is None else progress_meter
    problem = dict(
        dynamics=Dynamics(model, formulation, linear_solver),
        system=system,
        inputs=inputs,
        y0=y0,
        t0=t0,
        t1=t1,
        ts=ts,
        stabilization=jnp.asarray(stabilization, dtype=q0.dtype),
        signs=signs,
        solver=solver,
        controller=stepsize_controller,
        adjoint=adjoint,
        dt0=dt0,
        max_steps=max_steps,
        stop_at_singularity=stop_at_singularity,
        progress_meter=progress_meter,
    )
    return problem


@eqx.filter_jit
def _initial_state(system, model, formulation, linear_solver, inputs, q0, qdot0, p0, t0):
    """The initial state and its diagnostics, compiled (eager autodiff of L takes tens of
    milliseconds per call): velocities from `p0` if given, the shape coordinates put on a
    prescribed motion, y0 of the formulation, the signs of the singularity indicators, the
    LU indicators for the singularity checks and the constraint residual |W q̇|."""
    n = num_coordinates(system)
    L = model_lagrangian(system, model)
    if p0 is not None:
        qdot0 = mechanics.velocities(L, q0, p0, check=False)
    if isinstance(inputs, PrescribedShape):
        s, sdot, _ = signal_derivatives(inputs.signal, t0)
        idx = shape_indices(system)
        q0 = q0.at[idx].set(s)
        qdot0 = qdot0.at[idx].set(sdot)
    if formulation == "hamiltonian":
        y0 = jnp.concatenate([q0, mechanics.momenta(L, q0, qdot0)])
    else:
        y0 = jnp.concatenate([q0, qdot0])
    signs = jnp.sign(jnp.stack(singularity_indicators(system, q0, linear_solver)))
    lu_indicators = jnp.stack(singularity_indicators(system, q0))
    W = system.constraint_forms(q0[:n])
    residual = jnp.max(jnp.abs(W @ qdot0[:n])) if W.shape[0] else jnp.zeros((), q0.dtype)
    return q0, qdot0, y0, signs, lu_indicators, residual


def _singularity_margins(system, y, N: int, signs, linear_solver: str = "lu"):
    """How far the state is from each singular set: sign(indicator at t0) · indicator −
    tol, which crosses zero before the indicator does, however large the step."""
    rank, matrix = singularity_indicators(system, y[:N], linear_solver)
    return signs[0] * rank - RANK_TOLERANCE, signs[1] * matrix - SINGULAR_TOLERANCE


def singularity_condition(system, y, N: int, signs, linear_solver: str = "lu"):
    """The event condition: the nearer of the two margins (one scalar, so bisection can
    locate the crossing)."""
    return jnp.minimum(*_singularity_margins(system, y, N, signs, linear_solver))


# flip=True: the margin always decreases through its root. (The default "detect" checks
# the bracket, which under vmap fails for the elements without an event.)
SINGULARITY_ROOT_FINDER = optx.Bisection(rtol=1e-12, atol=1e-12, flip=True)


def _singularity_event(N: int, signs, linear_solver: str = "lu"):
    def condition(t, y, args, **kwargs):
        return singularity_condition(args[0], y, N, signs, linear_solver)

    return diffrax.Event(condition, root_finder=SINGULARITY_ROOT_FINDER)


def _status(code, rank_margin, matrix_margin):
    status = jnp.where(code == ENDED_SUCCESSFULLY, 0, 4)
    near_rank_loss = (rank_margin <= matrix_margin) | (rank_margin < RANK_CLASSIFICATION)
    event = jnp.where(near_rank_loss, 2, 1)
    status = jnp.where(code == ENDED_AT_EVENT, event, status)
    status = jnp.where(code == ENDED_AT_MAX_STEPS, 3, status)
    return status.astype(jnp.int32)


@eqx.filter_jit
def _integrate(
    dynamics,
    system,
    inputs,
    y0,
    t0,
    t1,
    ts,
    stabilization,
    signs,
    solver,
    controller,
    adjoint,
    dt0,
    max_steps,
    stop_at_singularity,
    progress_meter,
):
    N = model_dimension(system, dynamics.model)
    args = (system, inputs, stabilization)
    event = _singularity_event(N, signs, dynamics.linear_solver) if stop_at_singularity else None
    dt0 = initial_step(dynamics, solver, controller, t0, t1, y0, args, dt0)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(dynamics),
        solver,
        t0,
        t1,
        dt0,
        y0,
        args=args,
        saveat=diffrax.SaveAt(ts=ts, t1=True),
        stepsize_controller=controller,
        adjoint=adjoint,
        event=event,
        max_steps=max_steps,
        throw=False,
        progress_meter=progress_meter,
    )
    return _assemble(
        dynamics, system, inputs, y0, ts, stabilization, signs, sol.ts, sol.ys, end_code(sol.result),
        sol.stats["num_accepted_steps"],
    )  # fmt: skip


def _assemble(dynamics, system, inputs, y0, ts, stabilization, signs, saved_ts, saved_ys, code, num_steps):
    """The `Trajectory` of one integration from what it saved: `saved_ts` (T + 1,) and
    `saved_ys` (T + 1, D) in diffrax's layout for `SaveAt(ts=ts, t1=True)`, the end
    `code` and the number of accepted steps."""
    N = model_dimension(system, dynamics.model)

    # diffrax packs the saves: the ts reached first, then the t1 (or event) save, then
    # inf. The last finite entry is the final state.
    last = jnp.sum(jnp.isfinite(saved_ts)) - 1
    t_stop = saved_ts[last]
    y_final = saved_ys[last]
    valid = jnp.arange(ts.shape[0]) < last
    status = _status(code, *_singularity_margins(system, y_final, N, signs, dynamics.linear_solver))
    ys = jnp.where(valid[:, None], saved_ys[:-1], y0)
    L = model_lagrangian(system, dynamics.model)
    n = num_coordinates(system)

    def observe(t, y):
        Q, second = dynamics.split(system, y)
        if dynamics.formulation == "hamiltonian":
            P = second
            Qdot = mechanics.velocities(L, Q, P, check=False, solve=dynamics.matrix_solve(system))
        else:
            Qdot = second
            P = mechanics.momenta(L, Q, Qdot)
        mult = None
        torques = None
        if dynamics.model == "nonholonomic" or isinstance(inputs, PrescribedShape):
            _, mu = dynamics.solve(t, Q, Qdot, system, inputs, stabilization)
            k = mu.shape[0] - (len(system.inputs) if isinstance(inputs, PrescribedShape) else 0)
            mult = mu[:k] if dynamics.model == "nonholonomic" else None
            torques = mu[k:] if isinstance(inputs, PrescribedShape) else None
        if isinstance(inputs, AbstractTorque):
            torques = inputs(t, Q[:n], Qdot[:n])
        return Q, Qdot, P, mult, torques

    Q, Qdot, P, mult, torques = jax.vmap(observe)(ts, ys)
    Qf, Qdotf, Pf, _, _ = observe(t_stop, y_final)
    mask = lambda x: None if x is None else mask_after_stop(x, valid)  # noqa: E731
    return Trajectory(
        ts=ts,
        q=mask(Q),
        qdot=mask(Qdot),
        p=mask(P),
        multipliers=mask(mult),
        torques=mask(torques),
        status=status,
        t_stop=t_stop,
        valid=valid,
        q_final=Qf,
        qdot_final=Qdotf,
        p_final=Pf,
        num_steps=num_steps,
        system=system,
        inputs=inputs,
        model=dynamics.model,
        formulation=dynamics.formulation,
    )


def project_velocities(system, q, qdot):
    """The velocity on the constraint distribution nearest to `qdot` in the kinetic-energy
    metric: q̇ − M⁻¹Wᵀ(W M⁻¹ Wᵀ)⁻¹ W q̇ (the velocity just after an ideal impulsive
    engagement of the constraints). Needs a positive definite M."""
    system = _as_system(system)
    n = num_coordinates(system)
    q = jnp.asarray(q, dtype=jnp.result_type(float))[:n]
    qdot = jnp.asarray(qdot, dtype=q.dtype)[:n]
    M = mechanics.mass_matrix(system.lagrangian, q, jnp.zeros_like(q))
    W = system.constraint_forms(q)
    MinvWt = jnp.linalg.solve(M, W.T)
    return qdot - MinvWt @ jnp.linalg.solve(W @ MinvWt, W @ qdot)
