"""The references of `benchmarks/bench_batch.py`: the hand-coded right-hand side of the
CyRK loop against the library's equations of motion."""

import functools
import importlib.util
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake.simulation import Dynamics

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import _references  # noqa: E402

sys.path.remove(str(BENCHMARKS))


@functools.cache
def _library_rhs():
    board = js.Snakeboard(js.SnakeboardParams.thesis())
    return jax.jit(lambda y: Dynamics("extended", "lagrangian")(0.0, y, (board, None, jnp.asarray(0.0))))


def _library_and_states(num=20, seed=3):
    """jaxsnake's right-hand side (extended model, LU solve) of the thesis board (2.25) at
    random states (|φ| < 0.9, away from the singular φ = ±π/3 and ±π/2), and the states."""
    rng = np.random.default_rng(seed)
    ys = rng.normal(size=(num, 14)) * 0.8
    ys[:, 4] = rng.uniform(-0.9, 0.9, num)
    return ys, [np.asarray(_library_rhs()(jnp.asarray(y))) for y in ys]


def test_hand_coded_rhs_is_the_library_s_equations_of_motion():
    """Oracle: `Dynamics` (autodiff Lagrangian, LU solve). The closed-form Schur
    right-hand side, and the benchmark's NumPy one it replaces, agree with it to 1e-12
    (plain NumPy, so no numba needed)."""
    ys, expected = _library_and_states()
    for y, want in zip(ys, expected, strict=True):
        np.testing.assert_allclose(_references.schur_rhs(y), want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(_references.numpy_rhs(y), want, rtol=1e-12, atol=1e-12)


@pytest.mark.skipif(
    importlib.util.find_spec("numba") is None,
    reason="numba is not installed (it is in the 'bench' extra: pip install '.[bench]')",
)
def test_compiled_hand_coded_rhs_is_the_library_s_equations_of_motion():
    """Oracle: `Dynamics` as above; the hand-coded right-hand side as the CyRK loop runs
    it, compiled by numba, agrees to 1e-12."""
    import numba

    ys, expected = _library_and_states(seed=4)
    compiled = numba.njit(_references.schur_rhs)
    for y, want in zip(ys, expected, strict=True):
        np.testing.assert_allclose(compiled(y), want, rtol=1e-12, atol=1e-12)
