"""System-agnostic Lagrangian and Hamiltonian mechanics by automatic differentiation.

Nothing here knows of snakeboards, integration or plotting.
"""

from ._checks import reciprocal_condition as reciprocal_condition
from ._constrained import constraint_drift as constraint_drift
from ._constrained import extended_lagrangian as extended_lagrangian
from ._constrained import lagrange_dalembert as lagrange_dalembert
from ._constrained import saddle_point_solve as saddle_point_solve
from ._hamiltonian import complete_state as complete_state
from ._hamiltonian import hamiltonian as hamiltonian
from ._hamiltonian import hamiltons_equations as hamiltons_equations
from ._hamiltonian import velocities as velocities
from ._lagrangian import accelerations as accelerations
from ._lagrangian import energy as energy
from ._lagrangian import euler_lagrange_terms as euler_lagrange_terms
from ._lagrangian import mass_matrix as mass_matrix
from ._lagrangian import momenta as momenta
from ._lie import accessibility_fields as accessibility_fields
from ._lie import accessibility_rank as accessibility_rank
from ._lie import lie_bracket as lie_bracket
