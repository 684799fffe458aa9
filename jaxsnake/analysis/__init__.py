"""Analysis of systems: controllability by Lie brackets (the accessibility rank of the
kinematic fields, `_controllability`) and the reports of the constraint analysis of
singular Lagrangians (Dirac, Güler's Hamilton–Jacobi method, thesis §1.9, `_constraints`).

Knows mechanics, systems and simulation; nothing here plots or parses options. A new
analysis is a new module here, re-exported below.
"""

from ..mechanics import bracket_fields as bracket_fields
from ..mechanics import numerical_rank as numerical_rank
from ..systems import projection_fields as projection_fields
from ._constraints import ConstraintReport as ConstraintReport
from ._constraints import GenerationReport as GenerationReport
from ._constraints import SingularSetReport as SingularSetReport
from ._constraints import analyze_constraints as analyze_constraints
from ._constraints import load_report as load_report
from ._constraints import report_from_system as report_from_system
from ._constraints import save_report as save_report
from ._constraints import singular_set_report as singular_set_report
from ._controllability import accessibility_rank as accessibility_rank
from ._controllability import accessibility_vectors as accessibility_vectors
from ._controllability import bracket_at as bracket_at
from ._controllability import kinematic_fields as kinematic_fields
from ._controllability import rank_by_depth as rank_by_depth
