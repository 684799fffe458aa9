"""The abstract constrained mechanical system."""

import abc

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class AbstractSystem(eqx.Module):
    """A mechanical system: a Lagrangian L(q, q̇), constraint one-forms W(q) (k × n,
    each row ωᵃ with ωᵃ(q)·q̇ = 0), the coordinates the inputs act on, and names.

    Subclasses hold their physical parameters as fields (so a system is a PyTree that
    `jit`, `vmap` and `grad` pass through) and set the class variables:

    - `coordinates`: names of q, in order;
    - `inputs`: names of the coordinates on which the controls act (generalised forces
      or prescribed motions of these coordinates);
    - `cyclic_coordinates`: coordinates absent from L and W (their momenta are
      conserved in the extended formulation).

    A system knows nothing of integration.
    """

    coordinates: eqx.AbstractClassVar[tuple[str, ...]]
    inputs: eqx.AbstractClassVar[tuple[str, ...]]
    cyclic_coordinates: eqx.AbstractClassVar[tuple[str, ...]]

    @abc.abstractmethod
    def lagrangian(self, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, ""]:
        """L(q, q̇), quadratic in q̇."""

    @abc.abstractmethod
    def constraint_forms(self, q: Float[Array, " n"]) -> Float[Array, "k n"]:
        """The constraint one-forms W(q), one row per constraint."""


def num_coordinates(system: AbstractSystem) -> int:
    return len(system.coordinates)


def num_constraints(system: AbstractSystem) -> int:
    n = num_coordinates(system)
    shape = jax.eval_shape(system.constraint_forms, jnp.zeros(n))
    return shape.shape[0]


def coordinate_index(system: AbstractSystem, names) -> np.ndarray:
    """Indices of the named coordinates; `ValueError` for an unknown name."""
    idx = []
    for name in names:
        if name not in system.coordinates:
            raise ValueError(
                f"{type(system).__name__} has no coordinate {name!r}; its coordinates are "
                f"{system.coordinates}"
            )
        idx.append(system.coordinates.index(name))
    return np.asarray(idx, dtype=int)


def input_matrix(system: AbstractSystem, n: int | None = None) -> np.ndarray:
    """B (n × m): column j is the unit vector of the j-th input coordinate, so the
    generalised force of inputs u is F = B u. `n` pads with zero rows (for L₁)."""
    idx = coordinate_index(system, system.inputs)
    n = num_coordinates(system) if n is None else n
    B = np.zeros((n, len(idx)))
    B[idx, np.arange(len(idx))] = 1.0
    return B


def multiplier_names(system: AbstractSystem) -> tuple[str, ...]:
    return tuple(f"lambda{i + 1}" for i in range(num_constraints(system)))
