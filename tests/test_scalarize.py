"""`jaxsnake.scalarize`: a function of small arrays as the scalar program of its entries.

Oracles: the function itself evaluated by JAX on arrays (the same values by a second
formulation, to round-off), its gradient likewise, the number of multiplications left
once the structural zeros fold (from the sparsity in closed form), and `simulate` /
`simulate_batch` with the option against the same runs without it and element by element.
"""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake.simulation import Dynamics
from jaxsnake.systems import as_system


def _many_primitives(x, A):
    """One use of each primitive family the interpreter handles (x (5,), A (3, 5))."""
    B = jnp.einsum("ij,kj->ik", A, A)  # dot_general
    C = jnp.einsum("bij,bjk->bik", A.reshape(3, 5, 1), A.reshape(3, 1, 5))  # batch dims
    idx = jnp.array([4, 0, 2])
    g = x[idx]  # gather with known indices
    s = jnp.zeros(5).at[jnp.array([1, 3])].add(x[:2])  # scatter-add, unique indices
    u = x.at[2].set(7.0) * x  # scatter
    p = jax.lax.pad(A, 0.5, ((1, -1, 1), (0, 2, 0)))  # pad, negative and interior
    parts = jnp.split(x, [2])
    stacked = jnp.stack([x, x[::-1]])
    r = jnp.sum(A, axis=0) + jnp.max(A, axis=1).sum() + jnp.min(A) + jnp.prod(A[0])
    am = jnp.argmax(x) + jnp.argmin(A, axis=1).sum()
    w = jnp.where(x > 0.1, jnp.sin(x), jnp.exp(-x)) ** 2 / (1.0 + jnp.sqrt(jnp.abs(x)))
    n = jnp.linalg.norm(A, axis=-1)
    t = jnp.transpose(C, (2, 0, 1)).reshape(-1)[::7]
    iota = jnp.arange(5.0) * x[0]
    return (
        B.sum() + C.sum(), g, s, u, p, parts[1].sum() * parts[0], stacked[1], r, am.astype(x.dtype),
        w, n, t, iota, jnp.cos(A[1:, ::2]).T,
    )  # fmt: skip


def _inputs(seed=0):
    rng = np.random.default_rng(seed)
    return jnp.asarray(rng.normal(size=5)), jnp.asarray(rng.normal(size=(3, 5)))


def test_every_primitive_family_equals_the_array_program():
    """Oracle: the same function evaluated on arrays by JAX (eagerly and under jit), to
    1e-14 relative (sums may be taken in another order)."""
    x, A = _inputs()
    want = _many_primitives(x, A)
    for got in (js.scalarize(_many_primitives)(x, A), jax.jit(js.scalarize(_many_primitives))(x, A)):
        for w, g in zip(want, got, strict=True):
            assert g.shape == w.shape and g.dtype == w.dtype
            np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-14, atol=1e-14)


def test_gradients_and_vmap_pass_through_the_scalar_program():
    """Oracle: `jax.grad` of the array program, to 1e-13; and `vmap` of the scalar program
    equals the array program row by row."""
    x, A = _inputs(1)

    def loss(f):
        return lambda x, A: sum(jnp.sum(jnp.sin(o)) for o in f(x, A))

    want = jax.grad(loss(_many_primitives), argnums=(0, 1))(x, A)
    got = jax.grad(loss(js.scalarize(_many_primitives)), argnums=(0, 1))(x, A)
    for w, g in zip(want, got, strict=True):
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-13, atol=1e-13)
    xs = jnp.stack([x, 2 * x, -x])
    batched = jax.vmap(js.scalarize(_many_primitives), in_axes=(0, None))(xs, A)
    for i in range(3):
        for w, g in zip(_many_primitives(xs[i], A), batched, strict=True):
            np.testing.assert_allclose(np.asarray(g[i]), np.asarray(w), rtol=1e-14, atol=1e-14)


def test_structural_zeros_fold_at_trace_time():
    """Oracle: the sparsity in closed form. diag(x) @ x has n nonzero products and no
    sums of them: the scalar program has exactly n multiplications and no additions
    (the array program does n² of each inside its dot)."""
    n = 6
    jaxpr = jax.make_jaxpr(js.scalarize(lambda x: jnp.diag(x) @ x))(jnp.arange(1.0, n + 1))
    names = [e.primitive.name for e in jaxpr.jaxpr.eqns]
    assert names.count("mul") == n
    assert names.count("add") == names.count("add_any") == 0
    np.testing.assert_allclose(
        js.scalarize(lambda x: jnp.diag(x) @ x)(jnp.arange(1.0, n + 1)), jnp.arange(1.0, n + 1) ** 2
    )


def test_each_sine_and_cosine_is_computed_once_in_the_compiled_program():
    """Oracle: the closed form (2.25), whose right-hand side needs the sines and cosines of
    three angles, θ + φ, θ − φ and φ, hence by the addition theorems those of two, θ and φ.
    XLA's fusion copies an elementwise producer into each fusion that reads it (the array
    program compiles to 8 sines and 7 cosines); the scalar program's compiled right-hand
    side holds exactly 2 of each, and its values still equal the array program's (1e-13)."""
    system = as_system(js.SnakeboardParams.thesis())
    args = (system, None, jnp.asarray(1.0))
    y = jnp.asarray(np.random.default_rng(4).uniform(-0.5, 0.5, 14))
    scalar = jax.jit(lambda y: Dynamics("extended", "lagrangian", "schur", scalarize=True)(0.3, y, args))
    text = scalar.lower(y).compile().as_text()
    assert (text.count(" sine("), text.count(" cosine(")) == (2, 2)
    want = Dynamics("extended", "lagrangian", "schur")(0.3, y, args)
    np.testing.assert_allclose(np.asarray(scalar(y)), np.asarray(want), rtol=1e-13, atol=1e-13)


def _trigonometry(f, x):
    """(sines, cosines) in f's compiled scalar program, and its value at x."""
    g = jax.jit(js.scalarize(f))
    text = g.lower(x).compile().as_text()
    return (text.count(" sine("), text.count(" cosine(")), g(x)


def test_sums_of_angles_are_expanded_only_where_that_leaves_fewer_angles():
    """Oracles: NumPy's sin and cos of the same sums (1e-15), and the count of angles the
    addition theorems leave, worked out by hand: sin(a + b) alone keeps its one angle (the
    theorems would need two); with cos(a − b) and sin b beside it, 3 angles become 2 (a, b);
    a sum of three, sin(a + b + c) with sin a, sin b, sin c, becomes the 3 of a, b, c (not
    4); sin(a + b) beside sin(a + c) and sin b, 3 angles, stays at 3 whichever is expanded;
    sin(sin a + b) is a sum of sin a and b, not of a and b, and is left as it is. The
    derivative through the identities: d/da of the second case is cos 2a."""
    x = jnp.array([0.3, -1.1, 2.4])
    a, b, c = np.asarray(x)
    cases = [
        (lambda x: jnp.sin(x[0] + x[1]), np.sin(a + b), (1, 0)),
        (lambda x: jnp.sin(x[0] + x[1]) * jnp.cos(x[0] - x[1]) + jnp.sin(x[1]),
         np.sin(a + b) * np.cos(a - b) + np.sin(b), (2, 2)),
        (lambda x: jnp.sin(x[0] + x[1] + x[2]) + jnp.sin(x[0]) + jnp.sin(x[1]) + jnp.sin(x[2]),
         np.sin(a + b + c) + np.sin(a) + np.sin(b) + np.sin(c), (3, 3)),
        (lambda x: jnp.sin(x[0] + x[1]) + jnp.sin(x[0] + x[2]) + jnp.sin(x[1]),
         np.sin(a + b) + np.sin(a + c) + np.sin(b), (3, 0)),
        # sin(sin a + b) is not a sum of a and b: 3 angles, none expanded
        (lambda x: jnp.sin(jnp.sin(x[0]) + x[1]) + jnp.sin(x[1]),
         np.sin(np.sin(a) + b) + np.sin(b), (3, 0)),
    ]  # fmt: skip
    for f, want, counts in cases:
        got_counts, got = _trigonometry(f, x)
        assert got_counts[0] == counts[0] and got_counts[1] in (0, counts[1])
        np.testing.assert_allclose(float(got), want, rtol=1e-15, atol=1e-15)
    grad = jax.grad(js.scalarize(lambda x: jnp.sin(x[0] + x[1]) * jnp.cos(x[0] - x[1]) + jnp.sin(x[1])))(x)
    np.testing.assert_allclose(float(grad[0]), np.cos(2 * a), rtol=1e-14)


def test_control_flow_and_run_time_indices_are_refused():
    """Oracle: the documented NotImplementedError, naming the cause."""
    with pytest.raises(NotImplementedError, match="'cond'"):
        js.scalarize(lambda x: jax.lax.cond(x[0] > 0, jnp.sin, jnp.cos, x))(jnp.ones(2))
    with pytest.raises(NotImplementedError, match="known only at run time"):
        js.scalarize(lambda x, i: x[i])(jnp.ones(3), jnp.asarray(1))


def _drive():
    return js.PrescribedShape(js.drive_gait())


@pytest.mark.parametrize(
    "model, formulation, control",
    [
        ("extended", "lagrangian", None),
        ("extended", "hamiltonian", None),
        ("nonholonomic", "lagrangian", "drive"),
    ],
)
def test_right_hand_sides_equal_the_array_program(model, formulation, control):
    """Oracle: `Dynamics` on arrays. The thesis board's right-hand side in each model and
    formulation (the nonholonomic one under the drive gait, a prescribed shape) at random
    states, and the singularity indicators there, agree to 1e-13 relative."""
    params = js.SnakeboardParams.thesis()
    system = as_system(params)
    N = 7 if model == "extended" else 5
    rng = np.random.default_rng(2)
    ys = jnp.asarray(rng.uniform(-0.5, 0.5, size=(4, 2 * N)))
    ctrl = _drive() if control == "drive" else None
    args = (system, ctrl, jnp.asarray(1.0))
    arrays = Dynamics(model, formulation, "schur")
    scalar = Dynamics(model, formulation, "schur", scalarize=True)
    for y in ys:
        want, got = arrays(0.3, y, args), scalar(0.3, y, args)
        np.testing.assert_allclose(
            np.asarray(got), np.asarray(want), rtol=1e-13, atol=1e-13 * float(jnp.max(jnp.abs(want)))
        )
        w = js.simulation.singularity_indicators(system, y[:N], "schur")
        g = js.simulation.singularity_indicators(system, y[:N], "schur", True)
        np.testing.assert_allclose(np.asarray(g), np.asarray(w), rtol=1e-13, atol=1e-15)


KW = dict(t1=1.0, ts=jnp.linspace(0.0, 1.0, 5), rtol=1e-8, atol=1e-8, linear_solver="schur")


def test_simulate_and_the_batch_with_scalarize_equal_the_array_runs():
    """Oracles: the same `simulate` without the option (the step sequence may part at a
    borderline accept, so 1e-9, as the pool tests allow), and the batch with the option
    equals `simulate` with it element by element to 1e-12 at the output times. Four
    thesis boards on two lanes, one of them stopping at its step budget: its stop time
    is a sum of adaptive steps, whose sizes carry the round-off of the error estimate
    times 1/tol = 1e8 (the pool's loop kernel rounds sin and cos differently from
    `simulate`'s kernels): with the addition theorems of `scalarize` its stop times differ
    by 7e-10 (2026-12-21; 1e-9 on the final values held before them), so its final values
    agree to 1e-8."""
    params = js.SnakeboardParams.thesis()
    states = jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2])
    q0, qdot0 = states(jnp.array([0.2, -0.3, 0.08, 0.35]), jnp.array([0.0, 0.15, 0.3, -0.2]))
    kw = dict(KW, max_steps=20, solver=diffrax.Tsit5())
    batch = js.simulate_batch(params, q0, qdot0, lanes=2, progress=False, scalarize=True, **kw)
    statuses = []
    for i in range(4):
        single = js.simulate(params, q0[i], qdot0[i], scalarize=True, **kw)
        arrays = js.simulate(params, q0[i], qdot0[i], **kw)
        statuses.append(int(single.status))
        assert int(arrays.status) == int(single.status) == int(batch.status[i])
        np.testing.assert_allclose(np.asarray(single.q), np.asarray(arrays.q), rtol=0, atol=1e-9)
        at_budget = int(single.status) == 3
        element = jax.tree_util.tree_leaves_with_path(jax.tree.map(lambda x: x[i], batch))
        for (path, b), s in zip(element, jax.tree.leaves(single), strict=True):
            final = at_budget and jax.tree_util.keystr(path) in FINAL
            tol = 1e-8 if final else 1e-12
            np.testing.assert_allclose(np.asarray(b), np.asarray(s), rtol=0, atol=tol, equal_nan=True)
    assert statuses == [0, 0, 3, 0]


FINAL = (".t_stop", ".q_final", ".qdot_final", ".p_final")


def test_scalarize_rejects_a_non_bool_and_the_lu_solve():
    """Oracle: the documented ValueErrors of `SimulationOptions`."""
    params = js.SnakeboardParams.thesis()
    q0, qdot0 = js.initial_state_from_momenta(params, phi=0.2)[:2]
    with pytest.raises(ValueError, match="scalarize must be True or False"):
        js.simulate(params, q0, qdot0, t1=1.0, scalarize="yes", linear_solver="schur")
    with pytest.raises(ValueError, match="needs linear_solver='schur'"):
        js.simulate(params, q0, qdot0, t1=1.0, scalarize=True)
