"""Solvers: diffrax's explicit Runge–Kutta methods with their stages unrolled, or in a loop
over sparse stage inputs, and the first step of an adaptive integration."""

from typing import ClassVar

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import jax.tree_util as jtu
from jaxtyping import PyTree

from ._dynamics import without_gradient


def _combine(coeffs, ks):
    """Σⱼ cⱼ kⱼ over the PyTrees kⱼ, skipping the zero coefficients (known at trace time)."""
    pairs = [(float(c), k) for c, k in zip(coeffs, ks, strict=True) if c != 0]
    weights = [c for c, _ in pairs]
    return jtu.tree_map(
        lambda *leaves: sum(c * x for c, x in zip(weights, leaves, strict=True)), *(k for _, k in pairs)
    )


class _ExplicitRungeKutta(diffrax.AbstractAdaptiveSolver):
    """What `UnrolledRungeKutta` and `LoopedRungeKutta` share: `method`'s tableau, order,
    embedded error estimate and dense output, the first stage of an FSAL tableau carried
    over from the last stage of the previous step (evaluated in `init`, and again after a
    jump); subclasses give the other stages (`stages`)."""

    method: eqx.AbstractVar[diffrax.AbstractERK]
    term_structure: ClassVar = diffrax.AbstractTerm

    def __check_init__(self):
        tableau = self.method.tableau
        if not isinstance(tableau, diffrax.ButcherTableau) or tableau.implicit:
            name = type(self).__name__
            raise ValueError(f"{name} needs an explicit Runge–Kutta method, got {self.method!r}")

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

    def stages(self, terms, t0, t1, y0, args, f0) -> tuple[list, PyTree, PyTree]:
        """The stage increments k₀ … k_s (each f(tᵢ, yᵢ) times the control) from f₀ = f(t₀, y₀),
        the last stage's f and its input y_s (y1 of an SSAL tableau)."""
        raise NotImplementedError

    def step(self, terms, t0, t1, y0, args, solver_state, made_jump):
        tableau = self.method.tableau
        if not tableau.fsal:
            f0 = terms.vf(t0, y0, args)
        elif made_jump is False:
            f0 = solver_state
        else:
            f0 = jax.lax.cond(made_jump, lambda: terms.vf(t0, y0, args), lambda: solver_state)
        ks, fi, y_last = self.stages(terms, t0, t1, y0, args, f0)
        y1 = y_last if tableau.ssal else jtu.tree_map(jnp.add, y0, _combine(tableau.b_sol, ks))
        y_error = _combine(tableau.b_error, ks)
        dense_info = dict(y0=y0, y1=y1, k=jtu.tree_map(lambda *k: jnp.stack(k), *ks))
        return y1, y_error, dense_info, (fi if tableau.fsal else None), diffrax.RESULTS.successful


def _stage_time(t0, t1, c):
    return t1 if c == 1 else t0 + float(c) * (t1 - t0)


class UnrolledRungeKutta(_ExplicitRungeKutta):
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
    about 35% less time (see `benchmarks/bench_optimize.py`). The right-hand side is
    compiled once a stage; where it is large and evaluated in an XLA:CPU loop kernel
    (`simulate_batch`), `LoopedRungeKutta` keeps one copy.

    The first stage of an FSAL tableau is evaluated once in `init` and afterwards carried
    over from the last stage of the previous step (re-evaluated after a jump).
    """

    method: diffrax.AbstractERK = diffrax.Tsit5()

    def stages(self, terms, t0, t1, y0, args, f0):
        tableau, control = self.method.tableau, terms.contr(t0, t1)
        ks, fi, yi = [terms.prod(f0, control)], None, None
        for a_i, c_i in zip(tableau.a_lower, tableau.c, strict=True):
            yi = jtu.tree_map(jnp.add, y0, _combine(a_i, ks))
            fi = terms.vf(_stage_time(t0, t1, c_i), yi, args)
            ks.append(terms.prod(fi, control))
        return ks, fi, yi


class LoopedRungeKutta(_ExplicitRungeKutta):
    """An explicit Runge–Kutta `method` (default `diffrax.Dopri8()`) whose stages run in a
    loop with the right-hand side compiled once, and whose stage inputs yᵢ = y₀ + Σⱼ aᵢⱼ kⱼ
    are each unrolled over the nonzero aᵢⱼ only (one branch a stage, `lax.switch` on the
    loop's counter): the same tableau, error estimate and dense output as `method`, hence
    the same steps and solution to round-off.

    Why: diffrax's own loop forms each stage input as the full row of the tableau times
    all the stages, zeros included, and `UnrolledRungeKutta` compiles the right-hand side
    once a stage. Inside an XLA:CPU loop kernel (`simulate_batch`, `jaxsnake.loop_kernels`)
    with the thesis board's scalar right-hand side (`scalarize`), one Dopri8 step in a
    `fori_loop` on one core cost (2026-12-21, best of 7, one process): this solver 2.25 µs,
    diffrax's `Dopri8` 2.70 µs, `UnrolledRungeKutta(Dopri8)` about the same (its
    evaluations cost more: 13 copies of the program); with a trivial right-hand side 0.40,
    0.88 and 0.17 µs. Its stage inputs also vectorise across a pool's lanes, which
    diffrax's do not: a lane-step cost 2.37 µs on 1 lane and 1.41 µs on 4 (diffrax's
    `Dopri8`: 2.58 and 4.38 µs), hence the batch benchmark's 4 lanes a device.

    **Arguments:** `method`, an explicit `diffrax` Runge–Kutta solver (its Butcher tableau
    is used). The loop has a fixed trip count, so reverse-mode gradients pass through it.

    **Raises:** `ValueError` for a method without an explicit Butcher tableau (e.g.
    `diffrax.Kvaerno5()`).
    """

    method: diffrax.AbstractERK = diffrax.Dopri8()

    def stages(self, terms, t0, t1, y0, args, f0):
        tableau, control = self.method.tableau, terms.contr(t0, t1)
        S = len(tableau.c) + 1
        leaves, tree = jtu.tree_flatten(f0)
        # the right-hand side's values f₀ … f_s (k = f · control is linear in f, so each
        # stage input is y₀ + (Σⱼ aᵢⱼ fⱼ) · control: one product a stage, not one a term)
        # (a concatenation, not `.at[0].set`: a scatter keeps XLA:CPU from compiling the
        # pool's loop into one kernel)
        F = [jnp.concatenate([x[None], jnp.zeros((S - 1,) + jnp.shape(x), x.dtype)]) for x in leaves]

        def row(F, j):
            return jtu.tree_unflatten(tree, [f[j] for f in F])

        def stage(a_i, c_i):
            def time_and_input(F):
                increment = terms.prod(_combine(a_i, [row(F, j) for j in range(len(a_i))]), control)
                return jnp.asarray(_stage_time(t0, t1, c_i)), jtu.tree_map(jnp.add, y0, increment)

            return time_and_input

        branches = [stage(a_i, c_i) for a_i, c_i in zip(tableau.a_lower, tableau.c, strict=True)]

        def body(i, F):
            fi = jtu.tree_leaves(terms.vf(*jax.lax.switch(i, branches, F), args))
            return [jax.lax.dynamic_update_index_in_dim(f, x, i + 1, 0) for f, x in zip(F, fi, strict=True)]

        F = jax.lax.fori_loop(0, S - 1, body, F)
        fs = [row(F, j) for j in range(S)]
        # the last stage's input as the loop formed it (the same operations, so y1 of an
        # SSAL tableau is the point its carried f was evaluated at)
        y_last = branches[-1](F)[1]
        return [terms.prod(f, control) for f in fs], fs[-1], y_last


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


# The adjoints that differentiate a `solver_state` given to `diffeqsolve` (the others,
# `BacksolveAdjoint` and `ImplicitAdjoint`, reject its derivative).
_SOLVER_STATE_ADJOINTS = (diffrax.RecursiveCheckpointAdjoint, diffrax.DirectAdjoint, diffrax.ForwardMode)


def initial_solver_state(vector_field, solver, adjoint, t0, t1, y0, args, dt0):
    """`solver.init` for the `ODETerm` of `vector_field`, as `diffeqsolve` would make it
    from its own terms (for an FSAL tableau f(t0, y0)), or `None` (then `diffeqsolve`
    makes it) where `dt0` is `None` or `adjoint` does not differentiate a given state.

    For a state evaluated by another program of the same vector field than the loop's
    (`Dynamics.solved_by_lapack`). **Arguments:** as `initial_step`, with `dt0` [s] the
    first step and `adjoint` `diffeqsolve`'s."""
    if dt0 is None or not isinstance(adjoint, _SOLVER_STATE_ADJOINTS):
        return None
    return solver.init(diffrax.ODETerm(vector_field), t0, jnp.minimum(t0 + dt0, t1), y0, args)
