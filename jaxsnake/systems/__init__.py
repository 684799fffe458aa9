"""Mechanical systems: parameters, L, constraint one-forms, inputs, names."""

from ._base import AbstractSystem as AbstractSystem
from ._base import coordinate_index as coordinate_index
from ._base import input_matrix as input_matrix
from ._base import multiplier_names as multiplier_names
from ._base import num_constraints as num_constraints
from ._base import num_coordinates as num_coordinates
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
from ._validate import PhysicalityWarning as PhysicalityWarning
