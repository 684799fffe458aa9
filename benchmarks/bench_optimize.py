"""Benchmarks of issue 4 §3–4: cost of a gradient, the drive and park tasks at full settings,
and a gradient-free reference (SciPy Nelder–Mead) compared by objective vs simulations.

    python benchmarks/bench_optimize.py            # full settings (several minutes on 2 cores)
    python benchmarks/bench_optimize.py --quick    # small settings

Each figure is printed next to its reference as a ratio.
"""

import argparse
import dataclasses
import platform
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import jaxsnake as js
from jaxsnake.optimize import _tasks as tasks


def _interleaved_medians(fns, *args, rounds=15, repeat=5):
    """Median wall time of each of `fns` (name -> compiled function), measured in
    interleaved rounds (`repeat` calls of each per round), so that a change in the load of
    this shared machine falls on every figure alike."""
    for fn in fns.values():
        jax.block_until_ready(fn(*args))
    times = {name: [] for name in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            for _ in range(repeat):
                t = time.perf_counter()
                jax.block_until_ready(fn(*args))
                times[name].append(time.perf_counter() - t)
    return {name: float(np.median(ts)) for name, ts in times.items()}


def _memory(fn, *args):
    try:
        m = jax.jit(fn).lower(*args).compile().memory_analysis()
        return int(m.temp_size_in_bytes + m.output_size_in_bytes + m.argument_size_in_bytes)
    except Exception:  # noqa: BLE001 — not every backend reports memory
        return -1


def gradient_cost(problem, rounds=15, repeat=5):
    """Times of x(4π) (forward), value+gradient (reverse mode) and value+jacfwd (forward mode)
    at a = (1.2, 0.6, 0.3), side by side.

    The problem with `UnrolledRungeKutta()` (Tsit5, stages unrolled) is compared against the
    same problem with diffrax's own `diffrax.Tsit5()` (`GaitProblem`'s default: the same
    method and steps, stages in a while loop): each ratio divides by the faster of the two
    forward simulations, so a slower forward reference cannot flatter it. `rounds` and
    `repeat` as in `_interleaved_medians`."""
    stock = dataclasses.replace(problem, solver=diffrax.Tsit5())
    problem = dataclasses.replace(problem, solver=js.UnrolledRungeKutta())

    def x_final_of(p):
        return lambda a: p.simulate(tasks.drive_gait(a[0], a[1], a[2])).q_final[0]

    x_final, x_final_stock = x_final_of(problem), x_final_of(stock)
    x_final_forward = x_final_of(dataclasses.replace(problem, mode="forward"))

    def value_and_jacfwd(a):
        return x_final_forward(a), jax.jacfwd(x_final_forward)(a)

    a = jnp.array([1.2, 0.6, 0.3])
    t = _interleaved_medians(
        dict(
            forward=jax.jit(x_final),
            forward_stock=jax.jit(x_final_stock),
            gradient=jax.jit(jax.value_and_grad(x_final)),
            gradient_stock=jax.jit(jax.value_and_grad(x_final_stock)),
            jacfwd=jax.jit(value_and_jacfwd),
        ),
        a,
        rounds=rounds,
        repeat=repeat,
    )
    reference = min(t["forward"], t["forward_stock"])
    return dict(
        forward_s=t["forward"],
        forward_stock_s=t["forward_stock"],
        gradient_s=t["gradient"],
        ratio=t["gradient"] / reference,
        gradient_stock_s=t["gradient_stock"],
        stock_ratio=t["gradient_stock"] / t["forward_stock"],
        forward_bytes=_memory(x_final, a),
        gradient_bytes=_memory(jax.value_and_grad(x_final), a),
        jacfwd_s=t["jacfwd"],
        jacfwd_ratio=t["jacfwd"] / reference,
        jacfwd_bytes=_memory(value_and_jacfwd, a),
    )


def nelder_mead_drive(problem, maxfev):
    x_of = eqx.filter_jit(lambda p, a: p.simulate(tasks.drive_gait(a[0], a[1], a[2])).q_final[0])
    calls = []

    def f(a):
        v = -float(x_of(problem, jnp.asarray(a)))
        calls.append(v)
        return v

    a0 = np.array([1.0, 0.5, np.pi / 2])
    bounds = [(-1.5, 1.5), (-1.0, 1.0), (None, None)]
    res = scipy.optimize.minimize(f, a0, method="Nelder-Mead", bounds=bounds, options=dict(maxfev=maxfev))
    return -res.fun, len(calls), np.minimum.accumulate(calls)


def nelder_mead_park(problem, maxfev, penalty=1e4):
    g0 = tasks.park_initial_gait()
    target = jnp.asarray(tasks.PARK_TARGET)

    @eqx.filter_jit
    def terms(p, v):
        g = type(g0)(g0.omega, v[:6].reshape(2, 3), v[6:].reshape(2, 3))
        traj = p.simulate(g)
        return tasks.park_cost()(traj), traj.q_final[:3] - target

    calls = []

    def f(v):
        e, c = terms(problem, jnp.asarray(v))
        val = float(e) + 0.5 * penalty * float(c @ c)
        calls.append((val, float(e), float(jnp.max(jnp.abs(c)))))
        return val

    v0 = np.concatenate([np.asarray(g0.cos).ravel(), np.asarray(g0.sin).ravel()])
    res = scipy.optimize.minimize(
        f, v0, method="Nelder-Mead", options=dict(maxfev=maxfev, xatol=1e-8, fatol=1e-10)
    )
    e, c = terms(problem, jnp.asarray(res.x))
    return float(e), float(jnp.max(jnp.abs(c))), len(calls)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    quick = args.quick
    print(
        f"machine: {platform.processor() or platform.machine()}, "
        f"{jax.device_count()} {jax.default_backend()} device(s)"
    )
    problem = tasks.task_problem(33 if quick else 65)

    g = gradient_cost(problem)
    print("\n## cost of one gradient (drive loss x(4π), 3 parameters, reverse mode)")
    print(
        f"forward {g['forward_s'] * 1e3:.2f} ms (diffrax.Tsit5: {g['forward_stock_s'] * 1e3:.2f} ms), "
        f"value+gradient {g['gradient_s'] * 1e3:.2f} ms: ratio {g['ratio']:.2f}x to the faster forward "
        f"(target <= 5x); with diffrax.Tsit5 {g['gradient_stock_s'] * 1e3:.2f} ms, "
        f"ratio {g['stock_ratio']:.2f}x"
    )
    print(
        f"memory (XLA buffers): forward {g['forward_bytes'] / 1e6:.2f} MB, "
        f"gradient {g['gradient_bytes'] / 1e6:.2f} MB "
        f"(ratio {g['gradient_bytes'] / max(g['forward_bytes'], 1):.1f}x)"
    )
    print(
        f"forward mode (diffrax.ForwardMode, jacfwd over the 3 parameters): {g['jacfwd_s'] * 1e3:.2f} ms: "
        f"ratio {g['jacfwd_ratio']:.2f}x (target <= 5x), memory {g['jacfwd_bytes'] / 1e6:.2f} MB"
    )
    cost = min(g["ratio"], g["jacfwd_ratio"])

    print("\n## drive: maximise x(4π), |a_psi| <= 1.5, |a_phi| <= 1")
    t = time.perf_counter()
    drive = tasks.solve_drive(problem, max_iters=40 if quick else 150, progress=False)
    t_drive = time.perf_counter() - t
    shape = (9, 9, 12) if quick else (31, 21, 36)
    t = time.perf_counter()
    grid = tasks.drive_grid_search(problem, *shape)
    t_grid = time.perf_counter() - t
    x_adam = -float(drive.loss)
    print(
        f"Adam+projection: x = {x_adam:.6f} with {drive.num_evaluations} gradients "
        f"= {drive.num_evaluations * cost:.0f} forward-equivalents ({t_drive:.1f} s incl. compile), "
        f"gait a = ({float(drive.gait.amplitude[0]):.4f}, {float(drive.gait.amplitude[1]):.4f}), "
        f"delta = {float(drive.gait.phase[1]):.4f}"
    )
    print(
        f"grid {shape}: x = {float(grid.value):.6f} with {grid.num_simulations} simulations "
        f"({t_grid:.1f} s), "
        f"at {np.asarray(grid.best).round(4)}; ratio gradient/grid = {x_adam / float(grid.value):.4f}"
    )
    x_nm, n_nm, _ = nelder_mead_drive(problem, 300 if quick else 2000)
    print(
        f"Nelder-Mead: x = {x_nm:.6f} with {n_nm} simulations; "
        f"ratio gradient/NM objective = {x_adam / x_nm:.4f}, "
        f"simulations NM / gradient forward-equivalents = {n_nm / (drive.num_evaluations * cost):.2f}"
    )

    print("\n## park: reach (0, 0.25, 0) at 4π, least integral of psidot^2 + phidot^2")
    t = time.perf_counter()
    park, residual = tasks.solve_park(problem, max_iters=40 if quick else 100, max_outer=4 if quick else 8,
                                      tol=1e-3 if quick else 1e-4, progress=False)  # fmt: skip
    t_park = time.perf_counter() - t
    print(
        f"augmented Lagrangian + L-BFGS: effort {float(park.loss):.6f} "
        f"(start {float(park.initial_loss):.4f}), "
        f"max |residual| {float(jnp.max(jnp.abs(residual))):.2e}, {park.num_evaluations} gradients "
        f"= {park.num_evaluations * cost:.0f} forward-equivalents ({t_park:.1f} s incl. compile)"
    )
    e_nm, c_nm, n_nm = nelder_mead_park(problem, 1000 if quick else 6000)
    print(
        f"Nelder-Mead on the penalty (mu = 1e4): effort {e_nm:.6f}, max |residual| {c_nm:.2e}, "
        f"{n_nm} simulations; "
        f"ratio effort gradient/NM = {float(park.loss) / e_nm:.3f}, "
        f"simulations NM / gradient forward-equivalents = {n_nm / (park.num_evaluations * cost):.2f}"
    )


if __name__ == "__main__":
    main()
