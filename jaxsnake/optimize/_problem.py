"""`GaitProblem`: the fixed part of a gait optimisation — board, model, start, horizon."""

import warnings

import diffrax
import equinox as eqx
from jaxtyping import Array, Float

from ..inputs import AbstractSignal, PrescribedShape, Torque
from ..mechanics import as_float, check_linear_solver, is_concrete
from ..simulation import (
    LoopedRungeKutta,
    Trajectory,
    check_times,
    default_output_times,
    runtime_checks_off,
    simulate,
)
from ..systems import AbstractSystem, as_system

CONTROL_KINDS = ("shape", "torque")
MODES = ("reverse", "forward")


class GaitProblem(eqx.Module):
    """Simulates a gait: `problem.simulate(gait) -> Trajectory`.

    **Fields:**
    - `system`: an `AbstractSystem` (or its parameters, e.g. a `SnakeboardParams`);
      its parameter leaves are differentiable;
    - `q0`, `qdot0` (N,) or (n,): initial state (for a prescribed shape the shape
      coordinates are overwritten by the gait at t0);
    - `t1` [s], `ts` (T,): horizon and output times (default 65 evenly spaced);
    - `model`: "nonholonomic" (Lagrange–d'Alembert (1.47)) or "extended" (L₁ (2.8));
    - `control`: "shape" (the gait is a `PrescribedShape` of the actuated coordinates,
      ψ, φ for the snakeboard) or "torque" (the gait is read as torques on them [N·m],
      `Torque`); `inputs=` is its deprecated former name;
    - `rtol`, `atol`, `max_steps`: integration settings (`max_steps` bounds the
      checkpointed adjoint's memory);
    - `solver`: a diffrax solver, default `jaxsnake.LoopedRungeKutta(diffrax.Tsit5())`:
      Tsit5's tableau, steps, error estimate and dense output (the same solution as
      `diffrax.Tsit5()` to round-off) with its stages in a loop of fixed trip count, whose
      backward pass keeps the stages' residuals where diffrax's checkpointed stage loop
      replays them. `jaxsnake.UnrolledRungeKutta()` (the stages unrolled) makes the
      gradient cheaper still for a compile 1.7× as long;
    - `mode`: "reverse" (`diffrax.RecursiveCheckpointAdjoint`, for `jax.grad`) or
      "forward" (`diffrax.ForwardMode`, for `jax.jvp` / `jax.jacfwd`, cheaper for few
      parameters);
    - `linear_solver`: the saddle-point solve of each right-hand side, as for `simulate`:
      "pivoted" (the default: LU with partial pivoting in elementwise operations,
      `mechanics.pivoted_solve`, LAPACK's pivots, any nonsingular matrix), "lu" (LAPACK,
      `simulate`'s default) or "schur" (the Schur complement; needs non-vanishing leading
      principal minors of the mass matrix, true for every positive definite kinetic
      energy). "pivoted" and "schur" leave no LAPACK call in the integration loop, which
      XLA:CPU then compiles into one kernel (`jaxsnake.loop_kernels()`), and in reverse
      mode they differentiate the saddle-point solve by its adjoint
      (`mechanics.lagrange_dalembert(reverse_rule=True)`; "pivoted" transposes its own
      factors), not by autodiff of the arithmetic. The values agree with "lu" to
      round-off. With these defaults the drive task's reverse-mode gradient cost
      2.6–2.9× its forward run (2026-12-24, `bench_optimize.py --gradients-only`, three
      runs), against 3.3–3.6× with "lu", whose forward run is 2.8× as long. What
      "pivoted" costs is compile time: a first gradient call of 14.6–20.1 s against
      12.5–14.1 s with "lu" (2026-12-25, fresh processes without the compilation cache,
      three alternating pairs; what runs once, outside the loop, solves by LAPACK for
      both). Pass "lu" for a few gradients in a fresh process. README, "`GaitProblem`'s
      default saddle-point solve" and "What runs once solves by LAPACK".

    **Raises:** `ValueError` for an unknown model, control kind, mode or linear solver, and for t1 ≤ 0 or
    output times outside [0, t1] or not strictly increasing.
    """

    system: AbstractSystem
    q0: Float[Array, " N"]
    qdot0: Float[Array, " N"]
    t1: Float[Array, ""]
    ts: Float[Array, " T"]
    model: str = eqx.field(static=True)
    control: str = eqx.field(static=True)
    rtol: float = eqx.field(static=True)
    atol: float = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    mode: str = eqx.field(static=True)
    solver: diffrax.AbstractSolver = eqx.field(static=True)
    linear_solver: str = eqx.field(static=True)
    times_checked: bool = eqx.field(static=True, init=False)

    def __init__(
        self,
        system,
        q0,
        qdot0,
        *,
        t1,
        ts=None,
        model: str = "nonholonomic",
        control: str = "shape",
        inputs: str | None = None,
        rtol: float = 1e-8,
        atol: float = 1e-8,
        max_steps: int = 4096,
        mode: str = "reverse",
        solver: diffrax.AbstractSolver | None = None,
        linear_solver: str = "pivoted",
    ):
        if model not in ("extended", "nonholonomic"):
            raise ValueError(f"model must be 'extended' or 'nonholonomic', got {model!r}")
        if inputs is not None:
            warnings.warn("GaitProblem(inputs=) is deprecated; use control=", DeprecationWarning, 2)
            control = inputs
        if control not in CONTROL_KINDS:
            raise ValueError(f"control (formerly inputs=) must be one of {CONTROL_KINDS}, got {control!r}")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if model == "extended" and control == "shape":
            raise ValueError(
                "a prescribed shape needs model='nonholonomic' (the extended model takes torques)"
            )
        self.system = as_system(system)
        self.q0 = as_float(q0)
        self.qdot0 = as_float(qdot0)
        self.t1 = as_float(t1)
        self.ts = as_float(ts) if ts is not None else default_output_times(0.0, self.t1, 65)
        check_times(0.0, self.t1, self.ts)
        # Checked here on concrete values: the optimisers' compiled steps then leave
        # diffrax's callback checks out, and can be cached (see `optimize_gait`).
        self.times_checked = is_concrete(self.t1, self.ts)
        self.model = model
        self.control = control
        self.rtol = float(rtol)
        self.atol = float(atol)
        self.max_steps = int(max_steps)
        self.mode = mode
        self.solver = LoopedRungeKutta(diffrax.Tsit5()) if solver is None else solver
        self.linear_solver = check_linear_solver(linear_solver)

    @property
    def inputs(self) -> str:
        """Deprecated name of `control`."""
        return self.control

    def control_of(self, gait: AbstractSignal):
        """The control object of a simulation driven by a gait signal."""
        return PrescribedShape(gait) if self.control == "shape" else Torque(gait)

    def simulate(self, gait: AbstractSignal, **overrides) -> Trajectory:
        """The trajectory driven by `gait`; `overrides` (e.g. `system=`, `q0=`) replace fields.

        The times were checked when the problem was built: a caller's `jit` that takes the
        problem as an argument compiles a solve without diffrax's host-callback checks, which
        JAX's persistent cache can keep (`compiled_step_checks_off`).

        **Example:** the rolling disk (m = R = 1, I = ½) pushed from rest by a roll torque
        τ rolls along x with (I + mR²)θ̈ = τ, so x(1) = τ/3 and dx(1)/dτ = 1/3; forward
        mode gives both:

        ```pycon
        >>> import jax, jax.numpy as jnp, jaxsnake as js
        >>> problem = js.GaitProblem(js.RollingDisk(), jnp.zeros(4), jnp.zeros(4), t1=1.0,
        ...                          ts=jnp.array([0.0, 1.0]), control="torque", mode="forward")
        >>> def x_final(tau):  # torques (u_φ, u_θ) on the actuated (φ, θ)
        ...     return problem.simulate(js.ConstantSignal(jnp.array([0.0, tau]))).q[-1, 0]
        >>> [round(float(v), 6) for v in jax.jvp(x_final, (0.3,), (1.0,))]
        [0.1, 0.333333]

        ```
        """
        system = overrides.pop("system", self.system)
        q0 = overrides.pop("q0", self.q0)
        qdot0 = overrides.pop("qdot0", self.qdot0)
        if overrides:
            raise ValueError(f"unknown overrides {sorted(overrides)}; use system, q0 or qdot0")
        # Reverse mode stores every step (memory ~ max_steps states, no recomputation):
        # measured 1.5-2x cheaper than diffrax's default binomial checkpointing here.
        adjoint = (
            diffrax.ForwardMode()
            if self.mode == "forward"
            else diffrax.RecursiveCheckpointAdjoint(checkpoints=self.max_steps)
        )
        # The times were checked when the problem was built. Under a caller's jit that
        # takes the problem as an argument they are traced, and diffrax would check them
        # again by host callbacks, which keep the caller's program out of JAX's cache.
        with compiled_step_checks_off(self):
            return simulate(
                system,
                q0,
                qdot0,
                t1=self.t1,
                ts=self.ts,
                model=self.model,
                control=self.control_of(gait),
                rtol=self.rtol,
                atol=self.atol,
                max_steps=self.max_steps,
                solver=self.solver,
                adjoint=adjoint,
                linear_solver=self.linear_solver,
            )


def checked_times(problem: GaitProblem | None) -> bool:
    """Whether `problem`'s times were checked on the host when it was built: then its
    compiled steps and solves leave diffrax's host-callback checks out, and their
    programs can be kept across processes (`jaxsnake._programs`)."""
    return problem is not None and problem.times_checked


def compiled_step_checks_off(problem: GaitProblem | None):
    """The context an optimiser traces and lowers its compiled step in, and
    `GaitProblem.simulate` traces its solve in: equinox's run-time checks off
    (`simulation.runtime_checks_off`) where the problem's times were checked on the host
    (`times_checked`, when it was built), else unchanged. With the checks in, the step
    holds host callbacks and JAX never caches it, so every process compiled each
    optimisation again.

    The event time's derivative holds no check (`simulation._events.with_stop_time_derivative`,
    no lineax solve since 2026-12-24): where a trajectory meets the singular set
    tangentially it divides by zero, the gradient is not finite, and the optimisers stop
    on it as on any non-finite gradient."""
    return runtime_checks_off(checked_times(problem))
