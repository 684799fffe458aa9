"""Simulation: one checked problem, integrated once or for a whole batch.

What lives where (one concept a file):
- `_options.py`: `SimulationOptions`, the keyword arguments of `simulate` and
  `simulate_batch` (times, model, formulation, solver settings), checked once;
- `_problem.py`: `SimulationProblem` (system, control, initial state, options), made by
  `make_problem` through the argument and initial-state checks shared by both entry
  points;
- `_dynamics.py`: the right-hand side of each model and formulation (`Dynamics`);
- `_events.py`: the singularity event, the end codes and the status;
- `_simulate.py`: `simulate` and `integrate` (one run, `diffeqsolve`);
- `_pool.py`: the lane pool that integrates a batch (its state typed modules);
- `_batch.py`: `simulate_batch` (chunks, sharding over devices and hosts);
- `_trajectory.py`: the `Trajectory` result and its assembly from the saved states;
- `_scalarize.py`: `scalarize`, a right-hand side as the scalar program of its entries
  (fewer, fused XLA kernels per step);
- `_controllers.py`: `PredictiveController`, the default step-size control;
- `_solvers.py`: `UnrolledRungeKutta`, `LoopedRungeKutta` and the first step of an adaptive integration;
- `_unit_time.py`: `LoopTime`, the single run's loop in unit time s = (t − t₀)/(t₁ − t₀);
- `_hamilton_jacobi.py`: `integrate_guler`, the total differential equations of Güler's
  Hamilton–Jacobi method (singular Lagrangians, thesis §1.9) along t.

Knows mechanics, systems and inputs; nothing of optimisation or plotting.
"""

from ._batch import default_lanes as default_lanes
from ._batch import simulate_batch as simulate_batch
from ._controllers import PredictiveController as PredictiveController
from ._controllers import PredictiveState as PredictiveState
from ._dynamics import FORMULATIONS as FORMULATIONS
from ._dynamics import MODELS as MODELS
from ._dynamics import Dynamics as Dynamics
from ._dynamics import model_dimension as model_dimension
from ._dynamics import model_lagrangian as model_lagrangian
from ._dynamics import singularity_indicators as singularity_indicators
from ._dynamics import system_matrix as system_matrix
from ._hamilton_jacobi import GulerTrajectory as GulerTrajectory
from ._hamilton_jacobi import integrate_guler as integrate_guler
from ._options import SimulationOptions as SimulationOptions
from ._options import check_times as check_times
from ._options import default_output_times as default_output_times
from ._options import runtime_checks_off as runtime_checks_off
from ._pool import integrate_pool as integrate_pool
from ._problem import SimulationProblem as SimulationProblem
from ._problem import make_problem as make_problem
from ._scalarize import scalarize as scalarize
from ._simulate import integrate as integrate
from ._simulate import simulate as simulate
from ._solvers import LoopedRungeKutta as LoopedRungeKutta
from ._solvers import UnrolledRungeKutta as UnrolledRungeKutta
from ._solvers import initial_solver_state as initial_solver_state
from ._solvers import initial_step as initial_step
from ._trajectory import STATUS_NAMES as STATUS_NAMES
from ._trajectory import Trajectory as Trajectory
from ._trajectory import mask_after_stop as mask_after_stop
from ._unit_time import LoopTime as LoopTime
