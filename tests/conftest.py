"""Shared test setup: float64 on (importing jaxsnake does it), headless matplotlib, and the
persistent compilation cache (what a user's CLI and notebooks get), so that a second run of
the suite loads its compiled solves instead of compiling them again.

The suite runs in parallel processes (pytest-xdist, one test file per worker at a time),
which share the cache: the size bound switches on JAX's file lock around each read and write,
so one worker never reads an entry that another is still writing. `JAXSNAKE_CACHE_DIR=off`
runs the suite uncached; `JAXSNAKE_CACHE_DIR=PATH` puts the cache elsewhere.
"""

import os
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

import jaxsnake  # noqa: E402  (switches on float64)

jax.config.update("jax_enable_x64", True)
warnings.filterwarnings("ignore", category=jaxsnake.PhysicalityWarning)

# Far above what the suite writes (about 1 GB): a bound only to get the lock.
CACHE_MAX_BYTES = 32 << 30

if jaxsnake.enable_compilation_cache() is not None:
    jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
