"""Solvers: diffrax's explicit Runge–Kutta methods with their stages unrolled, and the
first step of an adaptive integration."""

from typing import ClassVar

import diffrax
import jax
import jax.numpy as jnp
import jax.tree_util as jtu

from ._dynamics import without_gradient


def _combine(coeffs, ks):
    """Σⱼ cⱼ kⱼ over the PyTrees kⱼ, skipping the zero coefficients (known at trace time)."""
    pairs = [(float(c), k) for c, k in zip(coeffs, ks, strict=True) if c != 0]
    weights = [c for c, _ in pairs]
    return jtu.tree_map(
        lambda *leaves: sum(c * x for c, x in zip(weights, leaves, strict=True)), *(k for _, k in pairs)
    )


class UnrolledRungeKutta(diffrax.AbstractAdaptiveSolver):
    """An explicit Runge–Kutta `method` (default `diffrax.Tsit5()`) with its stages unrolled at
    trace time: the same tableau, embedded error estimate and dense output as `method`, hence
    the same steps and solution to round-off.

    Why: diffrax runs the stages of a step in a checkpointed `while_loop` (`scan_kind`),
    which it needs for variable-length stage sequences. Under `RecursiveCheckpointAdjoint`
    that inner loop is replayed inside the backward pass of every step, and the backward pass
    of the loop replays each stage once more before transposing it: the stages run three
    times, one small XLA kernel after another. Unrolled, JAX linearises the whole step at
    once and XLA fuses across stages. On the drive task (93 steps) the gradient executes
    ~47k instead of ~79k CPU kernels (the forward simulation ~16k instead of ~21k) and takes
    about 35% less time (see `benchmarks/bench_optimize.py`).

    The first stage of an FSAL tableau is evaluated once in `init` and afterwards carried
    over from the last stage of the previous step (re-evaluated after a jump).
    """

    method: diffrax.AbstractERK = diffrax.Tsit5()
    term_structure: ClassVar = diffrax.AbstractTerm

    def __check_init__(self):
        tableau = self.method.tableau
        if not isinstance(tableau, diffrax.ButcherTableau) or tableau.implicit:
            raise ValueError(f"UnrolledRungeKutta needs an explicit Runge–Kutta method, got {self.method!r}")

    @property
    def interpolation_cls(self):  # pyright: ignore[reportIncompatibleVariableOverride]
        return self.method.interpolation_cls

    def order(self, terms):
        return self.method.order(terms)

    def error_order(self, terms):
        return self.method.error_order(terms)

    def func(self, terms, t0, y0, args):
        return terms.vf(t0, y0, args)

    def init(self, terms, t0, t1, y0, args):
        return terms.vf(t0, y0, args) if self.method.tableau.fsal else None

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tableau = self.method.tableau
        if not tableau.fsal:
            f0 = terms.vf(t0, y0, args)
        elif made_jump is False:
            f0 = solver_state
        else:
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: solver_state)
        control = terms.contr(t0, t1)
        ks = [terms.prod(f0, control)]
        fi = yi = None
        for a_i, c_i in zip(tableau.a_lower, tableau.c, strict=True):
            yi = jtu.tree_map(jnp.add, y0, _combine(a_i, ks))
            ti = t1 if c_i == 1 else t0 + float(c_i) * (t1 - t0)
            fi = terms.vf(ti, yi, args)
            ks.append(terms.prod(fi, control))
        y1 = yi if tableau.ssal else jtu.tree_map(jnp.add, y0, _combine(tableau.b_sol, ks))
        y_error = _combine(tableau.b_error, ks)
        dense_info = dict(y0=y0, y1=y1, k=jtu.tree_map(lambda *k: jnp.stack(k), *ks))
        return y1, y_error, dense_info, (fi if tableau.fsal else None), diffrax.RESULTS.successful


def initial_step(vector_field, solver, controller, t0, t1, y0, args, dt0):
    """dt0 as given, or for an adaptive controller the step its initial-step selection
    picks (Hairer, Nørsett & Wanner I, II.4) for the `ODETerm` itself. (`diffeqsolve`
    wraps its terms, for which that selection falls back to 0.01 whatever the problem.)

    **Arguments:** `vector_field(t, y, args)`, `solver`, `controller`, the span `t0`,
    `t1` [s], the initial state `y0` and `args`, as `diffeqsolve` takes them; `dt0` [s]
    or `None`. **Returns:** the first step [s] (`None` kept for a non-adaptive
    controller without `dt0`); no gradient flows through it.
    """
    if dt0 is not None or not isinstance(controller, diffrax.AbstractAdaptiveStepSizeController):
        return dt0
    term = diffrax.ODETerm(vector_field)
    # No derivative flows out of the step, so none is taken through its right-hand sides.
    y0, args = without_gradient((y0, args))
    tnext, _ = controller.init(term, t0, t1, y0, None, args, solver.func, solver.error_order(term))
    return jax.lax.stop_gradient(tnext - t0)
