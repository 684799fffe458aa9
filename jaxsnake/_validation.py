"""Checks of constructor arguments, shared by the systems and the inputs layers.

Used from `__check_init__`, so every message names the class and the field
(`SnakeboardParams.m must ...`). Shape and dtype checks run always (shapes are static, also
under `jit`); value checks (finite, positive) only on concrete values, never on tracers.

`as_real_array` is the field converter that goes with them: it converts what can be
converted to a float array and leaves anything else as it is, so that `__check_init__`
reports it with the field's name instead of a `TypeError` from deep inside JAX.
"""

import jax
import jax.numpy as jnp
import numpy as np

from .mechanics._checks import is_concrete as is_concrete

REAL_KINDS = "iuf"  # numpy dtype kinds accepted as real numbers (bool, complex, str are not)


def as_real_array(x):
    """Field converter: a float array (default float dtype) for real numbers and arrays of
    them; `None` and anything else unchanged (rejected later by `check_real`)."""
    if x is None:
        return None
    if isinstance(x, jax.core.Tracer) or isinstance(x, jax.Array):
        if np.dtype(x.dtype).kind in REAL_KINDS:
            return jnp.asarray(x, dtype=jnp.result_type(float))
        return x
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError):  # ragged lists and the like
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
    """`obj.field` must be an array of real numbers (after `as_real_array`) with `ndim` in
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


def check_finite(obj, *fields: str) -> None:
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
