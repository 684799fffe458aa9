"""Shared test setup: float64 on (importing jaxsnake does it), headless matplotlib, the
persistent compilation cache, and the order in which files reach the parallel workers.

The cache is what a user's CLI and notebooks get (`jaxsnake.enable_compilation_cache()`),
in the default per-user directory; it is exported as `JAXSNAKE_CACHE_DIR` so that the
subprocesses and notebook kernels that tests start use it too. A second run of the suite
loads its compiled solves instead of compiling them again. `JAXSNAKE_CACHE_DIR=off` runs
the suite uncached; `JAXSNAKE_CACHE_DIR=PATH` puts the cache elsewhere.

The suite runs in parallel processes (pytest-xdist, one test file per worker at a time),
which share the cache. JAX writes entries without a lock; an entry read while another
process is still writing it is a miss (a warning, then a compilation), never a different
result. (JAX's locking mode, a size bound, needs every process to use it, and breaks on
entries written without it.)
"""

import os
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

import jaxsnake  # noqa: E402  (switches on float64)
from jaxsnake._cache import ENV_VAR, default_cache_dir  # noqa: E402

jax.config.update("jax_enable_x64", True)
warnings.filterwarnings("ignore", category=jaxsnake.PhysicalityWarning)
os.environ.setdefault(ENV_VAR, str(default_cache_dir()))
jaxsnake.enable_compilation_cache()

# The longest files (cold, 2026-12-15) first: a worker that draws one of them late would
# run on alone after the other has finished everything else.
LONGEST_FIRST = (
    "test_hamilton_jacobi.py",
    "test_gradients.py",
    "test_optimize.py",
    "test_notebook_03.py",
    "test_pool.py",
    "test_compile_cache.py",
    "test_sharding.py",
    "test_simulate.py",
    "test_cli_optimize.py",
    "test_notebook_02.py",
    "test_nonholonomic.py",
    "test_docs.py",
    "test_batch.py",
    "test_cli_constraints.py",
)


def pytest_collection_modifyitems(session, config, items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: files stay whole
