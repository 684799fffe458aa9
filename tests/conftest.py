"""Shared test setup: float64 on (importing jaxsnake does it), headless matplotlib, the
persistent compilation cache, and the order in which files reach the parallel workers.

The cache is what a user's CLI and notebooks get (`jaxsnake.enable_compilation_cache()`),
in the default per-user directory; it is exported as `JAXSNAKE_CACHE_DIR` so that the
subprocesses and notebook kernels that tests start use it too. A second run of the suite
loads its compiled solves instead of compiling them again. `JAXSNAKE_CACHE_DIR=off` runs
the suite uncached; `JAXSNAKE_CACHE_DIR=PATH` puts the cache elsewhere.

The suite runs in parallel processes (pytest-xdist, one test file, or one chain of files,
per worker at a time; see `CHAINS`), which share the cache. JAX writes entries without a
lock; an entry read while another process is still writing it is a miss (a warning, then a
compilation), never a different result. (JAX's locking mode, a size bound, needs every
process to use it, and breaks on entries written without it.)
"""

import os
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402
import pytest  # noqa: E402

import jaxsnake  # noqa: E402  (switches on float64)
from jaxsnake._cache import ENV_VAR, default_cache_dir  # noqa: E402

jax.config.update("jax_enable_x64", True)
warnings.filterwarnings("ignore", category=jaxsnake.PhysicalityWarning)
os.environ.setdefault(ENV_VAR, str(default_cache_dir()))
jaxsnake.enable_compilation_cache()

# Files that compile the same programs (the same problems, shapes and static arguments)
# form one chain: a chain runs on one worker, file after file, so that each later file
# loads from the persistent cache what an earlier one compiled, instead of compiling it
# at the same time on the other worker.
CHAINS = {
    "gait-tasks": ("test_optimize.py", "test_quasi_newton.py", "test_cli_optimize.py", "test_notebook_03.py"),
    "guler": ("test_singular.py", "test_hamilton_jacobi.py", "test_cli_constraints.py"),
    "pool": ("test_pool.py", "test_batch.py", "test_sharding.py", "test_loop_kernels.py"),
}
# Chains and files by their cold time (2026-12-18), longest first: a worker that drew a
# long one late would run on alone after the other had finished everything else. (Under
# `--dist loadfile`, xdist >= 3.8 reorders files by their number of tests unless told not
# to, so the order given here before was never used.)
LONGEST_FIRST = (
    "gait-tasks",
    "guler",
    "test_gradients.py",
    "test_compile_cache.py",
    "pool",
    "test_simulate.py",
    "test_notebook_02.py",
    "test_nonholonomic.py",
    "test_docs.py",
    "test_programs.py",
    "test_bad_input.py",
    "test_linalg.py",
    "test_inputs.py",
)
_CHAIN_OF = {name: (chain, i) for chain, names in CHAINS.items() for i, name in enumerate(names)}


def pytest_collection_modifyitems(session, config, items):
    """Each file's tests form one work unit for pytest-xdist (`--dist loadgroup`: the
    `xdist_group` mark), a chain's files one unit; units in `LONGEST_FIRST` order (xdist
    keeps it: `--no-loadscope-reorder`), files in chain order, tests in file order."""
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}

    def key(item):
        group, position = _CHAIN_OF.get(item.path.name, (item.path.name, 0))
        return rank.get(group, len(rank)), group, position

    for item in items:
        item.add_marker(pytest.mark.xdist_group(key(item)[1]))
    items.sort(key=key)  # stable: tests stay in file order
