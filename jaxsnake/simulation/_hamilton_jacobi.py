"""Integration of Güler's complete Hamilton–Jacobi system along t with diffrax (§1.9).

The state is (q, p, z): all coordinates (the singular q_μ are the "times" t_μ), all momenta
and the action z (1.87). The fixed dt_μ/dt come from the integrability conditions; the free
ones (gauge) from the user's t_μ(t).
"""

from collections.abc import Callable

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._programs import cached_program
from ..mechanics import GulerSystem, is_concrete
from ._options import check_times, checks_key, default_output_times, runtime_checks_off
from ._unit_time import LoopTime

# Largest constraint residual accepted in an initial state (relative to 1 + |state|).
INITIAL_RESIDUAL_TOLERANCE = 1e-8


class GulerTrajectory(eqx.Module):
    """A solution of the total differential equations (1.85)–(1.86) along t.

    - `ts` (T,): output times; `q`, `p` (T, n): coordinates (q_μ = t_μ) and momenta;
    - `z` (T,): the action z = S (1.87), z(t₀) = 0; dz/dt = L along the motion;
    - `time_velocities` (T, r): v_μ = dt_μ/dt (fixed by the conditions, or the user's);
    - `constraints` (T, m): every constraint of the complete set (≈ 0 along the motion);
    - `result`: diffrax's result code (0 = success); `num_steps`.
    """

    ts: Float[Array, " T"]
    q: Float[Array, "T n"]
    p: Float[Array, "T n"]
    z: Float[Array, " T"]
    time_velocities: Float[Array, "T r"]
    constraints: Float[Array, "T m"]
    result: Array
    num_steps: Array


def _free_coordinates(system: GulerSystem) -> np.ndarray:
    return np.asarray(system.split.singular, int)[np.asarray(system.free_times, int)]


def _free_velocities(times: Callable | None, t, nfree: int, dtype):
    if nfree == 0:
        return jnp.zeros(0, dtype), jnp.zeros(0, dtype)
    value, rate = jax.jvp(lambda s: jnp.atleast_1d(times(s)), (t,), (jnp.ones_like(t),))
    return value, rate


class _Field(eqx.Module):
    system: GulerSystem
    times: Callable | None

    def __call__(self, t, y, args):
        return _field(self, t, y)

    def evaluate(self, t, y):
        n = self.system.n
        q, p = y[:n], y[n : 2 * n]
        tF, vF = _free_velocities(self.times, t, len(self.system.free_times), y.dtype)
        q = q.at[_free_coordinates(self.system)].set(tF)  # q_μ = t_μ(t) exactly
        dq, dp, dz, _ = self.system.flow(q, p, vF)
        return jnp.concatenate([dq, dp, dz[None]])


@eqx.filter_jit  # traced once, not at each stage of the solver (nested derivatives of H)
def _field(field: _Field, t, y):
    return field.evaluate(t, y)


@eqx.filter_jit
def _constraints(system, q, p):
    # One compiled call: eagerly, the nested derivatives compile some 400 kernels (15 s).
    return system.constraints(q, p)


# The first step tried [s]: what `diffeqsolve` tries where it is given none (it wraps the
# terms, and its initial-step selection falls back to 0.01 for wrapped terms), given
# explicitly so that in unit time it is the same step.
FIRST_STEP = 0.01


@eqx.filter_jit
def _solve(field, y0, t0, t1, ts, solver, controller, max_steps, checks: str):
    # diffrax's own time checks are host callbacks, which keep the solve out of the
    # persistent cache; where the times were checked on the host they are left out
    # (`checks` = `checks_key(...)`, the static key of this trace).
    # In unit time the loop's t1 is a constant, and XLA folds diffrax's 100 chained
    # `prevbefore(t1)` (1,504 of this program's 3,143 instructions on `Landau`; `LoopTime`).
    time = LoopTime.of(t0, t1, controller)
    with runtime_checks_off(checks == "off"):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(time.vector_field(field)),
            solver,
            *time.bounds,
            time.step(FIRST_STEP),
            y0,
            saveat=diffrax.SaveAt(ts=time.unit(ts)),
            stepsize_controller=time.controller(controller),
            max_steps=max_steps,
            throw=False,
        )
    # the saves at the times asked for, exactly (inf where none was made)
    saved_ts = jnp.where(jnp.isfinite(sol.ts), ts, sol.ts)
    system, n = field.system, field.system.n

    def observe(t, y):
        q, p = y[:n], y[n : 2 * n]
        tF, vF = _free_velocities(field.times, t, len(system.free_times), y.dtype)
        q = q.at[_free_coordinates(system)].set(tF)
        return q, system.time_velocities(q, p, vF), system.constraints(q, p)

    q, v, c = jax.vmap(observe)(saved_ts, sol.ys)
    return saved_ts, sol.ys, q, v, c, sol.result._value, sol.stats["num_accepted_steps"]


# Their programs kept across processes (`_programs`) where the cache is on; the solve's
# where its times were checked on the host (no host callbacks: `checks`, its last
# argument, is "off").
_kept_constraints = cached_program(_constraints)
_kept_solve = cached_program(_solve, when=lambda *args: args[-1] == "off")


def integrate_guler(
    system: GulerSystem,
    q0: Float[Array, " n"],
    p0: Float[Array, " n"] | None = None,
    *,
    t1: float,
    t0: float = 0.0,
    ts: Float[Array, " T"] | None = None,
    times: Callable | None = None,
    solver: diffrax.AbstractSolver | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-10,
    max_steps: int = 65536,
) -> GulerTrajectory:
    """Integrate the complete Hamilton–Jacobi system of `system` (from `guler_system`) along t.

    **Arguments:**
    - `q0`, `p0` (n,): the initial point of phase space (default p0: the analysis's
      reference momenta); it must satisfy every constraint of the complete set;
    - `t1`, `t0`, `ts`: the time span and output times (default 101 evenly spaced);
    - `times(t)` → (f,): the user's t_μ(t) for the free singular coordinates
      (`system.free_times`, gauge freedom); their q_μ(t) are t_μ(t) exactly;
    - `solver` (default `diffrax.Tsit5()`), `rtol`, `atol`, `max_steps`: for diffrax.

    **Returns:** a `GulerTrajectory` with z(t₀) = 0.

    **Raises:** `ValueError` for a non-finite or wrongly shaped state, t1 ≤ t0, output
    times `ts` outside [t0, t1] or not strictly increasing, free times
    without `times` (or `times` of the wrong length), or an initial state off the
    constraint surface.
    """
    n = system.n
    q0 = jnp.asarray(q0, dtype=jnp.result_type(float))
    p0 = system.reference[n:] if p0 is None else jnp.asarray(p0, dtype=q0.dtype)
    for name, v in (("q0", q0), ("p0", p0)):
        if v.shape != (n,):
            raise ValueError(f"{name} must have shape ({n},), got {v.shape}")
        if not np.all(np.isfinite(np.asarray(v))):
            raise ValueError(f"{name} is not finite: {np.asarray(v)}")
    if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
        raise ValueError(f"t1 must be finite and greater than t0, got t0={t0}, t1={t1}")
    free = _free_coordinates(system)
    if len(free):
        if times is None:
            raise ValueError(
                f"the singular coordinates {tuple(free.tolist())} are gauge (first class): give their "
                "times t_mu(t) as times=..."
            )
        shape = jax.eval_shape(lambda s: jnp.atleast_1d(times(s)), jnp.asarray(t0, q0.dtype)).shape
        if shape != (len(free),):
            raise ValueError(f"times(t) must return {len(free)} values, got shape {shape}")
        q0 = q0.at[free].set(jnp.atleast_1d(times(jnp.asarray(t0, q0.dtype))))
    residual = np.asarray(_kept_constraints(system, q0, p0))
    scale = 1.0 + float(np.max(np.abs(np.concatenate([np.asarray(q0), np.asarray(p0)]))))
    if residual.size and np.max(np.abs(residual)) > INITIAL_RESIDUAL_TOLERANCE * scale:
        raise ValueError(
            f"the initial state violates the constraints (largest |constraint| = "
            f"{float(np.max(np.abs(residual))):.3g}); it must lie on the complete constraint surface"
        )
    ts = jnp.asarray(default_output_times(t0, t1, 101) if ts is None else ts, dtype=q0.dtype)
    check_times(t0, t1, ts)
    y0 = jnp.concatenate([q0, p0, jnp.zeros(1, q0.dtype)])
    solver = diffrax.Tsit5() if solver is None else solver
    controller = diffrax.PIDController(rtol=rtol, atol=atol)
    checks = checks_key(is_concrete(ts))
    out_ts, ys, q, v, c, result, steps = _kept_solve(
        _Field(system, times), y0, jnp.asarray(t0, q0.dtype), jnp.asarray(t1, q0.dtype), ts, solver,
        controller, max_steps, checks,
    )  # fmt: skip
    return GulerTrajectory(
        ts=out_ts, q=q, p=ys[:, n : 2 * n], z=ys[:, 2 * n], time_velocities=v, constraints=c,
        result=result, num_steps=steps,
    )  # fmt: skip
