"""The two reference gait-optimisation tasks, "drive" and "park", on the gait-study board.

Both use the nonholonomic snakeboard `SnakeboardParams.gait_study()` (m = 1, r = 1,
J₀ = 0.3, J₁ = 0.05, J = 0.6) with a prescribed shape, starting at rest at the origin
with heading 0, over T = 4π.

- **drive**: ψ = a_ψ sin t, φ = a_φ sin(t + δ); maximise x(T) subject to |a_ψ| ≤ 1.5,
  |a_φ| ≤ 1.0 (`ProjectedLBFGS`, the bound-aware quasi-Newton method; Adam with
  projection onto the box on request).
- **park**: Fourier gait, K = 3 harmonics, ω = 0.5; reach (x, y, θ) = (0, 0.25, 0) at T
  with the least ∫(ψ̇² + φ̇²) dt (method of multipliers around `ProjectedLBFGS`).
"""

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, Float

from ..inputs import FourierGait, SinusoidalGait
from ..systems import SnakeboardParams, drive_gait
from ._bounds import Box
from ._objectives import Displacement, ShapeEffort, TargetPose
from ._optimize import OptimizationResult, optimize_gait, optimize_gait_constrained
from ._problem import GaitProblem
from ._quasi_newton import ProjectedLBFGS

HORIZON = 4 * np.pi
DRIVE_BOUNDS = ((-1.5, -1.0), (1.5, 1.0))
PARK_TARGET = (0.0, 0.25, 0.0)
PARK_TOLERANCE = 1e-3
PARK_OMEGA = 0.5
PARK_HARMONICS = 3
# Initial penalty μ of the method of multipliers: large enough that the effort cannot
# shrink the gait to the trivial stationary point s = 0 (where the pose cannot be moved:
# there ½μ|c|² = ½μ·0.25² = 31 for μ = 1e3, against an effort of about 6 at the
# optimum), small enough that the inner problems (condition ~μ) stay well conditioned
# (1e4 left the inner runs at their iteration limit).
PARK_PENALTY = 1e3


@functools.cache
def adam(learning_rate: float):
    """`optax.adam`, one object per learning rate (so the jit-compiled step is reused)."""
    return optax.adam(learning_rate)


@functools.cache
def lbfgs():
    """`optax.lbfgs()`, one object (so the jit-compiled step is reused)."""
    return optax.lbfgs()


def task_problem(
    num_outputs: int = 65, rtol: float = 1e-8, params: SnakeboardParams | None = None
) -> GaitProblem:
    """The board of both tasks at rest at the origin, heading 0, t ∈ [0, 4π], prescribed shape."""
    params = SnakeboardParams.gait_study() if params is None else params
    ts = jnp.linspace(0.0, HORIZON, num_outputs)
    return GaitProblem(params, jnp.zeros(5), jnp.zeros(5), t1=HORIZON, ts=ts, rtol=rtol, atol=rtol)


# --- drive ---


def drive_task_gait(a_psi, a_phi, delta) -> SinusoidalGait:
    """The drive task's gait of parameters (a_ψ, a_φ, δ): the snakeboard's `drive_gait`
    at ω = 1, ψ = a_ψ sin t, φ = a_φ sin(t + δ)."""
    return drive_gait(a_psi, a_phi, omega=1.0, phase=delta)


def drive_initial_gait() -> SinusoidalGait:
    """The start of the drive search: the `jaxsnake.drive_gait()` preset (a_ψ = 1,
    a_φ = 0.5, δ = π/2), which drives the board backwards (x(4π) ≈ −0.44)."""
    return drive_task_gait(1.0, 0.5, np.pi / 2)


def drive_trainable() -> SinusoidalGait:
    """Only a_ψ, a_φ and δ are free (ω = 1 and the ψ phase 0 are fixed)."""
    return SinusoidalGait([1.0, 1.0], [0.0, 0.0], [0.0, 1.0])


def drive_bounds(method: str = "project") -> Box:
    """The drive task's box |a_ψ| ≤ 1.5, |a_φ| ≤ 1 around the initial gait (`Box.around`),
    enforced by projection (`method="project"`) or a tanh reparametrisation ("tanh")."""
    return Box.around(drive_initial_gait(), {"amplitude": DRIVE_BOUNDS}, method=method)


def drive_objective():
    """−x(T): minimised, it maximises the distance driven along +x."""
    return -Displacement((1.0, 0.0))


def drive_starts(n: int, seed: int = 0, first=None) -> list[SinusoidalGait]:
    """`n` starts for the drive task: `first` (default the shipped initial gait), then
    a_ψ, a_φ uniform in the box and δ uniform in [−π, π) (seeded)."""
    if n < 1:
        raise ValueError(f"the number of starts must be at least 1, got {n}")
    rng = np.random.default_rng(seed)
    (lo_psi, lo_phi), (hi_psi, hi_phi) = DRIVE_BOUNDS
    starts = [drive_initial_gait() if first is None else first]
    for _ in range(n - 1):
        starts.append(
            drive_task_gait(
                rng.uniform(lo_psi, hi_psi), rng.uniform(lo_phi, hi_phi), rng.uniform(-np.pi, np.pi)
            )
        )
    return starts


def solve_drive(
    problem: GaitProblem | None = None,
    *,
    max_iters: int = 150,
    learning_rate: float = 0.05,
    optimizer: str = "projected_lbfgs",
    gtol: float = 1e-6,
    gait=None,
    progress: bool = True,
) -> OptimizationResult:
    """The drive task by `ProjectedLBFGS` (the default; stops on the projected-gradient
    norm `gtol`) or, with `optimizer="adam"`, Adam with projection onto the amplitude box."""
    problem = task_problem() if problem is None else problem
    if optimizer not in ("projected_lbfgs", "adam"):
        raise ValueError(f"optimizer must be 'projected_lbfgs' or 'adam', got {optimizer!r}")
    return optimize_gait(
        problem,
        drive_objective(),
        drive_initial_gait() if gait is None else gait,
        adam(learning_rate) if optimizer == "adam" else ProjectedLBFGS(),
        bounds=drive_bounds("project"),
        trainable=drive_trainable(),
        max_iters=max_iters,
        gtol=gtol if optimizer != "adam" else None,
        progress=progress,
        desc="drive",
    )


class GridSearch(eqx.Module):
    """Result of `drive_grid_search`: `best` (a_ψ, a_φ, δ), its `value` x(T), the grid
    `values` of shape (n_psi, n_phi, n_delta) and `num_simulations`."""

    best: Float[Array, "3"]
    value: Float[Array, ""]
    values: Float[Array, "a b c"]
    num_simulations: int = eqx.field(static=True)


def drive_grid_search(
    problem: GaitProblem | None = None, n_psi: int = 31, n_phi: int = 21, n_delta: int = 36, chunk: int = 4096
) -> GridSearch:
    """x(T) on a dense grid over the box |a_ψ| ≤ 1.5, |a_φ| ≤ 1 (bounds included) and
    δ ∈ [−π, π) (vmapped simulations in chunks): the gradient-free reference."""
    problem = task_problem() if problem is None else problem
    (lo_psi, lo_phi), (hi_psi, hi_phi) = DRIVE_BOUNDS
    axes = (
        np.linspace(lo_psi, hi_psi, n_psi),
        np.linspace(lo_phi, hi_phi, n_phi),
        np.linspace(-np.pi, np.pi, n_delta, endpoint=False),
    )
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    values = []
    for start in range(0, grid.shape[0], chunk):
        block = grid[start : start + chunk]
        pad = chunk - block.shape[0] if grid.shape[0] > chunk else 0
        block = np.concatenate([block, np.repeat(block[-1:], pad, 0)]) if pad else block
        values.append(np.asarray(_drive_x(problem, jnp.asarray(block)))[: chunk - pad])
    values = np.concatenate(values)
    i = int(np.argmax(values))
    return GridSearch(
        best=jnp.asarray(grid[i]),
        value=jnp.asarray(values[i]),
        values=jnp.asarray(values.reshape(n_psi, n_phi, n_delta)),
        num_simulations=int(grid.shape[0]),
    )


@eqx.filter_jit
def _drive_x(problem, params):
    return jax.vmap(lambda a: problem.simulate(drive_task_gait(a[0], a[1], a[2])).q_final[0])(params)


# --- park ---


def park_initial_gait(a_psi: float = 1.0, a_phi: float = -0.5) -> FourierGait:
    """The start of the park search: the 3 : 2 parking pattern in the Fourier basis,
    ψ = a_ψ sin 3ωt, φ = a_φ sin 2ωt with ω = 0.5 (the `jaxsnake.park_gait` preset)."""
    sin = jnp.zeros((2, PARK_HARMONICS)).at[0, 2].set(a_psi).at[1, 1].set(a_phi)
    return FourierGait(PARK_OMEGA, jnp.zeros((2, PARK_HARMONICS)), sin)


def park_trainable() -> FourierGait:
    """All Fourier coefficients free, ω = 0.5 fixed."""
    ones = jnp.ones((2, PARK_HARMONICS))
    return FourierGait(0.0, ones, ones)


def park_cost():
    return ShapeEffort()


def park_constraint():
    return TargetPose(PARK_TARGET)


def park_starts(n: int, seed: int = 0, first=None, scale: float = 0.3) -> list[FourierGait]:
    """`n` starts for the park task: `first` (default the shipped 3 : 2 gait), then that
    gait with Gaussian noise of standard deviation `scale` on every coefficient (seeded)."""
    if n < 1:
        raise ValueError(f"the number of starts must be at least 1, got {n}")
    rng = np.random.default_rng(seed)
    base = park_initial_gait() if first is None else first
    starts = [base]
    for _ in range(n - 1):
        starts.append(
            FourierGait(
                base.omega,
                base.cos + scale * rng.standard_normal(base.cos.shape),
                base.sin + scale * rng.standard_normal(base.sin.shape),
            )
        )
    return starts


def solve_park(
    problem: GaitProblem | None = None,
    *,
    max_iters: int = 100,
    max_outer: int = 8,
    tol: float = 1e-4,
    gtol: float = 1e-6,
    optimizer: str = "projected_lbfgs",
    gait=None,
    progress: bool = True,
) -> tuple[OptimizationResult, Float[Array, "3"]]:
    """The park task by the method of multipliers around `ProjectedLBFGS` (default; the
    result then carries the multipliers and the norm of the gradient of the Lagrangian)
    or, with `optimizer="lbfgs"`, around `optax.lbfgs()`; returns the result and the
    final residual (x, y, θ)(T) − target."""
    problem = task_problem() if problem is None else problem
    if optimizer not in ("projected_lbfgs", "lbfgs"):
        raise ValueError(f"optimizer must be 'projected_lbfgs' or 'lbfgs', got {optimizer!r}")
    extra = {"gtol": gtol} if optimizer == "projected_lbfgs" else {}
    return optimize_gait_constrained(
        problem,
        park_cost(),
        park_constraint(),
        park_initial_gait() if gait is None else gait,
        lbfgs() if optimizer == "lbfgs" else ProjectedLBFGS(),
        tol=tol,
        penalty=PARK_PENALTY,
        max_outer=max_outer,
        max_iters=max_iters,
        trainable=park_trainable(),
        progress=progress,
        **extra,
    )
