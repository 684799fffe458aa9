"""Singular Lagrangians shipped as examples of Dirac's and Güler's methods (thesis §1.9).

Each is a small system with a Lagrangian L(q, q̇), coordinate names and a default initial
state; they know nothing of integration.
"""

import abc
from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..mechanics import multiplier_lagrangian
from ._rolling_disk import RollingDisk
from ._snakeboard import Snakeboard, SnakeboardParams, as_float, initial_state_from_momenta
from ._validate import check_positive


class AbstractSingularSystem(eqx.Module):
    """A Lagrangian system for the constraint analysis: `coordinates` (names), `lagrangian`,
    a default `initial_state()` (q, q̇) and a one-line `description` of the defaults."""

    coordinates: eqx.AbstractClassVar[tuple[str, ...]]

    @abc.abstractmethod
    def lagrangian(self, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, ""]:
        """L(q, q̇)."""

    @abc.abstractmethod
    def initial_state(self) -> tuple[Float[Array, " n"], Float[Array, " n"]]:
        """The default (q, q̇)."""

    @abc.abstractmethod
    def description(self) -> str:
        """The system, its parameters and its default initial data, in one line."""

    def times(self, t) -> Float[Array, " f"]:
        """The default t_μ(t) of the free (gauge) singular coordinates; none by default."""
        return jnp.zeros(0, jnp.result_type(float))


class SnakeboardMu(AbstractSingularSystem):
    """The snakeboard with the multipliers as coordinates without derivatives,
    L_μ = L + μ₁G₁ + μ₂G₂ on (x, y, θ, ψ, φ, μ₁, μ₂): (2.6) with (2.2)–(2.3) in the form of
    (1.26). Rank 5 of 7; its solutions are those of L₁ (2.8) with c₆ = c₇ = 0, μ = λ̇.

    Default state: the reproduction's (`initial_state_from_momenta`, c₁ = c₂ = c₄ = 1,
    φ(0) = 0.2, the rest 0) with c₆ = c₇ = 0, θ̇(0) = 0.5, φ̇(0) = 0.3; μ(0) = λ̇(0).
    """

    params: SnakeboardParams = eqx.field(default_factory=SnakeboardParams.thesis)
    thetadot: float = 0.5
    phidot: float = 0.3

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "psi", "phi", "mu1", "mu2")

    @property
    def board(self) -> Snakeboard:
        return Snakeboard(self.params)

    def lagrangian(self, q, qdot):
        board = self.board
        return multiplier_lagrangian(board.lagrangian, board.constraint_forms, 5)(q, qdot)

    def extended_state(self):
        """(q, q̇, p) of L₁ (2.8) at the default data (c₆ = c₇ = 0)."""
        return initial_state_from_momenta(
            self.params, c6=0.0, c7=0.0, thetadot=self.thetadot, phidot=self.phidot
        )

    def initial_state(self):
        q1, qd1, _ = self.extended_state()
        q = jnp.concatenate([q1[:5], qd1[5:]])  # μ(0) = λ̇(0)
        qdot = jnp.concatenate([qd1[:5], jnp.zeros(2, q.dtype)])
        return q, qdot

    def description(self):
        p = self.params
        return (
            f"snakeboard L + mu1 G1 + mu2 G2, m={float(p.m):g}, r={float(p.r):g}, J0={float(p.J0):g}, "
            f"J1={float(p.J1):g}, I={float(p.inertia):g}; c1=c2=c4=1, c6=c7=0, phi(0)=0.2, "
            f"thetadot(0)={self.thetadot:g}, phidot(0)={self.phidot:g}, mu(0)=lambdadot(0) of L1"
        )


class DiskMu(AbstractSingularSystem):
    """The thesis's variational rolling disk (1.26) on (x, y, θ, φ, μ₁, μ₂):
    L = ½m(ẋ² + ẏ²) + ½Iθ̇² + ½Jφ̇² + μ₁(ẋ − Rθ̇ cos φ) + μ₂(ẏ − Rθ̇ sin φ) + u_θ θ + u_φ φ,
    the constant torques u_θ, u_φ of (1.29)–(1.30) entering as the potential −u·q.

    Default: m = 1, R = 0.5, I = 0.4, J = 0.3, u_θ = 0.2, u_φ = 0.1; at t = 0 the disk is at
    the origin with θ = 0, φ = 0.3, θ̇ = 1, φ̇ = 0.5, ẋ, ẏ on the constraints, μ = (0.2, −0.1).
    """

    m: float = eqx.field(default=1.0, converter=as_float)
    R: float = eqx.field(default=0.5, converter=as_float)
    I: float = eqx.field(default=0.4, converter=as_float)  # noqa: E741
    J: float = eqx.field(default=0.3, converter=as_float)
    u_theta: float = eqx.field(default=0.2, converter=as_float)
    u_phi: float = eqx.field(default=0.1, converter=as_float)

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "phi", "mu1", "mu2")

    def __check_init__(self):
        check_positive(self, "m", "R", "I", "J")

    def lagrangian(self, q, qdot):
        disk = RollingDisk(m=self.m, R=self.R, I=self.I, J=self.J)

        def L(q_, qdot_):
            return disk.lagrangian(q_, qdot_) + self.u_theta * q_[2] + self.u_phi * q_[3]

        # RollingDisk's one-forms are (1, 0, −R cos φ, 0), (0, 1, −R sin φ, 0): (1.26)'s.
        return multiplier_lagrangian(L, disk.constraint_forms, 4)(q, qdot)

    def initial_state(self):
        f = jnp.result_type(float)
        phi, thd, phd = 0.3, 1.0, 0.5
        q = jnp.array([0.0, 0.0, 0.0, phi, 0.2, -0.1], f)
        qdot = jnp.array([self.R * jnp.cos(phi) * thd, self.R * jnp.sin(phi) * thd, thd, phd, 0.0, 0.0], f)
        return q, qdot

    def description(self):
        return (
            f"variational disk (1.26), m={float(self.m):g}, R={float(self.R):g}, I={float(self.I):g}, "
            f"J={float(self.J):g}, u_theta={float(self.u_theta):g}, u_phi={float(self.u_phi):g}; "
            "x=y=theta=0, phi(0)=0.3, thetadot(0)=1, phidot(0)=0.5, mu(0)=(0.2,-0.1)"
        )


class Landau(AbstractSingularSystem):
    """A fully singular Lagrangian, L = (B/2)(x ẏ − y ẋ) − (k/2)(x² + y²) (a charge in a
    magnetic field, no mass): rank 0, constraints φ₁ = p_x + By/2, φ₂ = p_y − Bx/2, second
    class ({φ₁, φ₂} = B); motion on a circle at rate k/B. Default B = 2, k = 1, from
    x = 1, y = 0."""

    B: float = eqx.field(default=2.0, converter=as_float)
    k: float = eqx.field(default=1.0, converter=as_float)
    x0: float = 1.0
    y0: float = 0.0

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y")

    def lagrangian(self, q, qdot):
        x, y = q
        xd, yd = qdot
        return 0.5 * self.B * (x * yd - y * xd) - 0.5 * self.k * (x**2 + y**2)

    def initial_state(self):
        f = jnp.result_type(float)
        return jnp.array([self.x0, self.y0], f), jnp.zeros(2, f)

    def description(self):
        return (
            f"L = (B/2)(x yd - y xd) - (k/2)(x^2 + y^2), B={float(self.B):g}, k={float(self.k):g}; "
            f"x(0)={self.x0:g}, y(0)={self.y0:g}"
        )


class Gauge(AbstractSingularSystem):
    """A gauge system, L = ½(q̇₁ − q₂)²: p₂ ≈ 0 primary, p₁ ≈ 0 secondary, both first class;
    q̇₁ = q₂ for whatever q₂(t) the user gives. Default t₂ = q₂(t) = sin t, q₁(0) = 0."""

    coordinates: ClassVar[tuple[str, ...]] = ("q1", "q2")

    def lagrangian(self, q, qdot):
        return 0.5 * (qdot[0] - q[1]) ** 2

    def initial_state(self):
        f = jnp.result_type(float)
        return jnp.zeros(2, f), jnp.array([0.0, 1.0], f)

    def times(self, t):
        return jnp.atleast_1d(jnp.sin(t))

    def description(self):
        return "L = (q1d - q2)^2 / 2; q1(0)=0, gauge q2(t) = sin t"


SINGULAR_EXAMPLES = {
    "snakeboard-mu": SnakeboardMu,
    "disk-mu": DiskMu,
    "landau": Landau,
    "gauge": Gauge,
}
"""The shipped examples by their command-line names."""
