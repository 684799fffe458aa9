"""Analysis: reports of the constraint analysis of singular Lagrangians (thesis §1.9)."""

from ._constraints import ConstraintReport as ConstraintReport
from ._constraints import GenerationReport as GenerationReport
from ._constraints import SingularSetReport as SingularSetReport
from ._constraints import analyze_constraints as analyze_constraints
from ._constraints import load_report as load_report
from ._constraints import report_from_system as report_from_system
from ._constraints import save_report as save_report
from ._constraints import singular_set_report as singular_set_report
