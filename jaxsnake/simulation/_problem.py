"""`SimulationProblem`: one checked simulation — system, control, initial state of the
formulation and the options — built by `make_problem` for `simulate` and, element by
element, for `simulate_batch`, through the same checks and messages."""

import warnings

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .. import mechanics
from ..inputs import AbstractInput, AbstractTorque, PrescribedShape, signal_derivatives
from ..mechanics import as_float
from ..systems import AbstractSystem, as_system, num_coordinates
from ._dynamics import (
    Dynamics,
    model_dimension,
    model_lagrangian,
    shape_indices,
    singularity_indicators,
    without_gradient,
)
from ._events import RANK_TOLERANCE, SINGULAR_TOLERANCE
from ._options import SimulationOptions

# Largest constraint residual |W q̇| / (1 + max |q̇|) accepted in a nonholonomic initial state.
INITIAL_RESIDUAL_TOLERANCE = 1e-9


def control_argument(control, inputs):
    """The control object from `control=` or its deprecated name `inputs=`."""
    if inputs is not None:
        warnings.warn("inputs= is deprecated; pass the control object as control=", DeprecationWarning, 3)
        if control is not None:
            raise ValueError("give control= (or its deprecated name inputs=), not both")
        return inputs
    return control


def reverse_rule(options: SimulationOptions) -> bool:
    """Whether the right-hand side differentiates its solve by the adjoint rule
    (`Dynamics.reverse_rule`): under the checkpointed adjoint, which admits no forward
    mode anyway, with the Schur or the pivoted elementwise solve (the Schur solve's
    autodiff pullback it makes 3.3× cheaper for the thesis board; with LAPACK's LU it
    gained nothing: the LAPACK calls dominate), and not on the scalar program, which
    `scalarize` builds by reading the jaxpr."""
    return (
        isinstance(options.adjoint, diffrax.RecursiveCheckpointAdjoint)
        and options.linear_solver in ("schur", "pivoted")
        and not options.scalarize
    )


class SimulationProblem(eqx.Module):
    """One simulation, checked: the system, its control, the initial state `y0` of the
    formulation ((q, q̇) or (q, p), each of N = `model_dimension` entries), the signs of
    the singularity indicators at t0 (the event stops where one changes sign) and the
    options. A PyTree: `simulate_batch` stacks problems along a leading axis."""

    system: AbstractSystem
    control: AbstractInput | None
    y0: Float[Array, " D"]
    signs: Float[Array, "2"]
    options: SimulationOptions

    @property
    def dynamics(self) -> Dynamics:
        o = self.options
        return Dynamics(o.model, o.formulation, o.linear_solver, o.scalarize, reverse_rule(o))

    @property
    def dimension(self) -> int:
        return model_dimension(self.system, self.options.model)


class InitialState(eqx.Module):
    """The initial state of one element and what the checks read: the coordinates put on
    a prescribed motion, y0 of the formulation, the signs of the singularity indicators,
    |rank indicator| and |matrix indicator| (LU) and the relative constraint residual
    |W q̇| / (1 + max |q̇|)."""

    y0: Float[Array, " D"]
    signs: Float[Array, "2"]
    rank: Float[Array, ""]
    matrix: Float[Array, ""]
    residual: Float[Array, ""]


def _vector_length(x, name: str, lengths: tuple[int, ...]):
    if not hasattr(x, "shape") or np.dtype(x.dtype).kind != "f":
        raise ValueError(f"{name} must be a vector of real numbers, got {x!r:.60}")
    if x.ndim != 1 or x.shape[0] not in lengths:
        raise ValueError(
            f"{name} must be a vector of length {' or '.join(map(str, lengths))}, got shape {x.shape}"
        )


def check_state_finite(x, name: str, batched: bool = False):
    """`ValueError` if the concrete array `x` holds NaN or inf (naming the first bad batch
    element of a batched `x`)."""
    if x is None or not mechanics.is_concrete(x):
        return
    a = np.asarray(x)
    if not np.all(np.isfinite(a)):
        if batched:
            raise ValueError(
                f"{name} contains NaN or inf (batch element {np.argwhere(~np.isfinite(a))[0][0]})"
            )
        raise ValueError(f"{name} contains NaN or inf: {a}")


def check_arguments(system, q0, qdot0, p0, control, options: SimulationOptions):
    """The checks on one element's arguments that need no integration: the system and
    control types, the state lengths, finiteness and the control's shape."""
    if not isinstance(system, AbstractSystem):
        raise ValueError(f"system must be an AbstractSystem or SnakeboardParams, got {type(system).__name__}")
    if control is not None and not isinstance(control, AbstractInput):
        raise ValueError(f"control must be a Torque, FeedbackTorque or PrescribedShape, got {control!r}")
    if options.formulation == "hamiltonian" and isinstance(control, PrescribedShape):
        raise ValueError("prescribed shape inputs need formulation='lagrangian'")
    if qdot0 is None and p0 is None:
        raise ValueError("give the initial velocities qdot0 or the initial momenta p0")
    if qdot0 is not None and p0 is not None:
        raise ValueError("give qdot0 or p0, not both")
    n = num_coordinates(system)
    N = model_dimension(system, options.model)
    lengths = (N, n) if options.model == "extended" else (N,)
    for name, x in (("q0", q0), ("qdot0", qdot0), ("p0", p0)):
        if x is not None:
            _vector_length(x, name, (N,) if name == "p0" else lengths)
            check_state_finite(x, name)
    m = len(system.actuated)
    t0 = options.t0
    if isinstance(control, PrescribedShape):
        s = jax.eval_shape(control.signal, t0)
        if s.shape != (m,):
            raise ValueError(
                f"the prescribed shape must have {m} components {system.actuated}, got {s.shape}"
            )
    elif isinstance(control, AbstractTorque):
        u = jax.eval_shape(control, t0, jnp.zeros(n, t0.dtype), jnp.zeros(n, t0.dtype))
        if u.shape != (m,):
            raise ValueError(f"the torque must have {m} components {system.actuated}, got {u.shape}")


def _pad(x, N):
    return x if x is None or x.shape[0] == N else jnp.concatenate([x, jnp.zeros(N - x.shape[0], x.dtype)])


def initial_state(system, control, q0, qdot0, p0, options: SimulationOptions) -> InitialState:
    """The `InitialState` of one element (vmappable): velocities from `p0` if given, the
    actuated coordinates put on a prescribed motion, y0 of the formulation and the
    diagnostics. Compiled once per model, formulation, linear solver and `scalarize`
    (eager autodiff of L takes tens of milliseconds per call), whatever the other options."""
    o = options
    return _initial_state(
        system, control, q0, qdot0, p0, o.t0, o.model, o.formulation, o.linear_solver, o.scalarize
    )


@eqx.filter_jit
def _initial_state(
    system, control, q0, qdot0, p0, t0, model, formulation, linear_solver, scalarize
) -> InitialState:
    n = num_coordinates(system)
    N = model_dimension(system, model)
    q0, qdot0 = _pad(q0, N), _pad(qdot0, N)
    L = model_lagrangian(system, model)
    if p0 is not None:
        qdot0 = mechanics.velocities(L, q0, p0, check=False)
    if isinstance(control, PrescribedShape):
        s, sdot, _ = signal_derivatives(control.signal, t0)
        idx = shape_indices(system)
        q0 = q0.at[idx].set(s)
        qdot0 = qdot0.at[idx].set(sdot)
    if formulation == "hamiltonian":
        y0 = jnp.concatenate([q0, mechanics.momenta(L, q0, qdot0)])
    else:
        y0 = jnp.concatenate([q0, qdot0])
    # Signs and diagnostics: nothing is differentiated through them.
    fixed, q_, qdot_ = without_gradient((system, q0, qdot0))
    # one program for the signs and the checks' magnitudes (the same quantities to round-off),
    # outside every loop; for "pivoted" by LAPACK, a fraction of the elimination's program
    # ("schur" stays: under a batch's vmap its elimination is cheaper than LAPACK's calls)
    once = "lu" if linear_solver == "pivoted" else linear_solver
    rank, matrix = singularity_indicators(fixed, q_, once, scalarize)
    signs = jnp.sign(jnp.stack([rank, matrix]))
    W = fixed.constraint_forms(q_[:n])
    residual = jnp.zeros((), q0.dtype)
    if model == "nonholonomic" and W.shape[0]:
        residual = jnp.max(jnp.abs(W @ qdot_[:n])) / (1.0 + jnp.max(jnp.abs(qdot_)))
    return InitialState(y0, signs, jnp.abs(rank), jnp.abs(matrix), residual)


def check_initial_state(state: InitialState, options: SimulationOptions, batched: bool = False) -> None:
    """The checks on concrete initial states (a batch of them when `batched`, naming the
    first bad element): singular configurations, a non-finite state (a singular Legendre
    map for p0), a nonholonomic velocity that violates the constraints."""
    if not mechanics.is_concrete(state):
        return

    def first(bad):
        bad = np.atleast_1d(np.asarray(bad))
        if not bad.any():
            return None
        return f" (batch element {int(np.flatnonzero(bad)[0])})" if batched else ""

    singular = "the initial configuration is singular: "
    where = first(np.asarray(state.rank) < RANK_TOLERANCE)
    if where is not None:
        raise ValueError(f"{singular}the constraint one-forms lose rank there{where}")
    where = first(np.asarray(state.matrix) < SINGULAR_TOLERANCE)
    if where is not None:
        raise ValueError(f"{singular}the system matrix (2.27) is singular there{where}")
    where = first(~np.all(np.isfinite(np.asarray(state.y0)), axis=-1))
    if where is not None:
        raise ValueError(f"the initial state is not finite (singular Legendre map for p0?){where}")
    where = first(np.asarray(state.residual) > INITIAL_RESIDUAL_TOLERANCE)
    if where is not None:
        raise ValueError(
            f"qdot0 violates the constraints{where}; use jaxsnake.project_velocities to make it consistent"
        )


def make_problem(system, q0, qdot0=None, p0=None, control=None, *, options: SimulationOptions):
    """The checked `SimulationProblem` of one simulation.

    **Arguments:** as for `simulate` (`system`, `q0`, `qdot0` or `p0`, `control`), with
    the keywords already made into `options`, a `SimulationOptions`.

    **Raises:** `ValueError`, as `simulate` documents.
    """
    system, q0, qdot0, p0 = checked_arguments(system, q0, qdot0, p0, control, options)
    state = initial_state(system, control, q0, qdot0, p0, options)
    check_initial_state(state, options)
    return problem_from(system, control, state, options)


def checked_arguments(system, q0, qdot0, p0, control, options: SimulationOptions):
    """(system, q0, qdot0, p0) as a system and float arrays, after `check_arguments`.

    **Raises:** `ValueError`, as `simulate` documents for its arguments.
    """
    system = as_system_or_raise(system)
    q0, qdot0, p0 = as_float(q0), as_float(qdot0), as_float(p0)
    check_arguments(system, q0, qdot0, p0, control, options)
    return system, q0, qdot0, p0


def problem_from(system, control, state: InitialState, options: SimulationOptions) -> SimulationProblem:
    """The `SimulationProblem` that starts from `state` (its checks are the caller's)."""
    return SimulationProblem(system, control, state.y0, state.signs, options)


def as_system_or_raise(system) -> AbstractSystem:
    """`systems.as_system`, with the message `simulate` documents."""
    try:
        return as_system(system)
    except ValueError:
        raise ValueError(
            f"system must be an AbstractSystem or SnakeboardParams, got {type(system).__name__}"
        ) from None
