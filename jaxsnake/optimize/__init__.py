"""Gradients through trajectories and gait optimisation with optax.

What lives where: `GaitProblem` (`_problem.py`) fixes the system, model, control kind and
horizon; objectives (`_objectives.py`, one class each: a new objective is a new class
there) are composable functions of the `Trajectory`; `Box` bounds (`_bounds.py`);
`optimize_gait` minimises them by a bound-aware quasi-Newton method (`ProjectedLBFGS`,
`_quasi_newton.py`, the default) or any optax optimiser, and `optimize_gait_constrained`
adds equality constraints (a target pose) by the method of multipliers (`_optimize.py`);
the `*_multistart` variants run many starts in one batched call per round
(`_multistart.py`); the two reference tasks, drive and park, with their problems, starts
and solvers (`_tasks.py`: `solve_drive`, `solve_park`); `result.json` saving and loading
(`_results.py`). Knows simulation and below; nothing of plotting or the CLI.
"""

from ._bounds import Box as Box
from ._objectives import AbstractObjective as AbstractObjective
from ._objectives import AugmentedLagrangian as AugmentedLagrangian
from ._objectives import Displacement as Displacement
from ._objectives import EarlyStopPenalty as EarlyStopPenalty
from ._objectives import NetRotation as NetRotation
from ._objectives import ShapeEffort as ShapeEffort
from ._objectives import TargetPose as TargetPose
from ._objectives import TorqueEffort as TorqueEffort
from ._objectives import WeightedSum as WeightedSum
from ._objectives import trapezoid_weights as trapezoid_weights
from ._optimize import STOP_REASONS as STOP_REASONS
from ._optimize import GaitLoss as GaitLoss
from ._optimize import History as History
from ._optimize import MultiStartResult as MultiStartResult
from ._optimize import OptimizationResult as OptimizationResult
from ._optimize import optimize_gait as optimize_gait
from ._optimize import optimize_gait_constrained as optimize_gait_constrained
from ._optimize import optimize_gait_constrained_multistart as optimize_gait_constrained_multistart
from ._optimize import optimize_gait_multistart as optimize_gait_multistart
from ._problem import GaitProblem as GaitProblem
from ._quasi_newton import ProjectedLBFGS as ProjectedLBFGS
from ._quasi_newton import projected_gradient as projected_gradient
from ._results import gait_from_dict as gait_from_dict
from ._results import gait_to_dict as gait_to_dict
from ._results import load_result as load_result
from ._results import save_result as save_result
from ._tasks import GridSearch as GridSearch
from ._tasks import drive_bounds as drive_bounds
from ._tasks import drive_grid_search as drive_grid_search
from ._tasks import drive_initial_gait as drive_initial_gait
from ._tasks import drive_starts as drive_starts
from ._tasks import drive_trainable as drive_trainable
from ._tasks import park_initial_gait as park_initial_gait
from ._tasks import park_starts as park_starts
from ._tasks import solve_drive as solve_drive
from ._tasks import solve_park as solve_park
from ._tasks import task_problem as task_problem
