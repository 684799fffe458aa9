"""The abstract constrained mechanical system and the helpers every system shares."""

import abc
import warnings
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..mechanics import as_float, mass_matrix, signed_hadamard_ratio

VectorField = Callable[[Float[Array, " n"]], Float[Array, " n"]]


class AbstractSystem(eqx.Module):
    """A mechanical system: a Lagrangian L(q, q̇), constraint one-forms W(q) (k × n,
    each row ωᵃ with ωᵃ(q)·q̇ = 0), the coordinates the controls act on, and names.

    Subclasses hold their physical parameters as fields (so a system is a PyTree that
    `jit`, `vmap` and `grad` pass through) and set the class variables:

    - `coordinates`: names of q, in order;
    - `actuated`: names of the coordinates on which the controls act (generalised forces
      or prescribed motions of these coordinates). The former name `inputs` is still
      accepted on a subclass for one release, with a `DeprecationWarning`;
    - `cyclic_coordinates`: coordinates absent from L and W (their momenta are
      conserved in the extended formulation).

    Optional hooks, with defaults that work for any system:

    - `kinematic_fields()`: vector fields spanning ker W(q) (for Lie brackets); default
      the Euclidean projections of the coordinate directions (`projection_fields`);
    - `constraint_rank_indicator(q)`: a real number vanishing where W loses rank; default
      the Gram ratio det(WWᵀ)/Π‖ωᵃ‖² (1 without constraints).

    A system knows nothing of integration.

    **Example:** a knife edge, q = (x, y, θ), that cannot slide sideways
    (−sin θ ẋ + cos θ ẏ = 0); its two kinematic fields and their bracket span all three
    directions (accessibility rank 2 at depth 1, 3 at depth 2):

    ```pycon
    >>> from typing import ClassVar
    >>> import jax.numpy as jnp, jaxsnake as js
    >>> class KnifeEdge(js.AbstractSystem):
    ...     m: float = 2.0
    ...     I: float = 0.5
    ...     coordinates: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    ...     actuated: ClassVar[tuple[str, ...]] = ("theta",)
    ...     cyclic_coordinates: ClassVar[tuple[str, ...]] = ("x", "y")
    ...     def lagrangian(self, q, qdot):
    ...         return 0.5 * self.m * (qdot[0] ** 2 + qdot[1] ** 2) + 0.5 * self.I * qdot[2] ** 2
    ...     def constraint_forms(self, q):
    ...         return jnp.stack([-jnp.sin(q[2]), jnp.cos(q[2]), jnp.zeros_like(q[2])])[None, :]
    >>> js.rank_by_depth(KnifeEdge(), jnp.zeros(3), 2)
    (2, 3)

    ```
    """

    coordinates: eqx.AbstractClassVar[tuple[str, ...]]
    actuated: eqx.AbstractClassVar[tuple[str, ...]]
    cyclic_coordinates: eqx.AbstractClassVar[tuple[str, ...]]

    def __init_subclass__(cls, **kwargs):
        # `inputs` was the name of `actuated` before the two meanings were split.
        own = vars(cls)
        if "inputs" in own and "actuated" not in own:
            warnings.warn(
                f"{cls.__name__}.inputs is deprecated: name the actuated coordinates `actuated`",
                DeprecationWarning,
                stacklevel=2,
            )
            cls.actuated = own["inputs"]
        super().__init_subclass__(**kwargs)

    @property
    def inputs(self) -> tuple[str, ...]:
        """Deprecated name of `actuated`."""
        return self.actuated

    @abc.abstractmethod
    def lagrangian(self, q: Float[Array, " n"], qdot: Float[Array, " n"]) -> Float[Array, ""]:
        """L(q, q̇), quadratic in q̇."""

    @abc.abstractmethod
    def constraint_forms(self, q: Float[Array, " n"]) -> Float[Array, "k n"]:
        """The constraint one-forms W(q), one row per constraint."""

    def kinematic_fields(self) -> list[VectorField]:
        """Vector fields spanning the constraint distribution ker W(q) (default:
        `projection_fields`)."""
        return projection_fields(self)

    def constraint_rank_indicator(self, q: Float[Array, " n"]) -> Float[Array, ""]:
        """A real number that vanishes where W(q) loses rank (default: the Gram ratio
        det(WWᵀ)/Π‖ωᵃ‖², non-negative; 1 for a system without constraints). Systems
        override it with one that changes sign through the rank loss (the snakeboard:
        cos φ), which lets an integration locate the crossing."""
        W = self.constraint_forms(q)
        if W.shape[0] == 0:
            return jnp.ones((), q.dtype)
        return signed_hadamard_ratio(W @ W.T)


def projection_fields(system: AbstractSystem) -> list[VectorField]:
    """n fields spanning ker W(q), for any system: Xᵢ(q) = P(q) eᵢ with the Euclidean
    projection P = 1 − Wᵀ(W Wᵀ)⁻¹W onto ker W.

    They are smooth wherever W has full rank, and since they span D pointwise, the
    brackets of any depth span the same distributions as those of any other basis of D.
    At a rank loss of W (W Wᵀ singular) they are not defined.
    """
    n = num_coordinates(system)

    def field(i):
        def X(q):
            W = system.constraint_forms(q)
            e = jnp.zeros(n, q.dtype).at[i].set(1.0)
            return e - W.T @ jnp.linalg.solve(W @ W.T, W @ e)

        return X

    return [field(i) for i in range(n)]


def as_system(system) -> AbstractSystem:
    """`system` itself, or the system of a parameter set that names one (a
    `SnakeboardParams` gives `Snakeboard(params)`, through its `to_system()`).

    **Raises:** `ValueError` for anything else."""
    if isinstance(system, AbstractSystem):
        return system
    to_system = getattr(system, "to_system", None)
    if callable(to_system):
        return to_system()
    raise ValueError(
        f"system must be an AbstractSystem or its parameters (e.g. SnakeboardParams), got "
        f"{type(system).__name__}"
    )


def num_coordinates(system: AbstractSystem) -> int:
    """n, the number of coordinates q (`len(system.coordinates)`)."""
    return len(system.coordinates)


def num_constraints(system: AbstractSystem) -> int:
    """k, the number of constraint one-forms (rows of `constraint_forms`), from its shape."""
    n = num_coordinates(system)
    shape = jax.eval_shape(system.constraint_forms, jax.ShapeDtypeStruct((n,), jnp.result_type(float)))
    return shape.shape[0]


def coordinate_index(system: AbstractSystem, names) -> np.ndarray:
    """Indices of the named coordinates of `system`, in the order of `names`.

    **Raises:** `ValueError` for a name not in `system.coordinates`.
    """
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
    """B (n × m): column j is the unit vector of the j-th actuated coordinate, so the
    generalised force of controls u is F = B u (1.43). `n` pads with zero rows (for L₁).

    **Arguments:** `system` (its `actuated` coordinates give the m columns); `n` ≥ the
    number of coordinates, or `None` for that number.
    """
    idx = coordinate_index(system, system.actuated)
    n = num_coordinates(system) if n is None else n
    B = np.zeros((n, len(idx)))
    B[idx, np.arange(len(idx))] = 1.0
    return B


def multiplier_names(system: AbstractSystem) -> tuple[str, ...]:
    """The names of the multipliers of the extended model: `lambda1` … `lambdak` (2.9)."""
    return tuple(f"lambda{i + 1}" for i in range(num_constraints(system)))


def project_velocities(system: AbstractSystem, q, qdot) -> Float[Array, " n"]:
    """The velocity on the constraint distribution nearest to `qdot` in the kinetic-energy
    metric: q̇ − M⁻¹Wᵀ(W M⁻¹ Wᵀ)⁻¹ W q̇ (the velocity just after an ideal impulsive
    engagement of the constraints). Needs a positive definite M.

    **Arguments:** `system` (or parameters that `as_system` accepts); `q`, `qdot` (n,)
    or longer (the first n entries are used)."""
    system = as_system(system)
    n = num_coordinates(system)
    q = as_float(q)[:n]
    qdot = jnp.asarray(qdot, dtype=q.dtype)[:n]
    M = mass_matrix(system.lagrangian, q, jnp.zeros_like(q))
    W = system.constraint_forms(q)
    MinvWt = jnp.linalg.solve(M, W.T)
    return qdot - MinvWt @ jnp.linalg.solve(W @ MinvWt, W @ qdot)
