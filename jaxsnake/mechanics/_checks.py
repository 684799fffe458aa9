"""Checks shared by every layer: regularity of matrices (for the mechanics functions),
concreteness, the one float cast and the field checks of constructors (`__check_init__`
of parameters, systems and signals: shape and dtype checks run always, also under `jit`;
value checks only on concrete values, never on tracers; every message names the class and
the field, `SnakeboardParams.m must ...`)."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

RCOND_SINGULAR = 1e-12
"""The reciprocal condition number σ_min/σ_max below which a matrix is treated as singular
(`check_regular`)."""


def is_concrete(*xs) -> bool:
    """True when none of `xs` is a tracer, so Python-side checks can run."""
    return not any(isinstance(x, jax.core.Tracer) for x in jax.tree_util.tree_leaves(xs))


def reciprocal_condition(matrix):
    """σ_min / σ_max of a square matrix (0 for a singular one)."""
    s = jnp.linalg.svd(matrix, compute_uv=False)
    return s[..., -1] / s[..., 0]


def check_regular(matrix, name: str, check: bool = True):
    """Raise if `matrix` is singular; return it unchanged otherwise.

    Eagerly this raises `ValueError`; under `jit` it raises at run time through
    `equinox.error_if`. Never falls back to a pseudo-inverse.

    **Arguments:** `matrix` `(n, n)` (or a batch `(..., n, n)`); `name`, what it is, for
    the message; `check=False` skips the test. Singular means `reciprocal_condition`
    below `RCOND_SINGULAR` or a non-finite entry.

    **Raises:** `ValueError` (eagerly) naming `name`.
    """
    if not check:
        return matrix
    if is_concrete(matrix):
        rcond = np.asarray(reciprocal_condition(matrix))
        if not np.all(np.isfinite(np.asarray(matrix))) or np.any(rcond < RCOND_SINGULAR):
            raise ValueError(
                f"{name} is singular (reciprocal condition number "
                f"{float(np.min(rcond)):.3g}); the equations of motion have no unique "
                "solution at this state"
            )
        return matrix
    return eqx.error_if(matrix, reciprocal_condition(matrix) < RCOND_SINGULAR, f"{name} is singular")


REAL_KINDS = "iuf"  # numpy dtype kinds accepted as real numbers (bool, complex, str are not)


def as_float(x):
    """`x` as an array of the default float dtype (float64 with jaxsnake's x64) where it
    holds real numbers; `None` and anything else unchanged, so that the caller's check
    (`check_real`, or a state check of the simulation) names the argument instead of a
    `TypeError` from deep inside JAX. The one float cast of the package: parameter fields,
    signals, states and times use it."""
    if x is None:
        return None
    if isinstance(x, jax.core.Tracer) or isinstance(x, jax.Array):
        if np.dtype(x.dtype).kind in REAL_KINDS:
            return jnp.asarray(x, dtype=jnp.result_type(float))
        return x
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError):  # a list holding tracers; ragged lists and the like
        try:
            return jnp.asarray(x, dtype=jnp.result_type(float))
        except (TypeError, ValueError):
            return x
    if arr.dtype.kind not in REAL_KINDS:
        return x
    return jnp.asarray(arr, dtype=jnp.result_type(float))


def _name(obj, field: str) -> str:
    return f"{type(obj).__name__}.{field}"


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_real(obj, field: str, *, optional: bool = False, ndims=(0, 1), nonempty: bool = True):
    """`obj.field` must be an array of real numbers (after `as_float`) with `ndim` in
    `ndims` (None: any), not empty; `None` only if `optional`. Returns the value.

    **Raises:** `ValueError` naming the field."""
    value = getattr(obj, field)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{_name(obj, field)} must be a number, got None")
    if not (hasattr(value, "dtype") and hasattr(value, "shape")):
        raise ValueError(f"{_name(obj, field)} must be a real number or array, got {_show(value)}")
    if np.dtype(value.dtype).kind not in REAL_KINDS:
        raise ValueError(
            f"{_name(obj, field)} must hold real numbers, got dtype {value.dtype}: {_show(value)}"
        )
    if ndims is not None and value.ndim not in ndims:
        allowed = " or ".join(f"{d}-D" if d else "a scalar" for d in ndims)
        raise ValueError(f"{_name(obj, field)} must be {allowed}, got shape {tuple(value.shape)}")
    if nonempty and value.size == 0:
        raise ValueError(f"{_name(obj, field)} must not be empty, got shape {tuple(value.shape)}")
    return value


def check_finite_fields(obj, *fields: str) -> None:
    """Concrete values of the fields must be finite (no NaN or ±inf)."""
    for field in fields:
        value = getattr(obj, field)
        if value is None or not is_concrete(value):
            continue
        if not np.all(np.isfinite(np.asarray(value))):
            raise ValueError(f"{_name(obj, field)} must be finite, got {_show(value)}")


def check_same_shape(obj, *fields: str, scalars_allowed: bool = False) -> None:
    """The fields must have one shape (with `scalars_allowed`, scalars may sit beside
    arrays of one common shape: a batch of values)."""
    shapes = {f: tuple(getattr(obj, f).shape) for f in fields if getattr(obj, f) is not None}
    arrays = {f: s for f, s in shapes.items() if not (scalars_allowed and s == ())}
    if len(set(arrays.values())) > 1:
        listed = ", ".join(f"{f} {s}" for f, s in shapes.items())
        what = "scalars or arrays of one shape" if scalars_allowed else "arrays of the same shape"
        raise ValueError(f"{type(obj).__name__} fields must be {what}, got {listed}")
