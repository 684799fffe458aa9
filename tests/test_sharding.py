"""simulate_batch sharded over two (forced) host CPU devices: the oracle is the same
batch on one device; the results must be identical (≤ 1e-12)."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

SCRIPT = textwrap.dedent(
    """
    import json
    import jax, jax.numpy as jnp, numpy as np
    import jaxsnake as js
    from jaxsnake.simulation._batch import _make_mesh

    params = js.SnakeboardParams.thesis()
    states = jax.jit(jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2]))
    q0, qdot0 = states(jnp.array([0.2, -0.3, 0.35, 0.1, -0.25]), jnp.array([0.0, 0.15, -0.2, 0.3, 0.05]))
    kw = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 6), rtol=1e-8, atol=1e-8, linear_solver="schur",
              chunk_size=4, cost_hint="speed", progress=False)
    two = js.simulate_batch(params, q0, qdot0, **kw)
    one = js.simulate_batch(params, q0, qdot0, devices=jax.devices()[:1], **kw)
    diffs = [float(np.nanmax(np.abs(np.asarray(a, float) - np.asarray(b, float))))
             for a, b in zip(jax.tree.leaves(two), jax.tree.leaves(one))]
    nan_match = all(bool(np.array_equal(np.isnan(np.asarray(a, float)), np.isnan(np.asarray(b, float))))
                    for a, b in zip(jax.tree.leaves(two), jax.tree.leaves(one)))
    print(json.dumps(dict(devices=len(jax.devices()), mesh=int(_make_mesh(None).devices.size),
                          max_diff=max(diffs), nan_match=nan_match, shape=list(two.q.shape),
                          status=np.asarray(two.status).tolist())))
    """
)


def test_two_host_devices_give_the_one_device_result():
    """Oracle: the same batch on one device. With XLA_FLAGS forcing two host devices,
    the default mesh spans both, each chunk (4 trajectories, the second padded) is
    split 2 + 2, and every leaf agrees with the one-device run to 1e-12."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result["devices"] == 2
    assert result["mesh"] == 2
    assert result["shape"] == [5, 6, 7]
    assert result["status"] == [0, 0, 0, 0, 0]
    assert result["nan_match"]
    assert result["max_diff"] <= 1e-12


MULTI = textwrap.dedent(
    """
    import json, sys
    import jax
    if sys.argv[2] != "single":
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
        jax.distributed.initialize(sys.argv[1], num_processes=2, process_id=int(sys.argv[2]))
    import jax.numpy as jnp, numpy as np
    import jaxsnake as js

    params = js.SnakeboardParams.thesis()
    states = jax.jit(jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2]))
    with jax.default_device(jax.local_devices()[0]):
        q0, qdot0 = states(jnp.array([0.2, -0.3, 0.35, 0.1, -0.25]), jnp.array([0.0, 0.15, -0.2, 0.3, 0.05]))
    kw = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 6), rtol=1e-8, atol=1e-8, linear_solver="schur",
              chunk_size=4, progress=False)
    traj = js.simulate_batch(params, np.asarray(q0), np.asarray(qdot0), **kw)
    print(json.dumps(dict(devices=len(jax.devices()), local=len(jax.local_devices()),
                          q=np.asarray(traj.q).tolist(), t_stop=np.asarray(traj.t_stop).tolist())))
    """
)


@pytest.mark.slow
def test_two_processes_after_distributed_initialize_give_the_one_device_result():
    """Oracle: the same batch in one process on one device. Two processes (one CPU
    device each, gloo collectives) joined by `jax.distributed.initialize` form a
    two-device mesh; each gets the whole batch back, equal to the single run to 1e-12."""
    port = 20000 + os.getpid() % 20000
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    env.pop("XLA_FLAGS", None)
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", MULTI, f"localhost:{port}", rank],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for rank in ("0", "1", "single")
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    for p, (_, err) in zip(procs, outs, strict=True):
        assert p.returncode == 0, err[-3000:]
    *multi, single = [json.loads(out.strip().splitlines()[-1]) for out, _ in outs]
    assert single["devices"] == 1
    for r in multi:
        assert r["devices"] == 2 and r["local"] == 1
        np.testing.assert_allclose(np.asarray(r["q"]), np.asarray(single["q"]), rtol=0, atol=1e-12)
        np.testing.assert_allclose(r["t_stop"], single["t_stop"], rtol=0, atol=1e-12)
