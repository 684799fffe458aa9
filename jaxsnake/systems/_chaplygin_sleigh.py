"""The Chaplygin sleigh: a rigid body on a knife edge placed off its centre of mass."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ..mechanics import as_float
from ._base import AbstractSystem
from ._validate import check_positive


class ChaplyginSleigh(AbstractSystem):
    """A body of mass `m` [kg] and inertia `I` [kg·m²] about its centre of mass C = (x, y),
    heading θ, on a knife edge at the point P = C − a(cos θ, sin θ), a distance `a` [m]
    behind C along the body axis. q = (x, y, θ).

    L = ½m(ẋ² + ẏ²) + ½Iθ̇²,    no sideways slip at P:  −sin θ ẋ + cos θ ẏ − a θ̇ = 0.

    With v the forward speed of P and ω = θ̇ the Lagrange–d'Alembert equations reduce to
    v̇ = a ω², ω̇ = −m a v ω / (I + m a²) (REFERENCE, "Chaplygin sleigh"); the energy
    ½(m v² + (I + m a²) ω²) is conserved, v tends to √(2E/m) and ω to 0. A torque acts on
    θ (`actuated`).

    **Example:** at θ = 0 the constraint reads ẏ − a θ̇ = 0, so turning at θ̇ = 1 rad/s
    about the knife edge needs ẏ = a = 0.5 m/s (the initial velocity of `simulate`'s
    example):

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> sleigh = js.ChaplyginSleigh()
    >>> W = sleigh.constraint_forms(jnp.zeros(3))          # (k, n) = (1, 3)
    >>> W.shape, float(W[0] @ jnp.array([0.0, 0.5, 1.0]))
    ((1, 3), 0.0)

    ```
    """

    m: float = eqx.field(default=1.0, converter=as_float)
    I: float = eqx.field(default=0.2, converter=as_float)  # noqa: E741
    a: float = eqx.field(default=0.5, converter=as_float)

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    actuated: ClassVar[tuple[str, ...]] = ("theta",)
    cyclic_coordinates: ClassVar[tuple[str, ...]] = ("x", "y")

    def __check_init__(self):
        check_positive(self, "m", "I", "a")

    def lagrangian(self, q, qdot):
        return 0.5 * self.m * (qdot[0] ** 2 + qdot[1] ** 2) + 0.5 * self.I * qdot[2] ** 2

    def constraint_forms(self, q):
        theta = q[2]
        return jnp.stack([-jnp.sin(theta), jnp.cos(theta), -self.a * jnp.ones_like(theta)])[None, :]
