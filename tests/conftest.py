"""Shared test setup: float64 on (importing jaxsnake does it), headless matplotlib."""

import os
import warnings

os.environ.setdefault("MPLBACKEND", "Agg")

import jax  # noqa: E402

import jaxsnake  # noqa: E402, F401  (switches on float64)

jax.config.update("jax_enable_x64", True)
warnings.filterwarnings("ignore", category=jaxsnake.PhysicalityWarning)
