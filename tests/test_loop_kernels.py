"""XLA:CPU loop kernels (`jaxsnake._xla`) and the pool written to use them.

Oracles: the environment strings the rule must produce; NumPy's row assignment for the
pool's scatter-free writes (bit for bit); and XLA's own compiled program, in which the
pool's while loops must have become single kernels (calls marked `xla_cpu_small_call`)
with no while loop left outside them."""

import os
import re

import diffrax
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
    unbalanced = f'--a="b --xla_backend_extra_options={_xla.OPTION}=7'
    assert _xla._user_threshold(unbalanced) == 7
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


def _loops_outside_kernels(text: str) -> list[str]:
    """The computations of XLA's compiled module that hold a while loop and are not
    inside a call that XLA:CPU emits as one kernel (`xla_cpu_small_call`)."""
    comps, name = {}, None
    for line in text.splitlines():
        header = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if header:
            name = header.group(1)
            comps[name] = []
        elif name is not None:
            comps[name].append(line)

    def callees(lines):
        out = set()
        for line in lines:
            out |= set(re.findall(r"(?:to_apply|body|condition|calls)=%?([\w.\-]+)", line))
            for branches in re.findall(r"branch_computations=\{([^}]*)\}", line):
                out |= {b.strip().lstrip("%") for b in branches.split(",")}
        return out

    kernels = [
        re.search(r"to_apply=%?([\w.\-]+)", line).group(1)
        for lines in comps.values()
        for line in lines
        if 'xla_cpu_small_call="true"' in line
    ]
    inside, stack = set(), list(kernels)
    while stack:
        c = stack.pop()
        if c not in inside:
            inside.add(c)
            stack += list(callees(comps.get(c, [])))
    assert kernels, "no computation was compiled into a single kernel"
    return sorted({c for c, lines in comps.items() if c not in inside and any(" while(" in x for x in lines)})


def _compiled_chunk(monkeypatch, *args, **kwargs) -> str:
    """XLA's compiled program of the chunk that `simulate_batch(*args, **kwargs)` runs."""
    seen = {}
    run_chunk = _batch._run_chunk

    def spy(*chunk_args):
        seen["args"] = chunk_args
        return run_chunk(*chunk_args)

    monkeypatch.setattr(_batch, "_run_chunk", spy)
    traj = js.simulate_batch(*args, progress=False, devices=jax.devices("cpu")[:1], **kwargs)
    return traj, run_chunk.lower(*seen["args"]).compile().compiled.as_text()


@pytest.mark.skipif(not js.loop_kernels(), reason="loop kernels switched off (JAXSNAKE_LOOP_KERNELS)")
@pytest.mark.parametrize("lanes, scalarize", [(1, False), (4, False), (1, True)])
def test_the_pools_loops_are_single_kernels_on_cpu(monkeypatch, lanes, scalarize):
    """The Chaplygin sleigh under the Schur solve: every while loop of the compiled chunk
    (one pool, or a pool of 4 narrowing to 1; and the batch benchmark's settings, the
    scalar right-hand side with `LoopedRungeKutta(Dopri8)`, whose stages (a switch over
    the stage inputs) and sines run in inner loops) is inside a call XLA:CPU emits as one
    kernel. A scatter, a sort, a custom call
    or an Eigen matrix product in a loop would leave it a while of separate kernels (the
    lanes=4 case fails with one scatter back)."""
    qdot0 = jnp.array([[1.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.5, 0.0, 0.0]])  # straight ahead: x = v t
    extra = dict(scalarize=True, solver=js.LoopedRungeKutta(diffrax.Dopri8())) if scalarize else {}
    traj, text = _compiled_chunk(
        monkeypatch, js.ChaplyginSleigh(), jnp.zeros((3, 3)), qdot0, t1=1.0, ts=jnp.linspace(0.0, 1.0, 5),
        model="nonholonomic", linear_solver="schur", lanes=lanes, **extra,
    )  # fmt: skip
    np.testing.assert_allclose(np.asarray(traj.q)[:, -1, 0], [1.0, 2.0, 0.5], rtol=0, atol=1e-9)
    assert _loops_outside_kernels(text) == []


@pytest.mark.skipif(not js.loop_kernels(), reason="loop kernels switched off (JAXSNAKE_LOOP_KERNELS)")
def test_the_thesis_pool_with_its_singularity_event_is_single_kernels(monkeypatch):
    """The thesis board (2.25) as the batch benchmark runs it (Schur solve, the event on
    det K, whose root find runs in a loop over the elements that hit): no while loop
    outside a single kernel. Oracle for the values: `simulate` of each element, 1e-12."""
    params = js.SnakeboardParams.thesis()
    q0, qdot0, _ = js.initial_state_from_momenta(params, phi=0.3)
    q0s, qdot0s = jnp.stack([q0, q0]), jnp.stack([qdot0, 1.1 * qdot0])
    kw = dict(t1=0.2, ts=jnp.linspace(0.0, 0.2, 3), rtol=1e-8, atol=1e-8, linear_solver="schur")
    traj, text = _compiled_chunk(monkeypatch, params, q0s, qdot0s, **kw)
    assert _loops_outside_kernels(text) == []
    for i in range(2):
        single = js.simulate(params, q0s[i], qdot0s[i], **kw)
        np.testing.assert_allclose(np.asarray(traj.q[i]), np.asarray(single.q), rtol=0, atol=1e-12)


def test_the_import_warns_where_xla_flags_select_the_older_emitter():
    """Oracles: the flag strings as XLA reads them (`=false` or `=0` switches the fusion
    emitters off, a bare flag or `=true` on, the last occurrence counts), and a fresh
    `import jaxsnake` under such `XLA_FLAGS`, whose stderr must carry the warning once (the
    older emitter can deadlock XLA:CPU's pool on batched LAPACK calls, `jaxsnake._xla`)."""
    import subprocess
    import sys

    off = "--xla_cpu_use_fusion_emitters=false"
    assert _xla.elemental_emitter(off)
    assert _xla.elemental_emitter("--xla_force_host_platform_device_count=2 --xla_cpu_use_fusion_emitters=0")
    assert _xla.elemental_emitter(f"--xla_cpu_use_fusion_emitters {off}")
    for on in (None, "", "--xla_cpu_use_fusion_emitters", "--xla_cpu_use_fusion_emitters=true"):
        assert not _xla.elemental_emitter(on)
    assert not _xla.elemental_emitter(f"{off} --xla_cpu_use_fusion_emitters=true")
    env = dict(os.environ, XLA_FLAGS=off, JAX_PLATFORMS="cpu")
    proc = subprocess.run(
        [sys.executable, "-c", "import jaxsnake"], env=env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.count("RuntimeWarning: " + _xla.EMITTER_WARNING) == 1, proc.stderr
