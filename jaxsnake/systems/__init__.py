"""Mechanical systems: parameters, L, constraint one-forms, actuated coordinates, names,
and each system's own presets (parameter sets, gaits) beside it.

A new system is one new file here (an `AbstractSystem` subclass: parameters as fields,
`lagrangian`, `constraint_forms`, the class variables `coordinates`, `actuated`,
`cyclic_coordinates`, optionally the hooks `kinematic_fields` and
`constraint_rank_indicator`) and one re-export below; see `_chaplygin_sleigh.py`.
Systems know mechanics (and the gait classes of inputs, for presets); they know nothing
of integration.
"""

from ._base import AbstractSystem as AbstractSystem
from ._base import as_system as as_system
from ._base import coordinate_index as coordinate_index
from ._base import input_matrix as input_matrix
from ._base import multiplier_names as multiplier_names
from ._base import num_constraints as num_constraints
from ._base import num_coordinates as num_coordinates
from ._base import project_velocities as project_velocities
from ._base import projection_fields as projection_fields
from ._chaplygin_sleigh import ChaplyginSleigh as ChaplyginSleigh
from ._heisenberg import Heisenberg as Heisenberg
from ._rolling_disk import RollingDisk as RollingDisk
from ._singular_examples import SINGULAR_EXAMPLES as SINGULAR_EXAMPLES
from ._singular_examples import AbstractSingularSystem as AbstractSingularSystem
from ._singular_examples import DiskMu as DiskMu
from ._singular_examples import Gauge as Gauge
from ._singular_examples import Landau as Landau
from ._singular_examples import SnakeboardMu as SnakeboardMu
from ._snakeboard import Snakeboard as Snakeboard
from ._snakeboard import SnakeboardParams as SnakeboardParams
from ._snakeboard import extended_lagrangian as extended_lagrangian
from ._snakeboard import initial_state_from_momenta as initial_state_from_momenta
from ._snakeboard_gaits import drive_gait as drive_gait
from ._snakeboard_gaits import park_gait as park_gait
from ._snakeboard_gaits import rotate_gait as rotate_gait
from ._validate import PhysicalityWarning as PhysicalityWarning
