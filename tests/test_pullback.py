"""The adjoint rule of the Lagrange–d'Alembert solve (`lagrange_dalembert(reverse_rule=True)`).

Oracle: a second formulation, reverse-mode autodiff of the same solve's arithmetic
(`reverse_rule=False`): the pullbacks agree to 1e-12 relative, with respect to every input
at once (the system's parameters, q, q̇, the force, the prescribed accelerations and the
stabilisation), and the values to round-off.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

import jaxsnake as js
from jaxsnake import mechanics
from jaxsnake.systems import input_matrix

RNG = np.random.default_rng(7)
STATE = jnp.asarray(RNG.normal(size=5)), jnp.asarray(RNG.normal(size=5))
B = jnp.asarray(input_matrix(js.Snakeboard(js.SnakeboardParams.thesis())))


def _snakeboard_solve(model, solve, reverse_rule):
    """(q̈, multipliers) as a function of every input that can carry a derivative."""

    def fn(x):
        params, q, qdot, force, sddot, alpha = x
        system = js.Snakeboard(params)
        if model == "extended":  # L₁ (2.8), a closure over the system: no constraint forms
            n = 5
            L = mechanics.extended_lagrangian(system.lagrangian, system.constraint_forms, n)
            Q, Qdot = jnp.concatenate([q, qdot[:2]]), jnp.concatenate([qdot, q[:2]])
            return mechanics.lagrange_dalembert(
                L, None, Q, Qdot, jnp.concatenate([force, jnp.zeros(2)]), check=False,
                solve=solve, reverse_rule=reverse_rule,
            )  # fmt: skip
        prescribed = (B.T, sddot) if model == "shape" else None
        return mechanics.lagrange_dalembert(
            system.lagrangian, system.constraint_forms, q, qdot, None if model == "shape" else force,
            stabilization=alpha, prescribed=prescribed, check=False, solve=solve, reverse_rule=reverse_rule,
        )  # fmt: skip

    return fn


SOLVES = {
    "lu": None,
    "schur": lambda K, rhs: mechanics.block_solve(K, rhs, 5),
    "pivoted": mechanics.pivoted_solve,
}
INPUTS = (
    js.SnakeboardParams.thesis(),
    *STATE,
    jnp.asarray(RNG.normal(size=5)),
    jnp.asarray(RNG.normal(size=2)),
    jnp.asarray(0.7),
)


@pytest.mark.parametrize(
    ("model", "solve"), [("shape", "schur"), ("shape", "lu"), ("shape", "pivoted"), ("extended", "schur")]
)
def test_pullback_equals_autodiff_of_the_solve(model, solve):
    """For a prescribed shape (the constraint forms and the rows Bᵀq̈ = s̈, with each
    linear solve; "pivoted" transposes its own elementwise factors) and for L₁ with torques
    and no constraint forms (the closure case, whose parameters reach the rule only by
    closure conversion): the pullbacks of three random cotangents equal autodiff's."""
    with_rule = _snakeboard_solve(model, SOLVES[solve], True)
    plain = _snakeboard_solve(model, SOLVES[solve], False)

    @jax.jit
    def both(x, cts):  # one compilation per case
        (values, pullback), (want_values, want_pullback) = jax.vjp(with_rule, x), jax.vjp(plain, x)
        return values, want_values, jax.vmap(pullback)(cts), jax.vmap(want_pullback)(cts)

    shapes = jax.eval_shape(plain, INPUTS)
    cts = tuple(jnp.asarray(RNG.normal(size=(3, *s.shape))) for s in shapes)
    values, want_values, got, want = both(INPUTS, cts)
    for v, w in zip(values, want_values, strict=True):  # one program, fused two ways: round-off apart
        np.testing.assert_allclose(v, w, rtol=1e-14, atol=1e-14)
    for i in range(3):
        g, _ = ravel_pytree(jax.tree.map(lambda a, i=i: a[i], got))
        w, _ = ravel_pytree(jax.tree.map(lambda a, i=i: a[i], want))
        # every input carries signal (those a model does not read give zeros in both)
        assert np.count_nonzero(np.asarray(w)) >= 8
        np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12 * float(jnp.linalg.norm(w)))


def test_forward_mode_through_the_rule_is_refused():
    """The rule defines reverse mode only (what the checkpointed adjoint, its one user in
    `simulate`, admits anyway): `jax.jvp` through it raises instead of returning a number."""
    fn = _snakeboard_solve("shape", SOLVES["schur"], True)
    with pytest.raises(TypeError, match="forward-mode"):
        jax.jit(lambda q: jax.jvp(lambda q_: fn((INPUTS[0], q_, *INPUTS[2:]))[0], (q,), (jnp.ones(5),)))(
            INPUTS[1]
        )
