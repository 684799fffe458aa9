"""jaxsnake: differentiable nonholonomic mechanics of the snakeboard, in JAX.

Importing jaxsnake switches JAX to float64 (`jax_enable_x64`), which diffrax needs at
tolerances below about 1e-7. To stay in float32, set the environment variable
`JAXSNAKE_FLOAT32=1` before the import (and loosen `rtol`/`atol` to about 1e-6).
"""

import os as _os

import jax as _jax

if _os.environ.get("JAXSNAKE_FLOAT32", "0") != "1":
    _jax.config.update("jax_enable_x64", True)

from . import mechanics as mechanics
from . import systems as systems
from ._simulate import project_velocities as project_velocities
from ._simulate import simulate as simulate
from ._solvers import UnrolledRungeKutta as UnrolledRungeKutta
from ._trajectory import STATUS_NAMES as STATUS_NAMES
from ._trajectory import Trajectory as Trajectory
from .inputs import AbstractInput as AbstractInput
from .inputs import AbstractSignal as AbstractSignal
from .inputs import AbstractTorque as AbstractTorque
from .inputs import ConstantSignal as ConstantSignal
from .inputs import FeedbackTorque as FeedbackTorque
from .inputs import FourierGait as FourierGait
from .inputs import PrescribedShape as PrescribedShape
from .inputs import SinusoidalGait as SinusoidalGait
from .inputs import Torque as Torque
from .systems import AbstractSystem as AbstractSystem
from .systems import Heisenberg as Heisenberg
from .systems import PhysicalityWarning as PhysicalityWarning
from .systems import RollingDisk as RollingDisk
from .systems import Snakeboard as Snakeboard
from .systems import SnakeboardParams as SnakeboardParams
from .systems import extended_lagrangian as extended_lagrangian
from .systems import initial_state_from_momenta as initial_state_from_momenta

__version__ = "0.1.0"

# --- controls, gaits, controllability (issue 3) ---
# isort: split
from . import controllability as controllability
from .controllability import accessibility_rank as accessibility_rank
from .controllability import kinematic_fields as kinematic_fields
from .controllability import rank_by_depth as rank_by_depth
from .inputs import signal_derivatives as signal_derivatives

# isort: split

# --- batch simulation, sharding, optimisation (issue 4) ---
from ._batch import simulate_batch as simulate_batch

# isort: split
from . import optimize as optimize
from .optimize import Box as Box
from .optimize import GaitProblem as GaitProblem
from .optimize import History as History
from .optimize import OptimizationResult as OptimizationResult
from .optimize import load_result as load_result
from .optimize import optimize_gait as optimize_gait
from .optimize import optimize_gait_constrained as optimize_gait_constrained

# isort: split

# --- singular Lagrangians: Dirac and Hamilton–Jacobi (Güler) (issue 11) ---
from . import analysis as analysis
from . import simulation as simulation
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
