"""simulate_batch: element i of a batch equals `simulate` on element i (the oracle is
the one-at-a-time, un-vmapped, un-sharded simulation), across chunks, orderings and
mixed batches over parameters and gait parameters."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js

TS = jnp.linspace(0.0, 1.0, 6)
KW = dict(t1=1.0, ts=TS, rtol=1e-8, atol=1e-8)
IDENTITY = 1e-12


def _assert_same(batched, single, i):
    """Every array leaf of element i of `batched` equals `single` within 1e-12."""
    b_leaves = jax.tree.leaves(jax.tree.map(lambda x: x[i], batched))
    s_leaves = jax.tree.leaves(single)
    assert len(b_leaves) == len(s_leaves)
    for b, s in zip(b_leaves, s_leaves, strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(s), rtol=0, atol=IDENTITY, equal_nan=True)


@pytest.fixture(scope="module")
def thesis_states():
    params = js.SnakeboardParams.thesis()
    states = jax.jit(jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2]))
    # the last one runs into φ = π/3 (from above), where (2.27) is singular, and stops
    q0, qdot0 = states(jnp.array([0.2, -0.3, 0.35, 1.1]), jnp.array([0.0, 0.15, -0.2, -1.0]))
    return params, q0, qdot0


def test_batch_over_states_parameters_and_gait_equals_single_runs_across_chunks(thesis_states):
    """Oracle: `simulate` element by element. The extended model with sinusoidal
    torques, batched at once over initial states, board parameters (m, r) and gait
    parameters, in the order of a `cost_hint` (one element alone as the costly tail,
    the others in a chunk of three): every leaf of every element agrees to 1e-12, also for the
    element that stops at the singular set φ = π/3 while the others run on."""
    _, q0, qdot0 = thesis_states
    ms, rs = jnp.array([3.0, 2.5, 3.5, 3.0]), jnp.array([0.5, 0.55, 0.45, 0.5])
    params = js.SnakeboardParams(m=ms, r=rs, J0=jnp.ones(4), J1=jnp.ones(4))
    amplitude = jnp.array([[0.2, 0.1], [0.1, 0.3], [0.3, 0.2], [0.0, 0.0]])
    omega = jnp.array([[1.0, 1.0], [2.0, 1.0], [1.0, 1.5], [1.0, 1.0]])
    phase = jnp.array([[0.0, 1.5], [0.0, 0.0], [0.3, 1.0], [0.0, 0.0]])
    inputs = js.Torque(js.SinusoidalGait(amplitude, omega, phase))
    batch = js.simulate_batch(
        params,
        q0,
        qdot0,
        control=inputs,
        batch=("system", "q0", "qdot0", "inputs"),
        chunk_size=3,
        # element 2 (hint > 100 × median) runs alone; the stopping element 3 shares a chunk
        cost_hint=np.array([3.0, 2.0, 1000.0, 4.0]),
        progress=False,
        **KW,
    )
    assert batch.q.shape == (4, TS.shape[0], 7)
    assert batch.ts.shape == (4, TS.shape[0])
    np.testing.assert_array_equal(np.asarray(batch.status), [0, 0, 0, 1])
    assert float(batch.t_stop[3]) < 1.0
    assert abs(float(batch.q_final[3, 4]) - np.pi / 3) < 1e-3
    for i in range(4):
        p_i = js.SnakeboardParams(m=ms[i], r=rs[i], J0=1.0, J1=1.0)
        u_i = js.Torque(js.SinusoidalGait(amplitude[i], omega[i], phase[i]))
        single = js.simulate(p_i, q0[i], qdot0[i], control=u_i, **KW)
        _assert_same(batch, single, i)


@pytest.mark.slow
def test_mixed_batch_over_parameters_and_gait_parameters_equals_single_runs():
    """Oracle: `simulate` element by element. A nonholonomic board with prescribed
    sinusoidal shape, batched over the physical parameters and the gait parameters
    at once (shared initial state): every leaf agrees to 1e-12."""
    ms, J0s = jnp.array([1.0, 1.3, 0.8]), jnp.array([0.3, 0.25, 0.35])
    ones = jnp.ones(3)
    params = js.SnakeboardParams(m=ms, r=ones, J0=J0s, J1=0.05 * ones, J=0.6 * ones)
    amplitude = jnp.array([[1.0, 0.5], [1.5, 0.3], [0.5, 0.8]])
    omega = jnp.array([[1.0, 1.0], [2.0, 1.0], [1.0, 1.5]])
    phase = jnp.array([[0.0, 1.5], [0.0, 0.0], [0.3, 1.0]])
    gait = js.SinusoidalGait(amplitude, omega, phase)
    inputs = js.PrescribedShape(gait)
    q0, qdot0 = jnp.zeros(5), jnp.zeros(5)
    kw = dict(KW, model="nonholonomic")
    batch = js.simulate_batch(
        params, q0, qdot0, control=inputs, batch=("system", "inputs"), chunk_size=2, progress=False, **kw
    )
    assert batch.torques.shape == (3, TS.shape[0], 2)
    for i in range(3):
        p_i = js.SnakeboardParams(m=ms[i], r=1.0, J0=J0s[i], J1=0.05, J=0.6)
        g_i = js.PrescribedShape(js.SinusoidalGait(amplitude[i], omega[i], phase[i]))
        single = js.simulate(p_i, q0, qdot0, control=g_i, **kw)
        _assert_same(batch, single, i)
        # and the prescribed shape is followed: ψ(t) = a sin(ω t + δ) (closed form)
        psi = amplitude[i, 0] * jnp.sin(omega[i, 0] * TS + phase[i, 0])
        np.testing.assert_allclose(batch.coordinate("psi")[i], psi, atol=1e-9)


def test_batch_rejects_inconsistent_input(thesis_states):
    """Oracle: the documented ValueErrors (no integration runs)."""
    params, q0, qdot0 = thesis_states
    q0, qdot0 = q0[:3], qdot0[:3]
    with pytest.raises(ValueError, match="disagree on the batch size"):
        js.simulate_batch(params, q0, qdot0[:2], progress=False, **KW)
    with pytest.raises(ValueError, match="batch names arguments"):
        js.simulate_batch(params, q0, qdot0, batch=("q0", "speed"), progress=False, **KW)
    with pytest.raises(ValueError, match="nothing is batched"):
        js.simulate_batch(params, q0[0], qdot0[0], progress=False, **KW)
    with pytest.raises(ValueError, match="chunk_size"):
        js.simulate_batch(params, q0, qdot0, chunk_size=0, progress=False, **KW)
    with pytest.raises(ValueError, match="cost_hint"):
        js.simulate_batch(params, q0, qdot0, cost_hint=np.ones(2), progress=False, **KW)
    with pytest.raises(ValueError, match="progress_meter"):
        js.simulate_batch(params, q0, qdot0, progress=False, progress_meter=None, **KW)
    bad = qdot0.at[1, 0].set(jnp.nan)
    with pytest.raises(ValueError, match="batch element 1"):
        js.simulate_batch(params, q0, bad, progress=False, **KW)
    # φ = π/3: the thesis's 7 × 7 matrix (2.27) is singular (4 m r² = 4 J₀ sin²φ)
    singular = q0.at[2, 4].set(jnp.pi / 3)
    with pytest.raises(ValueError, match=r"singular.*batch element 2"):
        js.simulate_batch(params, singular, qdot0, progress=False, **KW)
