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


def test_served_loops_run_on_request_and_keep_their_least_time(monkeypatch):
    """`_references.serve` (the interleaved comparison of bench_batch) with stand-in loops
    (numba and CyRK are the bench extra's): each `time NAME K` runs loop NAME on set K
    once and replies with its seconds; the record keeps the least of them and the last
    run's outputs."""
    import io
    import time
    import types

    pauses = iter([0.02, 0.001, 0.01, 0.03])

    def loop_for(scale):
        def loop(y0s, ts, counts):
            counts[:, 0] = scale * y0s.shape[0]
            if y0s.shape[0] > 2:  # not the compile call
                time.sleep(next(pauses))
            return np.full((y0s.shape[0], ts.size, y0s.shape[1]), float(scale)), np.ones(y0s.shape[0], bool)

        return loop

    loops = {"user": loop_for(2), "hand": loop_for(3)}
    monkeypatch.setattr(_references, "build", lambda: (loops, None, lambda name, states: 1e-7))
    monkeypatch.setitem(sys.modules, "numba", types.SimpleNamespace(get_num_threads=lambda: 2))
    sets, ts = [np.zeros((4, 14)), np.zeros((5, 14))], np.linspace(0.0, 1.0, 3)
    requests = io.StringIO("time hand 0\ntime hand 0\ntime user 1\ntime hand 1\nend\n")
    replies = io.StringIO()
    out = _references.serve(sets, ts, requests, replies)

    lines = replies.getvalue().splitlines()
    assert lines[0] == _references.READY
    seconds = [float(line.split()[-1]) for line in lines[1:]]
    assert len(seconds) == 4 and all(line.startswith(_references.SECONDS) for line in lines[1:])
    assert float(out["hand_0_seconds"]) == min(seconds[:2])
    assert (float(out["user_1_seconds"]), float(out["hand_1_seconds"])) == (seconds[2], seconds[3])
    assert seconds[0] >= 0.02 and seconds[1] < 0.02  # each reply times its own run
    assert out["hand_0_ys"].shape == (4, 3, 14) and np.all(out["hand_0_ys"] == 3.0)
    np.testing.assert_array_equal(out["user_1_evals"], np.full(5, 10))
    assert "user_0_seconds" not in out  # never asked
    assert float(out["hand_cost"]) == 1e-7 and int(out["threads"]) == 2
