"""jaxsnake: differentiable nonholonomic mechanics of the snakeboard, in JAX.

Importing jaxsnake switches JAX to float64 (`jax_enable_x64`), which diffrax needs at
tolerances below about 1e-7. To stay in float32, set the environment variable
`JAXSNAKE_FLOAT32=1` before the import (and loosen `rtol`/`atol` to about 1e-6).

The layers, each a subpackage, data flowing one way: `mechanics` (L → equations, by
autodiff) → `inputs` (controls and gaits) and `systems` (L, constraint one-forms,
presets) → `simulation` (the checked problem, diffrax, batches) → `optimize` and
`analysis` → `plotting`, `thesis`, `cli`. The public API is re-exported below, grouped by
concept.

A plain import writes nothing to disk. `jaxsnake.enable_compilation_cache()` switches on
JAX's persistent compilation cache in a per-user directory (the CLI and the notebooks call
it), and with it the traced programs of the solves kept beside it, so that a later process
neither compiles nor traces them again (`jaxsnake._programs`); `JAXSNAKE_CACHE_DIR=PATH`
switches it on at import, `JAXSNAKE_CACHE_DIR=off` never.

The import also adds one option to `XLA_FLAGS` (unless `JAXSNAKE_LOOP_KERNELS=off`, or
`XLA_FLAGS` sets XLA's backend extra options already, or JAX's backends have started):
XLA:CPU then compiles loops such as the batch pool's into single kernels
(`jaxsnake.loop_kernels()` says whether it is in effect; details in `jaxsnake._xla`).
"""

import os as _os

import jax as _jax

if _os.environ.get("JAXSNAKE_FLOAT32", "0") != "1":
    _jax.config.update("jax_enable_x64", True)

# Importing `_xla` sets XLA:CPU's loop kernels up (before any backend starts;
# JAXSNAKE_LOOP_KERNELS=off leaves XLA_FLAGS alone).
from . import _xla as _xla
from ._version import __version__ as __version__

# isort: off
from . import mechanics as mechanics
from . import systems as systems
from . import inputs as inputs
from . import simulation as simulation
from . import analysis as analysis
from . import optimize as optimize

# isort: on

# isort: split
# --- systems ---
from .systems import AbstractSystem as AbstractSystem
from .systems import ChaplyginSleigh as ChaplyginSleigh
from .systems import Heisenberg as Heisenberg
from .systems import PhysicalityWarning as PhysicalityWarning
from .systems import RollingDisk as RollingDisk
from .systems import Snakeboard as Snakeboard
from .systems import SnakeboardParams as SnakeboardParams
from .systems import drive_gait as drive_gait
from .systems import extended_lagrangian as extended_lagrangian
from .systems import initial_state_from_momenta as initial_state_from_momenta
from .systems import park_gait as park_gait
from .systems import project_velocities as project_velocities
from .systems import rotate_gait as rotate_gait

# isort: split
# --- inputs: controls and gaits ---
from .inputs import AbstractInput as AbstractInput
from .inputs import AbstractSignal as AbstractSignal
from .inputs import AbstractTorque as AbstractTorque
from .inputs import ConstantSignal as ConstantSignal
from .inputs import FeedbackTorque as FeedbackTorque
from .inputs import FourierGait as FourierGait
from .inputs import PrescribedShape as PrescribedShape
from .inputs import SinusoidalGait as SinusoidalGait
from .inputs import Torque as Torque
from .inputs import signal_derivatives as signal_derivatives

# isort: split
# --- simulation ---
from .simulation import STATUS_NAMES as STATUS_NAMES
from .simulation import LoopedRungeKutta as LoopedRungeKutta
from .simulation import PredictiveController as PredictiveController
from .simulation import SimulationOptions as SimulationOptions
from .simulation import SimulationProblem as SimulationProblem
from .simulation import Trajectory as Trajectory
from .simulation import UnrolledRungeKutta as UnrolledRungeKutta
from .simulation import scalarize as scalarize
from .simulation import simulate as simulate
from .simulation import simulate_batch as simulate_batch

# isort: split
# --- optimisation ---
from .optimize import Box as Box
from .optimize import GaitProblem as GaitProblem
from .optimize import History as History
from .optimize import OptimizationResult as OptimizationResult
from .optimize import load_result as load_result
from .optimize import optimize_gait as optimize_gait
from .optimize import optimize_gait_constrained as optimize_gait_constrained

# isort: split
# --- analysis ---
from .analysis import accessibility_rank as accessibility_rank
from .analysis import kinematic_fields as kinematic_fields
from .analysis import rank_by_depth as rank_by_depth

# isort: split
# --- singular Lagrangians: Dirac's constraint analysis and Güler's Hamilton–Jacobi method ---
from .analysis import ConstraintReport as ConstraintReport
from .analysis import analyze_constraints as analyze_constraints
from .mechanics import GulerSystem as GulerSystem
from .mechanics import guler_system as guler_system
from .mechanics import hessian_rank as hessian_rank
from .mechanics import multiplier_lagrangian as multiplier_lagrangian
from .mechanics import poisson_bracket as poisson_bracket
from .simulation import GulerTrajectory as GulerTrajectory
from .simulation import integrate_guler as integrate_guler
from .systems import SINGULAR_EXAMPLES as SINGULAR_EXAMPLES

# isort: split
# --- the persistent compilation cache ---
from . import _cache as _cache
from ._cache import default_cache_dir as default_cache_dir
from ._cache import enable_compilation_cache as enable_compilation_cache

# --- XLA:CPU loop kernels (set at import) ---
from ._xla import loop_kernels as loop_kernels

# The former module `jaxsnake.controllability` (now part of `jaxsnake.analysis`).
controllability = analysis

# JAXSNAKE_CACHE_DIR=PATH: the persistent compilation cache on from the start.
_cache.enable_from_env()

# --- plotting: `jaxsnake.plotting` (matplotlib; imported on use, nothing depends on it) ---
