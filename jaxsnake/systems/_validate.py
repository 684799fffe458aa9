"""Validation of physical parameters (run only on concrete values, never on tracers)."""

import warnings

import numpy as np

from ..mechanics import is_concrete


class PhysicalityWarning(UserWarning):
    """Parameters that run but do not describe a physical body (indefinite kinetic energy)."""


def check_positive(obj, *names: str) -> None:
    """Raise `ValueError` naming the field if a parameter is non-positive or non-finite."""
    for name in names:
        value = getattr(obj, name)
        if value is None or not is_concrete(value):
            continue
        arr = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{type(obj).__name__}.{name} must be finite, got {value!r}")
        if not np.all(arr > 0):
            raise ValueError(f"{type(obj).__name__}.{name} must be positive, got {value!r}")


def warn_unphysical(message: str) -> None:
    warnings.warn(message, PhysicalityWarning, stacklevel=4)
