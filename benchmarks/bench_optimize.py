"""Gait optimisation against gradient-free search, on the same objective and the same
budget in simulation equivalents (issue 12 §3).

    python benchmarks/bench_optimize.py            # full settings (several minutes on 2 cores)
    python benchmarks/bench_optimize.py --quick    # small budgets
    python benchmarks/bench_optimize.py --json     # the rows for `jaxsnake bench` as the last line

Three methods on each task, all from the shipped start:

- the gradient method: `ProjectedLBFGS` (bound-aware quasi-Newton), each gradient counted
  as its cost in forward simulations, measured in this run (the larger of an interleaved
  micro-benchmark of value+gradient against a forward run, and the optimiser's own
  median time per evaluation against the same forward run);
- Nelder–Mead (SciPy, with bounds on drive);
- CMA-ES (the `cma` package, `pip install 'jaxsnake[bench]'`; skipped, and said so, when
  it is missing).

Objectives: drive, −x(4π) over (a_ψ, a_φ, δ) with |a_ψ| ≤ 1.5, |a_φ| ≤ 1; park, the
quadratic penalty ∫(ψ̇² + φ̇²) dt + ½·10⁴·|(x, y, θ)(4π) − (0, 0.25, 0)|² over the 12
Fourier coefficients (one smooth function that all three can minimise). The table gives
for each method the simulation equivalents it needed to come within 1e-4 of the best
value any method found; `convergence.png` (written next to this script, or to --out)
shows best objective against simulation equivalents. The constrained park task itself
(method of multipliers, several starts) is reported after the table.
"""

import argparse
import dataclasses
import json
import platform
import sys
import time
from pathlib import Path

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize

import jaxsnake as js
from jaxsnake import optimize as opt
from jaxsnake.optimize import _tasks as tasks

try:
    import cma
except ImportError:  # the benchmark extra is not installed
    cma = None

THRESHOLD = 1e-4
PARK_MU = 1e4


def _interleaved_medians(fns, *args, rounds=15, repeat=5):
    """Median wall time of each of `fns` (name -> compiled function), measured in
    interleaved rounds, so that a change in the load of this shared machine falls on
    every figure alike."""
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


class Task:
    """One objective as a function of a flat vector v, with its start, bounds and the
    gait it stands for."""

    def __init__(self, name, problem, objective, to_gait, v0, lower, upper, trainable, bounds):
        self.name, self.problem, self.objective = name, problem, objective
        self.to_gait, self.v0 = to_gait, np.asarray(v0, float)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.trainable, self.bounds = trainable, bounds
        value = lambda v: objective(problem.simulate(to_gait(v)))  # noqa: E731
        self.value = jax.jit(value)
        if problem.mode == "forward":  # diffrax.ForwardMode: jacfwd, one tangent per parameter
            self.value_and_grad = jax.jit(
                lambda v: jax.jacfwd(lambda u: (value(u), value(u)), has_aux=True)(v)[::-1]
            )
        else:
            self.value_and_grad = jax.jit(jax.value_and_grad(value))

    def __call__(self, v):
        return float(self.value(jnp.asarray(v)))


def drive_task(problem):
    def to_gait(v):
        return tasks.drive_task_gait(v[0], v[1], v[2])

    return Task(
        "drive", problem, tasks.drive_objective(), to_gait, [1.0, 0.5, np.pi / 2],
        [-1.5, -1.0, -np.inf], [1.5, 1.0, np.inf], tasks.drive_trainable(), tasks.drive_bounds(),
    )  # fmt: skip


def park_penalty():
    return tasks.park_cost() + (0.5 * PARK_MU) * tasks.park_constraint()


def park_task(problem):
    g0 = tasks.park_initial_gait()

    def to_gait(v):
        return js.FourierGait(g0.omega, v[:6].reshape(2, 3), v[6:].reshape(2, 3))

    v0 = np.concatenate([np.asarray(g0.cos).ravel(), np.asarray(g0.sin).ravel()])
    return Task(
        "park", problem, park_penalty(), to_gait, v0, np.full(12, -np.inf), np.full(12, np.inf),
        tasks.park_trainable(), None,
    )  # fmt: skip


def gradient_cost(task):
    """(interleaved value+gradient time / forward time, forward seconds)."""
    v = jnp.asarray(task.v0) + 0.01
    t = _interleaved_medians(dict(forward=task.value, gradient=task.value_and_grad), v)
    return t["gradient"] / t["forward"], t["forward"]


def reverse_gradient_rows(problem) -> list[dict]:
    """Issue 10 §3: one reverse-mode gradient of the drive task (x(4π) by
    `jax.value_and_grad`, 3 gait parameters) against a forward run with the default
    settings (`linear_solver="pivoted"`, `LoopedRungeKutta(Tsit5())`), interleaved in one
    process; and the same with LAPACK's LU (`"lu"`, `simulate`'s default and
    `GaitProblem`'s until the night of 2026-12-24), with LU and diffrax's own `Tsit5()`
    (the defaults until that evening; its backward pass replays its checkpointed stage
    loop), and with `"schur"`. "pivoted" and "schur" leave no LAPACK call in the loop and
    differentiate the solve by its adjoint rule."""
    variants = dict(
        default=problem,
        lu=dataclasses.replace(problem, linear_solver="lu"),
        stock=dataclasses.replace(problem, linear_solver="lu", solver=diffrax.Tsit5()),
        schur=dataclasses.replace(problem, linear_solver="schur"),
    )
    labels = dict(
        lu="linear_solver='lu' (the former default)",
        stock="linear_solver='lu', solver=diffrax.Tsit5() (the defaults until 12-24 evening)",
        schur="linear_solver='schur'",
    )

    def x_final(p):
        return lambda a: p.simulate(tasks.drive_task_gait(a[0], a[1], a[2])).q_final[0]

    fns = {}
    for name, p in variants.items():
        fns["forward_" + name] = jax.jit(x_final(p))
        fns["gradient_" + name] = jax.jit(jax.value_and_grad(x_final(p)))
    a = jnp.array([1.2, 0.6, 0.3])
    t = _interleaved_medians(fns, a)
    g = {name: np.asarray(fns["gradient_" + name](a)[1]) for name in variants}
    ms = {name: f"{1e3 * t['forward_' + name]:.2f} ms" for name in variants}
    note = (
        f"forward {ms['default']}, linear_solver={problem.linear_solver!r}, "
        f"{type(problem.solver).__name__}; loop kernels {js.loop_kernels()}"
    )
    rows = [
        dict(
            figure="drive: reverse-mode gradient / forward run (default settings)",
            value=t["gradient_default"] / t["forward_default"],
            unit="x",
            reference=3.0,
            reference_name="target; " + note,
            better="lower",
        ),
    ]
    for name, label in labels.items():
        diff = f"max |grad - grad_default| {np.max(np.abs(g[name] - g['default'])):.1e}"
        rows += [
            dict(
                figure=f"drive: reverse-mode gradient, {label} / the default forward run",
                value=t["gradient_" + name] / t["forward_default"],
                unit="x",
                reference=3.0,
                reference_name="target; " + diff,
                better="lower",
            ),
            dict(
                figure=f"drive: the same gradient / its own forward run ({name})",
                value=t["gradient_" + name] / t["forward_" + name],
                unit="x",
                reference=3.0,
                reference_name=f"{name} forward {ms[name]}",
                better="lower",
            ),
        ]
    return rows  # fmt: skip


def run_gradient(task, max_iters):
    t = time.perf_counter()
    res = opt.optimize_gait(
        task.problem, task.objective, task.to_gait(jnp.asarray(task.v0)), opt.ProjectedLBFGS(),
        bounds=task.bounds, trainable=task.trainable, max_iters=max_iters, progress=False,
    )  # fmt: skip
    wall = time.perf_counter() - t
    return res, wall


def run_nelder_mead(task, budget):
    calls = []

    def f(v):
        calls.append(task(v))
        return calls[-1]

    bounds = None
    if np.isfinite(task.lower).any():
        bounds = [(lo if np.isfinite(lo) else None, hi if np.isfinite(hi) else None)
                  for lo, hi in zip(task.lower, task.upper, strict=True)]  # fmt: skip
    t = time.perf_counter()
    scipy.optimize.minimize(
        f, task.v0, method="Nelder-Mead", bounds=bounds,
        options=dict(maxfev=budget, xatol=1e-10, fatol=1e-12, adaptive=task.v0.size > 5),
    )  # fmt: skip
    return np.asarray(calls), time.perf_counter() - t


def run_cma(task, budget, sigma0, seed=1):
    lower = [lo if np.isfinite(lo) else None for lo in task.lower]
    upper = [hi if np.isfinite(hi) else None for hi in task.upper]
    options = dict(maxfevals=budget, seed=seed, verbose=-9, tolfun=1e-14, tolx=1e-14, tolflatfitness=100)
    if any(b is not None for b in lower + upper):
        options["bounds"] = [lower, upper]
    es = cma.CMAEvolutionStrategy(task.v0, sigma0, options)
    calls = []
    t = time.perf_counter()
    while not es.stop() and len(calls) < budget:
        xs = es.ask()
        fs = [task(x) for x in xs]
        calls += fs
        es.tell(xs, fs)
    return np.asarray(calls[:budget]), time.perf_counter() - t


def equivalents_to(curve_x, curve_best, target):
    """The first simulation-equivalent count at which the best-so-far is ≤ target."""
    hit = np.flatnonzero(np.asarray(curve_best) <= target)
    return float(curve_x[hit[0]]) if hit.size else None


def compare(task, budget, max_iters, sigma0, out_rows, quick):
    cost_micro, forward_s = gradient_cost(task)
    res, wall = run_gradient(task, max_iters)
    cost_run = res.seconds_per_evaluation / forward_s
    cost = max(cost_micro, cost_run)
    curves = {}
    grad_x = np.asarray(res.history.evaluations, float) * cost
    curves["projected L-BFGS"] = (grad_x, np.minimum.accumulate(np.asarray(res.history.loss)))
    nm, nm_wall = run_nelder_mead(task, budget)
    curves["Nelder-Mead"] = (np.arange(1, nm.size + 1, dtype=float), np.minimum.accumulate(nm))
    cm_wall = None
    if cma is not None:
        cm, cm_wall = run_cma(task, budget, sigma0)
        curves["CMA-ES"] = (np.arange(1, cm.size + 1, dtype=float), np.minimum.accumulate(cm))
    best = min(float(c[1][-1]) for c in curves.values())
    target = best + THRESHOLD
    need = {name: equivalents_to(x, b, target) for name, (x, b) in curves.items()}
    print(f"\n## {task.name}: budget {budget} simulation equivalents each, from the shipped start")
    print(
        f"one gradient = {cost:.2f} forward simulations (value+gradient / forward: interleaved "
        f"{cost_micro:.2f}x, the optimiser's own evaluations {cost_run:.2f}x; "
        f"forward {forward_s * 1e3:.2f} ms)"
    )
    print(
        f"projected L-BFGS: {res.stop_reason} after {res.num_iterations} iterations, "
        f"{res.num_evaluations} gradients, projected gradient {res.projected_grad_norm:.2e}, "
        f"{wall:.1f} s incl. compile"
    )
    print(f"best value found by any method: {best:.10g}; target: within {THRESHOLD:g}")
    print(f"{'method':18s} {'best value':>16s} {'used':>8s} {'to target':>10s}")
    for name, (x, b) in curves.items():
        n = need[name]
        print(f"{name:18s} {float(b[-1]):16.10g} {x[-1]:8.0f} {f'{n:.0f}' if n else 'never':>10s}")
    g = need["projected L-BFGS"]
    for ref in ("Nelder-Mead", "CMA-ES"):
        if ref not in need:
            continue
        r = need[ref]
        ratio = (r / g) if (r and g) else None
        print(f"  {ref} / projected L-BFGS equivalents to target: " + (f"{ratio:.1f}x" if ratio else "n/a"))
        out_rows.append(
            dict(
                figure=f"{task.name}: sims to within 1e-4 of best, projected L-BFGS",
                value=g if g else float(budget),
                unit="simulations",
                reference=r if r else (float(budget) if not quick else None),
                reference_name=f"{ref}" + ("" if r else " (never within budget)"),
                better="lower",
            )
        )
    if cma is None:
        print("  CMA-ES: not run, the `cma` package is missing (pip install 'jaxsnake[bench]')")
    out_rows.append(
        dict(figure=f"{task.name}: one gradient in forward simulations", value=cost, unit="x",
             reference=None, reference_name="measured in this run", better="lower")
    )  # fmt: skip
    return dict(curves=curves, best=best, need=need, result=res, cost=cost)


def park_constrained(problem, starts, max_iters, max_outer):
    t = time.perf_counter()
    ms = opt.optimize_gait_constrained_multistart(
        problem, tasks.park_cost(), tasks.park_constraint(), tasks.park_starts(starts), tol=1e-4,
        penalty=tasks.PARK_PENALTY, max_outer=max_outer, max_iters=max_iters,
        trainable=tasks.park_trainable(), progress=False,
    )  # fmt: skip
    wall = time.perf_counter() - t
    print(f"\n## park, constrained: method of multipliers around projected L-BFGS, {starts} starts batched")
    for i, r in enumerate(ms.results):
        print(
            f"start {i}: effort {float(r.loss):.8f}, "
            f"max |residual| {float(jnp.max(jnp.abs(r.residual))):.1e}, "
            f"|grad Lagrangian| {r.projected_grad_norm:.1e}, multipliers "
            f"{np.round(np.asarray(r.multipliers), 5).tolist()}, {r.stop_reason}, "
            f"{r.num_evaluations} gradients"
        )
    print(f"best: start {ms.best_index}; {ms.rounds} batched rounds, {wall:.1f} s incl. compile")
    return ms


def figure(results, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        2, len(results), figsize=(6 * len(results), 7), layout="constrained", squeeze=False
    )
    for j, (name, r) in enumerate(results.items()):
        sign = -1.0 if name == "drive" else 1.0
        for label, (x, b) in r["curves"].items():
            axes[0, j].plot(x, sign * b, label=label)
            axes[1, j].plot(x, np.maximum(b - r["best"], 1e-12), label=label)
        axes[0, j].set_ylabel("best x(4π) [m]" if name == "drive" else "best penalty objective")
        axes[1, j].axhline(THRESHOLD, color="grey", linestyle=":", label="1e-4")
        axes[1, j].set_ylabel("best objective − best found by any")
        axes[1, j].set_yscale("log")
        for i in (0, 1):
            axes[i, j].set_xscale("log")
            axes[i, j].set_xlabel("simulation equivalents (a gradient = its measured cost)")
            axes[i, j].grid(True, alpha=0.3)
            axes[i, j].legend()
        axes[0, j].set_title(
            "drive: maximise x(4π)" if name == "drive" else "park: effort + ½·1e4·|pose error|²"
        )
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="small budgets")
    ap.add_argument("--json", action="store_true", help="print the rows as one JSON line")
    ap.add_argument("--gradients-only", action="store_true", help="only the reverse-mode gradient rows")
    ap.add_argument(
        "--out", type=Path, default=Path(__file__).resolve().parent, help="folder of convergence.png"
    )
    args = ap.parse_args()
    quick = args.quick
    print(
        f"machine: {platform.processor() or platform.machine()}, "
        f"{jax.device_count()} {jax.default_backend()} device(s); cma "
        f"{'missing: CMA-ES skipped' if cma is None else cma.__version__}"
    )
    if cma is None:
        print("cma is not installed: pip install 'jaxsnake[bench]' for the CMA-ES reference", file=sys.stderr)
    problem = tasks.task_problem(33 if quick else 65)
    rows = reverse_gradient_rows(problem)
    for row in rows:
        print(f"{row['figure']}: {row['value']:.2f}x ({row['reference_name']})", flush=True)
    if args.gradients_only:
        if args.json:
            print(json.dumps(rows))
        return
    results = {}
    # drive has 3 parameters: its gradient is cheapest in forward mode (jacfwd); park's 12
    # are cheaper in reverse mode (the default). Each gradient is counted at its measured cost.
    drive = drive_task(dataclasses.replace(problem, mode="forward"))
    results["drive"] = compare(drive, 300 if quick else 1000, 100, 0.5, rows, quick)
    park_budget, park_iters = (1500, 150) if quick else (5000, 300)
    # CMA-ES's step size on park: 0.05 per coefficient (0.3 sent most samples into the
    # singular configuration φ = ±90°, where the simulation stops and the pose is never reached)
    results["park"] = compare(park_task(problem), park_budget, park_iters, 0.05, rows, quick)
    args.out.mkdir(parents=True, exist_ok=True)
    figure(results, args.out / "convergence.png")
    print(f"\nwrote {args.out / 'convergence.png'}")
    ms = park_constrained(problem, 2 if quick else 3, 100, 4 if quick else 8)
    best = ms.best
    rows.append(
        dict(figure="park constrained: effort at the target (best start)", value=float(best.loss),
             unit="rad^2/s", reference=None,
             reference_name=f"max |residual| {float(jnp.max(jnp.abs(best.residual))):.1e}, "
             f"|grad L| {best.projected_grad_norm:.1e}", better="lower")
    )  # fmt: skip
    rows.append(dict(figure="info", info={"cma": None if cma is None else cma.__version__, "quick": quick}))
    if args.json:
        print(json.dumps(rows))


if __name__ == "__main__":
    main()
