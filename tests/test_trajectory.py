"""jaxsnake.Trajectory: its derived quantities against closed forms, and the stop mask."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import constraints_22_23, mass_matrix_227, momenta_231_237

import jaxsnake as js
from jaxsnake.simulation import mask_after_stop

TS = jnp.linspace(0.0, 10.0, 501)  # the compiled configuration of tests/test_simulate.py


@pytest.fixture(scope="module")
def runs():
    params = js.SnakeboardParams.thesis()
    q0, qdot0, _ = js.initial_state_from_momenta(params, c1=0.5, c2=-0.3, c4=0.8, c6=0.2, c7=-0.4, phi=0.3)
    full = js.simulate(params, q0, qdot0, t1=10.0, ts=TS)
    zero = dict(c1=0.0, c2=0.0, c4=0.0, c6=0.0, c7=0.0)
    q0, qdot0, _ = js.initial_state_from_momenta(params, phi=0.9, phidot=0.5, **zero)
    stopped = js.simulate(params, q0, qdot0, t1=10.0, ts=TS)
    return full, stopped


def test_derived_quantities_equal_closed_forms(runs):
    """Oracles: E = ½ q̇ᵀ a q̇ with the hand-typed a of (2.27) (= H (2.28)); (G₁, G₂) of
    (2.2)–(2.3); the cyclic momenta p₁, p₂, p₄, p₆, p₇ of (2.31)–(2.35) — each evaluated
    in NumPy on the trajectory's own (q, q̇), agreeing to ≤ 1e-12. The c's chosen here
    (0.5, −0.3, 0.8, 0.2, −0.4) are what the conserved ones come out as (≤ 1e-8)."""
    traj = runs[0]
    q, qdot = np.asarray(traj.q), np.asarray(traj.qdot)
    E = np.array(
        [0.5 * v @ mass_matrix_227(3.0, 0.5, 1.0, 1.0, x[2], x[4]) @ v for x, v in zip(q, qdot, strict=True)]
    )
    np.testing.assert_allclose(traj.energy(), E, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        traj.constraint_values(), np.stack(constraints_22_23(0.5, q, qdot), -1), atol=1e-12
    )
    p = momenta_231_237(3.0, 0.5, 1.0, 1.0, q, qdot)
    np.testing.assert_allclose(traj.cyclic_momenta(), p[:, [0, 1, 3, 5, 6]], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(traj.p, p, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        traj.cyclic_momenta(), np.tile([0.5, -0.3, 0.8, 0.2, -0.4], (501, 1)), atol=1e-8
    )


def test_names_and_coordinate_access(runs):
    """Oracle: the coordinate order (2.9) (x, y, θ, ψ, φ, λ₁, λ₂); `coordinate` picks that
    column and `shape` the inputs (ψ, φ); φ(0) is the initial 0.3 rad. Unknown names raise."""
    traj = runs[0]
    assert traj.coordinate_names == ("x", "y", "theta", "psi", "phi", "lambda1", "lambda2")
    for i, name in enumerate(traj.coordinate_names):
        np.testing.assert_array_equal(traj.coordinate(name), np.asarray(traj.q)[:, i])
    np.testing.assert_array_equal(traj.shape(), np.asarray(traj.q)[:, [3, 4]])
    assert float(traj.coordinate("phi")[0]) == pytest.approx(0.3, abs=1e-15)
    assert traj.status_name == "success" and float(traj.t_stop) == 10.0 and bool(np.all(traj.valid))
    with pytest.raises(ValueError, match="no coordinate 'alpha'"):
        traj.coordinate("alpha")


def test_stopped_trajectory_is_masked(runs):
    """Oracle: with all c's = 0 only φ moves, φ = 0.9 + 0.5 t, until det a = 0 at φ = 60°
    (t* = (π/3 − 0.9)/0.5); E = J₁φ̇² = 0.25 J there. Rows after `t_stop` are NaN and
    `valid` is False; `q_final` is the state at the stop (φ = π/3 to 1e-6)."""
    traj = runs[1]
    t_star = (np.pi / 3 - 0.9) / 0.5
    assert traj.status_name == js.STATUS_NAMES[1] == "singular_mass_matrix"
    assert int(traj.status) == 1 and abs(float(traj.t_stop) - t_star) < 1e-6
    valid = np.asarray(traj.valid)
    assert valid.sum() == int(np.floor(t_star / 0.02)) + 1
    E = np.asarray(traj.energy())
    np.testing.assert_allclose(E[valid], 0.25, rtol=1e-12)
    assert np.all(np.isnan(E[~valid])) and np.all(np.isnan(np.asarray(traj.qdot)[~valid]))
    assert abs(float(traj.q_final[4]) - np.pi / 3) < 1e-6
    np.testing.assert_allclose(traj.qdot_final, [0, 0, 0, 0, 0.5, 0, 0], atol=1e-12)


def test_trajectory_is_a_pytree_through_jit(runs):
    """Oracle: the closed-form energy E = J₁φ̇² = 0.25 J, computed from a Trajectory passed
    through `jax.jit` (a PyTree), with the static metadata kept."""
    traj = runs[1]
    out = jax.jit(lambda t: (t.energy(), t.model, t.formulation)[0])(traj)
    np.testing.assert_allclose(np.asarray(out)[np.asarray(traj.valid)], 0.25, rtol=1e-12)
    leaves, treedef = jax.tree_util.tree_flatten(traj)
    assert jax.tree_util.tree_unflatten(treedef, leaves).formulation == "lagrangian"


def test_mask_after_stop():
    """Oracle: rows with valid = False become NaN, the others are unchanged (by hand)."""
    x = jnp.arange(6.0).reshape(3, 2)
    out = np.asarray(mask_after_stop(x, jnp.array([True, True, False])))
    np.testing.assert_array_equal(out[:2], [[0.0, 1.0], [2.0, 3.0]])
    assert np.all(np.isnan(out[2]))
