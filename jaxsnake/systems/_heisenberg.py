"""The Heisenberg system (thesis §1.8)."""

from typing import ClassVar

import jax.numpy as jnp

from ._base import AbstractSystem


class Heisenberg(AbstractSystem):
    """L = ½(ẋ² + ẏ² + ż²) (1.68) on q = (x, y, z), with ż = yẋ − xẏ (1.69), i.e. the
    one-form a = (−y, x, 1). Controls u₁, u₂ act in the x and y directions (1.70).

    **Example:** [X₁, X₂] = −2∂z, so the rank is full (3) at depth 2:

    ```pycon
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> js.rank_by_depth(js.Heisenberg(), jnp.zeros(3), 2)
    (2, 3)

    ```
    """

    coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "z")
    actuated: ClassVar[tuple[str, ...]] = ("x", "y")
    cyclic_coordinates: ClassVar[tuple[str, ...]] = ("z",)

    def lagrangian(self, q, qdot):
        return 0.5 * jnp.dot(qdot, qdot)

    def constraint_forms(self, q):
        x, y = q[0], q[1]
        return jnp.stack([-y, x, jnp.ones_like(x)])[None, :]

    def kinematic_fields(self):
        """X₁ = ∂x + y∂z, X₂ = ∂y − x∂z, spanning ker a; [X₁, X₂] = −2∂z."""

        def x1(q):
            return jnp.stack([jnp.ones_like(q[0]), jnp.zeros_like(q[0]), q[1]])

        def x2(q):
            return jnp.stack([jnp.zeros_like(q[0]), jnp.ones_like(q[0]), -q[0]])

        return [x1, x2]
