"""Where the batch's time goes (issue 10 §2): the lane pool's step on one CPU device.

    python benchmarks/profile_pool.py [--lanes 1,2,4,...,512] [--hlo]

- time per lane-step for pools of 1, 2, 4, …, 512 lanes: each pool integrates that many
  copies of one condition of the benchmark's second set (|φ(0)| away from 0), so every
  lane takes the same steps and none idles; wall time / (lanes × steps);
- what the singularity event and the dense output (101 outputs against 1) cost, at 32
  lanes;
- `--hlo` (first): the compiled loop of the pool (32 lanes), from XLA's optimised HLO: the
  instructions and fusions (on CPU, each fusion is one loop nest, about one kernel) of
  each while body.

Settings as `bench_batch.py` (rtol = atol = 1e-8, t ∈ [0, 10], `UnrolledRungeKutta(Dopri8)`,
Schur solve). One device, one process, pinned to one core (`--no-pin`: not): so the figures
are the cost of a lane-step on one core. Unpinned, XLA's CPU runtime moves the pool's while
body between the idle cores' threads, and a lane-step costs 1.6–1.9× as much (measured
2026-12-15: 24.1–28.4 against 14.7–15.0 µs, 32 lanes, 512 conditions of the second set);
with one JAX device per core (`bench_batch.py`) every core is busy and the cost is the pinned
one. Prints one line per figure.
"""

import argparse
import glob
import os
import re
import sys
import tempfile

if "--no-pin" not in sys.argv and hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # before JAX sizes its thread pool

if "--hlo" in sys.argv and "jax" not in sys.modules:
    _DUMP = tempfile.mkdtemp(prefix="pool_hlo_")
    os.environ["XLA_FLAGS"] = f"--xla_dump_to={_DUMP} --xla_dump_hlo_as_text --xla_dump_hlo_pass_re=^$"

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import bench_batch  # noqa: E402
from _harness import timed  # noqa: E402

import jaxsnake as js  # noqa: E402


def settings(**extra):
    return dict(
        t1=bench_batch.T1, ts=jnp.linspace(0.0, bench_batch.T1, bench_batch.NUM_OUT), rtol=bench_batch.TOL,
        atol=bench_batch.TOL, max_steps=bench_batch.MAX_STEPS, linear_solver="schur",
        solver=js.UnrolledRungeKutta(diffrax.Dopri8()), progress=False, devices=jax.devices()[:1],
    ) | extra  # fmt: skip


def lane_step(params, q0, qdot0, lanes: int, repeats: int = 2, **extra) -> tuple[float, int]:
    """(seconds per lane-step, steps of each lane) for `lanes` copies of one condition."""
    q, qd = np.repeat(q0[None], lanes, 0), np.repeat(qdot0[None], lanes, 0)
    kw = settings(chunk_size=lanes, lanes=lanes, **extra)
    traj, _ = timed(lambda: js.simulate_batch(params, q, qd, **kw))
    best = min(timed(lambda: js.simulate_batch(params, q, qd, **kw))[1] for _ in range(repeats))
    steps = int(np.asarray(traj.num_steps)[0])
    return best / (lanes * steps), steps


def hlo_summary(dump: str) -> list[str]:
    """Per while body of the pool's module: instructions and fusions."""
    files = sorted(glob.glob(os.path.join(dump, "*_run_chunk*after_optimizations.txt")))
    text = open(files[0]).read()  # the first pool compiled
    lines, name, body = [], None, []
    bodies = set(re.findall(r"body=%?([\w.\-]+)", text))
    for line in text.splitlines():
        m = re.match(r"^(?:ENTRY )?%?([\w.\-]+) .*\{$", line)
        if m:
            name, body = m.group(1), []
        elif line.startswith("}") and name in bodies:
            ops = [b for b in body if "=" in b]
            skip = ("parameter(", "get-tuple-element(", "tuple(", "constant(", "bitcast(")
            real = [o for o in ops if not any(s in o for s in skip)]
            fusions = sum(" fusion(" in o for o in real)
            whiles = sum(" while(" in o for o in real)
            conds = sum(" conditional(" in o for o in real)
            lines.append(
                f"while body {name}: {len(real)} instructions, {fusions} fusions, {whiles} inner whiles, "
                f"{conds} conditionals"
            )
        else:
            body.append(line)
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lanes", default="1,2,4,8,16,32,64,128,256,512")
    ap.add_argument("--hlo", action="store_true", help="count the compiled loop's instructions")
    ap.add_argument("--no-pin", action="store_true", help="do not pin the process to one core")
    args = ap.parse_args(argv)
    js_warnings = __import__("warnings")
    js_warnings.simplefilter("ignore", js.PhysicalityWarning)
    params, q0s, qdot0s = bench_batch.initial_conditions(8, seed=1, away=True)
    q0, qdot0 = q0s[0], qdot0s[0]
    if args.hlo:
        lane_step(params, q0, qdot0, 32, repeats=1)
        for line in hlo_summary(_DUMP):
            print(line, flush=True)
    for lanes in [int(s) for s in args.lanes.split(",")]:
        sec, steps = lane_step(params, q0, qdot0, lanes)
        print(f"lanes {lanes:4d}: {1e6 * sec:8.2f} us per lane-step ({steps} steps), "
              f"{1e6 * sec * lanes:9.1f} us per pool step", flush=True)  # fmt: skip
    base, steps = lane_step(params, q0, qdot0, 32)
    no_event, _ = lane_step(params, q0, qdot0, 32, stop_at_singularity=False)
    one_out, _ = lane_step(params, q0, qdot0, 32, ts=jnp.array([bench_batch.T1]))
    bare, _ = lane_step(params, q0, qdot0, 32, stop_at_singularity=False, ts=jnp.array([bench_batch.T1]))
    print(f"32 lanes: {1e6 * base:.2f} us per lane-step with the event and 101 outputs; "
          f"without the event {1e6 * no_event:.2f}; with 1 output {1e6 * one_out:.2f}; "
          f"neither {1e6 * bare:.2f} (event {100 * (base - no_event) / base:.0f}%, "
          f"dense output {100 * (base - one_out) / base:.0f}%)")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
