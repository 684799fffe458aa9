"""Box bounds on gait parameters, by reparametrisation (tanh) or by projection."""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import PyTree

BOUND_METHODS = ("tanh", "project")


def _like(gait, value):
    return jax.tree_util.tree_map(lambda x: jnp.full_like(x, value), gait)


class Box(eqx.Module):
    """lower ≤ θ ≤ upper elementwise for the parameters θ of a gait.

    `lower`, `upper`: PyTrees with the gait's structure (±inf where unbounded); build
    them with `Box.around(gait, {"amplitude": ([-1.5, -1.0], [1.5, 1.0])})`.

    - `method="tanh"`: the optimiser works on unconstrained z with
      θ = c + h tanh z (c, h the box's centre and half-width), so every iterate is
      feasible and any optimiser (L-BFGS included) applies; a bound is approached, never
      reached.
    - `method="project"`: the optimiser works on θ itself and each iterate is clipped
      into the box (projected gradient; use it with first-order optimisers like Adam). A
      bound can be reached exactly.

    **Raises:** `ValueError` for an unknown method or lower > upper.
    """

    lower: PyTree
    upper: PyTree
    method: str = eqx.field(static=True)

    def __check_init__(self):
        if self.method not in BOUND_METHODS:
            raise ValueError(f"method must be one of {BOUND_METHODS}, got {self.method!r}")
        bad = jax.tree_util.tree_map(lambda lo, hi: bool(jnp.any(lo > hi)), self.lower, self.upper)
        if any(jax.tree_util.tree_leaves(bad)):
            raise ValueError("Box: lower bound exceeds upper bound")
        if self.method == "tanh":
            one_sided = jax.tree_util.tree_map(
                lambda lo, hi: bool(jnp.any(jnp.isfinite(lo) != jnp.isfinite(hi))), self.lower, self.upper
            )
            if any(jax.tree_util.tree_leaves(one_sided)):
                raise ValueError("Box: the tanh method needs both bounds finite (or both infinite)")

    @classmethod
    def around(cls, gait, fields: dict, method: str = "tanh") -> "Box":
        """Bounds {field name: (lower, upper)} on the named gait fields; others free."""
        lower, upper = _like(gait, -jnp.inf), _like(gait, jnp.inf)
        for name, (lo, hi) in fields.items():
            if not hasattr(gait, name):
                raise ValueError(f"{type(gait).__name__} has no field {name!r}")
            ref = getattr(gait, name)
            lower = eqx.tree_at(
                lambda g: getattr(g, name), lower, jnp.broadcast_to(jnp.asarray(lo, ref.dtype), ref.shape)
            )
            upper = eqx.tree_at(
                lambda g: getattr(g, name), upper, jnp.broadcast_to(jnp.asarray(hi, ref.dtype), ref.shape)
            )
        return cls(lower, upper, method)

    def _map(self, fn, gait):
        return jax.tree_util.tree_map(fn, gait, self.lower, self.upper)

    def to_raw(self, gait):
        """The optimiser's variables for a (feasible) gait."""
        if self.method == "project":
            return self.project(gait)

        def inv(x, lo, hi):
            finite = jnp.isfinite(lo) & jnp.isfinite(hi)
            c = jnp.where(finite, 0.5 * (lo + hi), 0.0)
            h = jnp.where(finite, 0.5 * (hi - lo), 1.0)
            u = jnp.clip((x - c) / h, -1 + 1e-9, 1 - 1e-9)
            return jnp.where(finite, jnp.arctanh(u), x)

        return self._map(inv, gait)

    def from_raw(self, raw):
        """The gait for the optimiser's variables (always inside the box)."""
        if self.method == "project":
            return raw

        def fwd(z, lo, hi):
            finite = jnp.isfinite(lo) & jnp.isfinite(hi)
            c = jnp.where(finite, 0.5 * (lo + hi), 0.0)
            h = jnp.where(finite, 0.5 * (hi - lo), 1.0)
            return jnp.where(finite, c + h * jnp.tanh(z), z)

        return self._map(fwd, raw)

    def project(self, gait):
        """The gait clipped into the box (the identity for the tanh method's raw values)."""
        return self._map(lambda x, lo, hi: jnp.clip(x, lo, hi), gait)

    def after_update(self, raw):
        return self.project(raw) if self.method == "project" else raw

    def contains(self, gait, tol: float = 0.0) -> bool:
        inside = self._map(lambda x, lo, hi: bool(jnp.all((x >= lo - tol) & (x <= hi + tol))), gait)
        return all(jax.tree_util.tree_leaves(inside))
