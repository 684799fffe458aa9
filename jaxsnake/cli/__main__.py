"""`python -m jaxsnake.cli COMMAND ...`: the same as the `jaxsnake` console script."""

import sys

from . import main

sys.exit(main())
