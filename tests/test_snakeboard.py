"""jaxsnake.systems (snakeboard): parameters, L (2.6), G (2.2)–(2.3), L₁ (2.8), initial states."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from _closed_forms import constraints_22_23, det_mass_matrix, momenta_231_237, velocities_238_242

import jaxsnake as js
from jaxsnake.mechanics import mass_matrix


def test_thesis_preset_warns_physicality():
    """Oracle: (2.25) gives I = m r² = 0.75 < J₀ = 1, so I·J₀ − J₀² < 0 and L (2.6) is
    indefinite: a PhysicalityWarning that says why. The realistic and gait-study boards
    (I > J₀) give none. The thesis board still works: its values are (2.25)."""
    with pytest.warns(js.PhysicalityWarning, match="not positive definite"):
        p = js.SnakeboardParams.thesis()
    assert (float(p.m), float(p.r), float(p.J0), float(p.J1)) == (3.0, 0.5, 1.0, 1.0)
    assert float(p.inertia) == pytest.approx(0.75, abs=1e-15)
    with warnings.catch_warnings():
        warnings.simplefilter("error", js.PhysicalityWarning)
        real = js.SnakeboardParams.realistic()
        js.SnakeboardParams.gait_study()
    # I = J + J0 + 2 J1 (REFERENCE.md) = 0.06 + 0.167 + 0.00334.
    assert float(real.inertia) == pytest.approx(0.06 + 0.167 + 2 * 0.00167, abs=1e-15)


@pytest.mark.parametrize("field", ["m", "r", "J0", "J1", "J"])
@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf])
def test_params_reject_bad_values_naming_the_field(field, bad):
    """Oracle: the message names the offending field (`SnakeboardParams.<field>`)."""
    values = dict(m=3.0, r=0.5, J0=1.0, J1=1.0, J=0.5)
    values[field] = bad
    with pytest.raises(ValueError, match=rf"SnakeboardParams\.{field} must be"):
        js.SnakeboardParams(**values)


def test_lagrangian_and_constraints_closed_forms():
    """Oracles: L (2.6) with I = m r², L with a board inertia J (I = J + J₀ + 2J₁, REFERENCE.md),
    G₁, G₂ (2.2)–(2.3) and L₁ (2.8) = L + λ̇₁G₁ + λ̇₂G₂, typed by hand, at a random state."""
    rng = np.random.default_rng(3)
    q, qdot = rng.normal(size=7), rng.normal(size=7)
    m, r, J0, J1 = 3.0, 0.5, 1.0, 1.0
    xd, yd, thd, psd, phd, l1d, l2d = qdot
    L = 0.5 * m * (xd**2 + yd**2) + 0.5 * m * r**2 * thd**2 + 0.5 * J0 * psd**2 + J0 * psd * thd + J1 * phd**2
    board = js.Snakeboard(js.SnakeboardParams.thesis())
    assert float(board.lagrangian(q[:5], qdot[:5])) == pytest.approx(L, rel=1e-14)
    G1, G2 = constraints_22_23(r, q, qdot)
    np.testing.assert_allclose(board.constraint_forms(q[:5]) @ qdot[:5], [G1, G2], rtol=1e-14)
    L1 = js.extended_lagrangian(js.SnakeboardParams.thesis())
    assert float(L1(q, qdot)) == pytest.approx(L + l1d * G1 + l2d * G2, rel=1e-13)
    J = 0.4
    real = js.Snakeboard(js.SnakeboardParams(m=m, r=r, J0=J0, J1=J1, J=J))
    L_J = L + 0.5 * (J + J0 + 2 * J1 - m * r**2) * thd**2
    assert float(real.lagrangian(q[:5], qdot[:5])) == pytest.approx(L_J, rel=1e-14)


def test_mass_matrix_determinant_closed_form():
    """Oracle: det a(φ) = 8 J₀J₁ cos²φ (m r² − J₀ sin²φ), derived symbolically from (2.27):
    6 at φ = 0 and 0 at φ = ±60° for (2.25); the kinetic energy of L has the eigenvalues of
    [[m r², J₀], [J₀, J₀]], one negative for (2.25)."""
    params = js.SnakeboardParams.thesis()
    L1 = js.extended_lagrangian(params)
    phis = jnp.linspace(-1.5, 1.5, 31)
    dets = jax.jit(
        jax.vmap(lambda ph: jnp.linalg.det(mass_matrix(L1, jnp.zeros(7).at[4].set(ph), jnp.zeros(7))))
    )(phis)
    np.testing.assert_allclose(
        dets, det_mass_matrix(3.0, 0.5, 1.0, 1.0, np.asarray(phis)), rtol=1e-10, atol=1e-12
    )
    assert abs(float(det_mass_matrix(3.0, 0.5, 1.0, 1.0, np.pi / 3))) < 1e-14
    board = js.Snakeboard(params)
    M5 = jax.jit(lambda q: mass_matrix(board.lagrangian, q, q))(jnp.zeros(5))
    eig = np.linalg.eigvalsh(np.asarray(M5))
    np.testing.assert_allclose(
        np.sort(eig), np.sort([3.0, 3.0, 2.0, *np.linalg.eigvalsh([[0.75, 1], [1, 1]])])
    )
    assert eig.min() < 0


def test_initial_state_from_momenta_matches_closed_forms():
    """Oracles: the velocities (2.38)–(2.42) ((2.42) with its sign corrected, see
    tests/_closed_forms.py) and the momenta (2.31)–(2.37): p₁, p₂, p₄, p₆, p₇ are the c's."""
    params = js.SnakeboardParams(m=2.0, r=0.8, J0=0.7, J1=0.3)
    c = (0.3, -0.7, 1.2, 0.4, -0.9)
    th, ph, thd, phd = 0.6, -0.45, 0.8, -1.1
    q, qdot, p = js.initial_state_from_momenta(
        params, c1=c[0], c2=c[1], c4=c[2], c6=c[3], c7=c[4], theta=th, phi=ph, thetadot=thd, phidot=phd, x=1.5
    )
    xd, yd, psd, l1d, l2d = velocities_238_242(2.0, 0.8, 0.7, c, th, ph, thd)
    np.testing.assert_allclose(qdot, [xd, yd, thd, psd, phd, l1d, l2d], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(q, [1.5, 0, th, 0, ph, 0, 0], atol=0)
    np.testing.assert_allclose(
        p, momenta_231_237(2.0, 0.8, 0.7, 0.3, np.asarray(q), np.asarray(qdot)), rtol=1e-12
    )
    np.testing.assert_allclose(np.asarray(p)[[0, 1, 3, 5, 6]], c, rtol=1e-12, atol=1e-14)


def test_initial_state_rejects_singular_and_nonfinite():
    """Oracle: (2.31)–(2.35) are singular where sin 2φ = 0 (the csc 2φ of (2.38)); NaN input
    is named."""
    params = js.SnakeboardParams(m=2.0, r=0.8, J0=0.7, J1=0.3)
    with pytest.raises(ValueError, match="singular"):
        js.initial_state_from_momenta(params, phi=0.0)
    with pytest.raises(ValueError, match="phidot"):
        js.initial_state_from_momenta(params, phidot=np.nan)


def test_kinematic_fields_span_constraint_distribution():
    """Oracle: W(q) X(q) = 0 for each kinematic field (they lie in ker W, (2.2)–(2.3)), and
    the rolling field vanishes at φ = 90° where W loses rank (cos φ = 0)."""
    board = js.Snakeboard(js.SnakeboardParams.realistic())
    rng = np.random.default_rng(5)
    for q in rng.uniform(-1.4, 1.4, (5, 5)):
        q = jnp.asarray(q)
        for X in board.kinematic_fields():
            np.testing.assert_allclose(board.constraint_forms(q) @ X(q), 0.0, atol=1e-15)
    q90 = jnp.array([0.0, 0.0, 0.3, 0.0, np.pi / 2])
    np.testing.assert_allclose(board.kinematic_fields()[2](q90), 0.0, atol=1e-15)
    assert abs(float(board.constraint_rank_indicator(q90))) < 1e-15
    W = np.asarray(board.constraint_forms(q90))
    assert np.linalg.matrix_rank(W, tol=1e-12) == 1
