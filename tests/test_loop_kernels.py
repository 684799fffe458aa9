"""XLA:CPU loop kernels (`jaxsnake._xla`) and the pool written to use them.

Oracles: the environment strings the rule must produce; NumPy's row assignment for the
pool's scatter-free writes (bit for bit); and XLA's own compiled program, in which the
pool's while loops must have become single kernels (calls marked `xla_cpu_small_call`)
with no while loop left outside them."""

import os
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake import _xla
from jaxsnake.simulation import _batch
from jaxsnake.simulation._pool import _write_rows


def test_the_rule_adds_the_option_keeps_the_users_own_and_obeys_off():
    assert _xla.loop_kernel_flags(None, None) == (_xla.FLAG, "on")
    count = "--xla_force_host_platform_device_count=2"
    assert _xla.loop_kernel_flags(count, None) == (f"{count} {_xla.FLAG}", "on")
    assert _xla.loop_kernel_flags(count, "on") == (f"{count} {_xla.FLAG}", "on")
    users = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=0"
    assert _xla.loop_kernel_flags(users, None) == (None, "user")
    for off in ("off", "0", "False", " no "):
        assert _xla.loop_kernel_flags(count, off) == (None, "off")
    assert _xla._user_threshold(f"{count} --xla_backend_extra_options=a=1,{_xla.OPTION}=5000") == 5000
    assert _xla._user_threshold(count) is None
    assert f"{_xla.OPTION}={_xla.LOOP_KERNEL_BYTES}" in _xla.FLAG


def test_the_import_set_the_loop_kernels_up_unless_switched_off():
    off = os.environ.get(_xla.ENV_VAR, "").strip().lower() in _xla.OFF_VALUES
    assert js.loop_kernels() is (not off)
    assert (_xla.FLAG in os.environ.get("XLA_FLAGS", "")) is (not off)
    cpu = jax.devices("cpu")
    assert _batch.default_lanes(cpu) == (1 if js.loop_kernels() else _batch.DEFAULT_LANES)


def test_scatter_free_row_writes_equal_numpy_assignment_bit_for_bit():
    rng = np.random.default_rng(3)
    Q, T, D, L = 6, 5, 3, 4
    buffer = rng.normal(size=(Q + 1, T, D))
    rows = np.array([2, Q, 0, Q])  # two lanes with nothing to write: the spare row Q
    cols = np.array([1, 4, 3, 0])
    values = rng.normal(size=(L, D))
    index = (jnp.asarray(rows), jnp.asarray(cols))
    out = jax.jit(_write_rows)(jnp.asarray(buffer), index, jnp.asarray(values))
    expected = buffer.copy()
    for r, c, v in zip(rows, cols, values, strict=True):
        expected[r, c] = v
    np.testing.assert_array_equal(np.asarray(out)[:Q], expected[:Q])
    ends = jax.jit(_write_rows)(jnp.zeros(Q + 1), (jnp.asarray(rows),), jnp.asarray(values[:, 0]))
    np.testing.assert_array_equal(np.asarray(ends)[[2, 0]], values[[0, 2], 0])
    np.testing.assert_array_equal(np.asarray(ends)[[1, 3, 4, 5]], 0.0)


@pytest.mark.skipif(not js.loop_kernels(), reason="loop kernels switched off (JAXSNAKE_LOOP_KERNELS)")
@pytest.mark.parametrize("lanes", [1, 4])
def test_the_pools_loops_are_single_kernels_on_cpu(monkeypatch, lanes):
    """The Chaplygin sleigh under the Schur solve with its event: every while loop of the
    compiled chunk (one pool, or a pool of 4 narrowing to 1, the event's root finds) is
    inside a call XLA:CPU emits as one kernel. A scatter, a sort, a custom call or an
    Eigen matrix product in a loop would leave it a while of separate kernels."""
    seen = {}
    run_chunk = _batch._run_chunk

    def spy(*args):
        seen["args"] = args
        return run_chunk(*args)

    monkeypatch.setattr(_batch, "_run_chunk", spy)
    qdot0 = jnp.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.5, 0.0, 0.0]])  # straight ahead: x = v t
    traj = js.simulate_batch(
        js.ChaplyginSleigh(), jnp.zeros((3, 3)), qdot0, t1=1.0, ts=jnp.linspace(0.0, 1.0, 5),
        model="nonholonomic", linear_solver="schur", lanes=lanes, progress=False,
        devices=jax.devices("cpu")[:1],
    )  # fmt: skip
    np.testing.assert_allclose(np.asarray(traj.q)[:, -1, 0], [1.0, 2.0, 0.5], rtol=0, atol=1e-9)
    text = run_chunk.lower(*seen["args"]).compile().compiled.as_text()
    entry = text[text.index("\nENTRY ") :]
    entry = entry[: entry.index("\n}")]
    assert re.findall(r" while\(", entry) == []
    assert len(re.findall(r"xla_cpu_small_call=\"true\"", entry)) >= 1
