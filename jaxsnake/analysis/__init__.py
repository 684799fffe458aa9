"""Analysis of systems: controllability by Lie brackets (the accessibility rank of the
kinematic fields, `_controllability`).

Knows mechanics, systems and simulation; nothing here plots or parses options. A new
analysis is a new module here, re-exported below.
"""

from ..mechanics import bracket_fields as bracket_fields
from ..mechanics import numerical_rank as numerical_rank
from ..systems import projection_fields as projection_fields
from ._controllability import accessibility_rank as accessibility_rank
from ._controllability import accessibility_vectors as accessibility_vectors
from ._controllability import bracket_at as bracket_at
from ._controllability import kinematic_fields as kinematic_fields
from ._controllability import rank_by_depth as rank_by_depth
