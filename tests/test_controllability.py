"""Lie brackets and accessibility ranks of the kinematic fields (jaxsnake.controllability)."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxsnake as js
from jaxsnake import controllability as C
from jaxsnake.mechanics import lie_bracket

RNG = np.random.default_rng(3)
BOARD = js.Snakeboard(js.SnakeboardParams.realistic())


def _fd_bracket(f, g, x, h=1e-6):
    """[f, g](x) = Dg f − Df g with the Jacobians by central finite differences."""
    x = np.asarray(x, float)

    def jac(F):
        cols = []
        for i in range(x.size):
            e = np.zeros_like(x)
            e[i] = h
            cols.append((np.asarray(F(jnp.asarray(x + e))) - np.asarray(F(jnp.asarray(x - e)))) / (2 * h))
        return np.stack(cols, axis=1)

    return jac(g) @ np.asarray(f(jnp.asarray(x))) - jac(f) @ np.asarray(g(jnp.asarray(x)))


def test_heisenberg_bracket_is_minus_two_dz():
    """Oracle: hand computation, X₁ = ∂x + y∂z, X₂ = ∂y − x∂z give [X₁, X₂] = −2∂z."""
    X1, X2 = js.Heisenberg().kinematic_fields()
    for q in RNG.normal(size=(3, 3)):
        np.testing.assert_allclose(C.bracket_at(X1, X2, q), [0.0, 0.0, -2.0], atol=1e-14)


def test_rolling_disk_brackets_closed_form():
    """Oracle: with steer = ∂φ, roll = R cos φ ∂x + R sin φ ∂y + ∂θ,
    [steer, roll] = R(−sin φ, cos φ, 0, 0) and [steer, [steer, roll]] = −R(cos φ, sin φ, 0, 0)."""
    disk = js.RollingDisk(m=2.0, R=0.7, I=0.3, J=0.2)
    steer, roll = disk.kinematic_fields()
    for q in RNG.normal(size=(3, 4)):
        phi, R = q[3], 0.7
        np.testing.assert_allclose(
            C.bracket_at(steer, roll, q), [-R * np.sin(phi), R * np.cos(phi), 0, 0], atol=1e-14
        )
        second = lie_bracket(steer, lie_bracket(steer, roll))(jnp.asarray(q))
        np.testing.assert_allclose(second, [-R * np.cos(phi), -R * np.sin(phi), 0, 0], atol=1e-14)


def test_snakeboard_brackets_closed_form():
    """Oracle: hand computation with X₂ = ∂φ, X₃ = −2r cos²φ (cos θ, sin θ) + sin 2φ ∂θ:
    [X₂, X₃] = 2r sin 2φ (cos θ, sin θ) + 2 cos 2φ ∂θ,
    [X₂, [X₂, X₃]] = 4r cos 2φ (cos θ, sin θ) − 4 sin 2φ ∂θ,
    [X₃, [X₂, X₃]] = 4r cos²φ (−sin θ, cos θ): the sideways direction."""
    _, X2, X3 = BOARD.kinematic_fields()
    r = 0.3
    Y = lie_bracket(X2, X3)
    for q in RNG.normal(size=(3, 5)):
        th, ph = q[2], q[4]
        c, s = np.cos(th), np.sin(th)
        np.testing.assert_allclose(
            Y(jnp.asarray(q)),
            [2 * r * np.sin(2 * ph) * c, 2 * r * np.sin(2 * ph) * s, 2 * np.cos(2 * ph), 0, 0],
            atol=1e-14,
        )
        np.testing.assert_allclose(
            lie_bracket(X2, Y)(jnp.asarray(q)),
            [4 * r * np.cos(2 * ph) * c, 4 * r * np.cos(2 * ph) * s, -4 * np.sin(2 * ph), 0, 0],
            atol=1e-13,
        )
        k = 4 * r * np.cos(ph) ** 2
        np.testing.assert_allclose(lie_bracket(X3, Y)(jnp.asarray(q)), [-k * s, k * c, 0, 0, 0], atol=1e-13)


def test_projection_field_brackets_match_finite_differences():
    """Oracle: central finite differences of the Jacobians (h = 1e-6) for the generic
    ker W fields P(q)eᵢ of the snakeboard, which carry a linear solve."""
    fields = C.projection_fields(BOARD)
    q = RNG.normal(size=5) * 0.5
    for i, j in ((0, 2), (1, 4), (2, 4)):
        np.testing.assert_allclose(
            lie_bracket(fields[i], fields[j])(jnp.asarray(q)),
            _fd_bracket(fields[i], fields[j], q),
            atol=1e-8,
        )
        # the fields lie in ker W
        np.testing.assert_allclose(
            BOARD.constraint_forms(jnp.asarray(q)) @ fields[i](jnp.asarray(q)), 0, atol=1e-14
        )


def test_ranks_full_for_disk_heisenberg_snakeboard():
    """Oracle: the closed-form brackets above span the tangent space: disk (2, 3, 4),
    Heisenberg (2, 3), snakeboard (3, 4, 5) by depth (Lewis et al. 1994: controllable)."""
    assert C.rank_by_depth(js.RollingDisk(), jnp.array([0.3, -0.2, 0.1, 0.4]), 3) == (2, 3, 4)
    assert C.rank_by_depth(js.Heisenberg(), jnp.array([0.3, -0.2, 0.1]), 2) == (2, 3)
    assert C.rank_by_depth(BOARD, jnp.array([0.3, -0.2, 0.1, 0.4, 0.3]), 3) == (3, 4, 5)
    # the generic projection fields span the same flag as the Heisenberg's own basis
    ranks = [
        C.accessibility_rank(
            js.Heisenberg(), jnp.array([0.5, 1.0, 0.0]), d, fields=C.projection_fields(js.Heisenberg())
        )
        for d in (1, 2)
    ]
    assert ranks == [2, 3]


@pytest.mark.parametrize("phi", [np.pi / 2, -np.pi / 2])
def test_snakeboard_rank_drops_at_ninety_degrees(phi):
    """Oracle: at φ = ±π/2, X₃ = 0 and [X₃, [X₂, X₃]] = 0 (closed forms above), leaving
    ∂ψ, ∂φ, [X₂, X₃] = −2∂θ and [X₂, [X₂, X₃]] = −4r (cos θ, sin θ): ranks (2, 3, 4)."""
    q = jnp.array([0.3, -0.2, 0.1, 0.4, phi])
    assert C.rank_by_depth(BOARD, q, 3) == (2, 3, 4)


def test_bad_arguments_raise():
    """Oracle: the documented ValueErrors."""
    with pytest.raises(ValueError, match="depth"):
        C.accessibility_rank(BOARD, jnp.zeros(5), 0)
    with pytest.raises(ValueError, match="shape"):
        C.accessibility_rank(BOARD, jnp.zeros(4), 2)
