"""System-agnostic Lagrangian and Hamiltonian mechanics by automatic differentiation.

What lives here: L → mass matrix, Euler–Lagrange terms, momenta, energy (`_lagrangian`);
the Legendre transform, H and Hamilton's equations (`_hamiltonian`); constraint
one-forms → L₁ and the Lagrange–d'Alembert solve (`_constrained`), and that solve's
reverse-mode rule by its adjoint (`_pullback`); Lie brackets (`_lie`); small dense
linear algebra for batches (`_linalg`); LAPACK's LU solve without its permutation loop
(`_lu`); the array checks and the float cast every layer
shares (`_checks`). A new formulation is a new function here.

Nothing here knows of snakeboards, integration or plotting.
"""

from ._checks import RCOND_SINGULAR as RCOND_SINGULAR
from ._checks import as_float as as_float
from ._checks import check_finite_fields as check_finite_fields
from ._checks import check_real as check_real
from ._checks import check_regular as check_regular
from ._checks import check_same_shape as check_same_shape
from ._checks import is_concrete as is_concrete
from ._checks import reciprocal_condition as reciprocal_condition
from ._constrained import constraint_drift as constraint_drift
from ._constrained import extended_lagrangian as extended_lagrangian
from ._constrained import lagrange_dalembert as lagrange_dalembert
from ._constrained import multiplier_lagrangian as multiplier_lagrangian
from ._constrained import saddle_point_solve as saddle_point_solve
from ._guler import MAX_GENERATIONS as MAX_GENERATIONS
from ._guler import ConstraintGeneration as ConstraintGeneration
from ._guler import GulerSystem as GulerSystem
from ._guler import guler_system as guler_system
from ._hamiltonian import complete_state as complete_state
from ._hamiltonian import hamiltonian as hamiltonian
from ._hamiltonian import hamiltons_equations as hamiltons_equations
from ._hamiltonian import velocities as velocities
from ._lagrangian import accelerations as accelerations
from ._lagrangian import energy as energy
from ._lagrangian import euler_lagrange_terms as euler_lagrange_terms
from ._lagrangian import mass_matrix as mass_matrix
from ._lagrangian import momenta as momenta
from ._lie import accessibility_rank as accessibility_rank
from ._lie import bracket_fields as bracket_fields
from ._lie import bracket_rank as bracket_rank
from ._lie import lie_bracket as lie_bracket
from ._lie import numerical_rank as numerical_rank
from ._linalg import LINEAR_SOLVERS as LINEAR_SOLVERS
from ._linalg import block_det as block_det
from ._linalg import block_solve as block_solve
from ._linalg import check_linear_solver as check_linear_solver
from ._linalg import pivoted_det as pivoted_det
from ._linalg import pivoted_solve as pivoted_solve
from ._linalg import schur_solve as schur_solve
from ._linalg import signed_hadamard_ratio as signed_hadamard_ratio
from ._lu import lu_solve as lu_solve
from ._singular import ConstraintClasses as ConstraintClasses
from ._singular import HessianRank as HessianRank
from ._singular import SingularSplit as SingularSplit
from ._singular import canonical_hamiltonian as canonical_hamiltonian
from ._singular import classify_constraints as classify_constraints
from ._singular import constraint_form_rank as constraint_form_rank
from ._singular import dirac_bracket as dirac_bracket
from ._singular import hessian_rank as hessian_rank
from ._singular import poisson_bracket as poisson_bracket
from ._singular import primary_constraints as primary_constraints
from ._singular import regular_velocities as regular_velocities
from ._singular import schur_complement as schur_complement
from ._singular import singular_split as singular_split
