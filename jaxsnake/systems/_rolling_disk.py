"""The vertical rolling disk (thesis §1.3, §1.7)."""

from typing import ClassVar

import equinox as eqx
import jax.numpy as jnp

from ..mechanics import as_float, check_real, check_same_shape
from ._base import AbstractSystem
from ._validate import check_positive


class RollingDisk(AbstractSystem):
    """A vertical disk rolling without slipping, q = (x, y, θ, φ) (1.19): contact point,
    roll angle θ, heading φ.

    L = ½m(ẋ² + ẏ²) + ½Iθ̇² + ½Jφ̇²   (1.20)
    ẋ = R cos φ θ̇,  ẏ = R sin φ θ̇     (1.21), one-forms a¹, a² (1.24)

    `m` [kg], `R` radius [m], `I` inertia about the axle, `J` about a vertical diameter
    [kg·m²]. Inputs: the steering torque u_φ and the roll torque u_θ (1.47).

    **Raises:** `ValueError` naming the field for a value that is not a positive, finite
    real scalar (or 1-D array of one length, for a batch).

    **Example:** steering and rolling with their brackets reach every direction of
    (x, y, θ, φ) at depth 3 (thesis §1.7):

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> js.rank_by_depth(js.RollingDisk(), jnp.zeros(4), 3)
    (2, 3, 4)

    ```
    """

    m: float = eqx.field(default=1.0, converter=as_float)
    R: float = eqx.field(default=1.0, converter=as_float)
    I: float = eqx.field(default=0.5, converter=as_float)  # noqa: E741
    J: float = eqx.field(default=0.25, converter=as_float)

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta", "phi")
    actuated: ClassVar[tuple[str, ...]] = ("phi", "theta")
    cyclic_coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta")

    def __check_init__(self):
        for name in ("m", "R", "I", "J"):
            check_real(self, name, ndims=(0, 1))
        check_same_shape(self, "m", "R", "I", "J", scalars_allowed=True)
        check_positive(self, "m", "R", "I", "J")

    def lagrangian(self, q, qdot):
        xd, yd, thd, phd = qdot
        return 0.5 * self.m * (xd**2 + yd**2) + 0.5 * self.I * thd**2 + 0.5 * self.J * phd**2

    def constraint_forms(self, q):
        phi = q[3]
        zero = jnp.zeros_like(phi)
        one = jnp.ones_like(phi)
        return jnp.stack(
            [
                jnp.stack([one, zero, -self.R * jnp.cos(phi), zero]),
                jnp.stack([zero, one, -self.R * jnp.sin(phi), zero]),
            ]
        )

    def kinematic_fields(self):
        """Steering ∂φ and rolling R cos φ ∂x + R sin φ ∂y + ∂θ, spanning ker W."""

        def steer(q):
            return jnp.zeros_like(q).at[3].set(1.0)

        def roll(q):
            phi = q[3]
            return jnp.stack(
                [self.R * jnp.cos(phi), self.R * jnp.sin(phi), jnp.ones_like(phi), jnp.zeros_like(phi)]
            )

        return [steer, roll]
