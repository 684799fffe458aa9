"""Regularity checks shared by the mechanics functions."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

RCOND_SINGULAR = 1e-12
"""The reciprocal condition number σ_min/σ_max below which a matrix is treated as singular
(`check_regular`)."""


def as_float(x):
    """`x` as an array of the default float dtype (float64 with jaxsnake's x64), `None` kept.

    The one float cast of the package: parameter fields, signals and initial states use it.
    """
    return None if x is None else jnp.asarray(x, dtype=jnp.result_type(float))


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
