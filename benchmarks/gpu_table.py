"""The table of `benchmarks/gpu.sh` (issue 10 §4): the batch of the thesis problem on the
default JAX device (a GPU) for several sizes, the gradient benchmark, and the CyRK loops
of `_references.py` on all of the machine's CPU cores beside them.

    python benchmarks/gpu_table.py [--sizes 1024,16384,131072] [--dry-run]

Problem and settings as `bench_batch.py` (rtol = atol = 1e-8, t ∈ [0, 10], 101 outputs,
`UnrolledRungeKutta(Dopri8)`, Schur solve, `cost_hint="speed"`); on the GPU each size is
one chunk on min(size, 16384) lanes. `--dry-run`: tiny sizes, stock `diffrax.Dopri8()` (a
shorter compile) and a short gradient measurement, for a check on CPU.
Each figure is printed as it is measured, then the table.
"""

import argparse
import os
import platform
import sys
import time
import warnings

import diffrax
import jax
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import bench_batch  # noqa: E402
import bench_optimize  # noqa: E402
from _harness import timed  # noqa: E402

import jaxsnake as js  # noqa: E402
from jaxsnake.optimize import _tasks as tasks  # noqa: E402


def batch_throughput(n: int, lanes: int, solver) -> tuple[float, float, dict]:
    """(trajectories per second after compilation, compile seconds, status counts)."""
    params, q0, qdot0 = bench_batch.initial_conditions(n)
    kw = dict(
        t1=bench_batch.T1, ts=np.linspace(0.0, bench_batch.T1, bench_batch.NUM_OUT), rtol=bench_batch.TOL,
        atol=bench_batch.TOL, max_steps=bench_batch.MAX_STEPS, linear_solver="schur",
        solver=solver, chunk_size=n, lanes=min(n, lanes),
        cost_hint="speed", progress=False,
    )  # fmt: skip
    _, t_first = timed(lambda: js.simulate_batch(params, q0, qdot0, **kw))
    traj, t = timed(lambda: js.simulate_batch(params, q0, qdot0, **kw))
    return n / t, t_first - t, bench_batch.status_counts(traj)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1024,16384,131072")
    ap.add_argument("--lanes", type=int, default=16384, help="most lanes of the pool")
    ap.add_argument("--dry-run", action="store_true", help="tiny sizes, for a check on CPU")
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", js.PhysicalityWarning)
    sizes = [16] if args.dry_run else [int(s) for s in args.sizes.split(",")]
    device = jax.devices()[0]
    where = f"{device.platform}: {getattr(device, 'device_kind', device)}"
    print(f"machine: {platform.machine()}, {os.cpu_count()} CPU cores; JAX {jax.__version__} on {where}")
    rows = []

    def row(figure, value, unit, note=""):
        rows.append((figure, value, unit, note))
        print(f"  {figure}: {value:.4g} {unit} {note}", flush=True)

    # the dry run: the same method with its stages in a loop (the same steps, a shorter compile)
    solver = diffrax.Dopri8() if args.dry_run else js.UnrolledRungeKutta(diffrax.Dopri8())
    start = time.perf_counter()
    for n in sizes:
        thr, compile_s, status = batch_throughput(n, args.lanes, solver)
        row(f"batch, {n} conditions, {where}", thr, "traj/s", f"(compile {compile_s:.0f} s; {status})")

    # the CyRK loops on all CPU cores, in a process of their own, on the benchmark's 1024
    # conditions (the dry run: the smallest size)
    n_ref = min(1024, sizes[0]) if args.dry_run else 1024
    _, q0, qdot0 = bench_batch.initial_conditions(n_ref)
    refs = bench_batch.cyrk_references([np.concatenate([q0, qdot0], axis=1)], np.linspace(0.0, 10.0, 101))
    if isinstance(refs, str):
        print(f"  note: {refs}")
    else:
        for name, what, _ in bench_batch.REFERENCES:
            row(f"{what}, {int(refs['threads'])} threads", n_ref / float(refs[f"{name}_0_seconds"]), "traj/s",
                f"({n_ref} conditions)")  # fmt: skip

    # the gradient benchmark (bench_optimize: drive loss x(4π), 3 parameters; the task's own
    # mode and solver), gradient over forward time, interleaved
    problem = tasks.task_problem(33 if args.dry_run else 65)
    ratio, forward_s = bench_optimize.gradient_cost(bench_optimize.drive_task(problem))
    row("gradient / forward (drive task)", ratio, "x", f"(forward {1e3 * forward_s:.3g} ms)")

    print("\n| figure | value | unit | |\n|---|---|---|---|")
    for figure, value, unit, note in rows:
        print(f"| {figure} | {value:.4g} | {unit} | {note} |")
    print(f"\n{time.perf_counter() - start:.0f} s in all")  # after the table, which it broke
    return 0


if __name__ == "__main__":
    sys.exit(main())
