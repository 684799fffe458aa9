"""Benchmark: batch simulation of the thesis problem against a SciPy loop and compiled CyRK loops.

Problem (issue 4): the thesis example (2.25) (c's = 1), rtol = atol = 1e-8, t ∈ [0, 10],
101 outputs; 1024 initial conditions with φ(0) ~ U[−0.4, 0.4] and p₅(0) ~ N(0, 0.3²)
(φ̇ = p₅ / 2J₁), the rest as in the core default (θ = θ̇ = x = y = ψ = λ = 0), from
`initial_state_from_momenta`.

Reference: what a user would otherwise write — a loop of `scipy.integrate.solve_ivp`
(RK45, same tolerances) over a NumPy right-hand side that solves the 7 × 7 mass
matrix (2.27), with the velocity terms of the Euler–Lagrange equations of L₁ (2.8)
derived by hand below (independently of the library's autodiff). SciPy runs the whole
loop (with `--quick`: every 8th of 256 conditions, scaled); both sides are capped at the
same number of steps (diffrax's `max_steps`; for SciPy 6 right-hand sides per step).

Compiled references (issue 10, `_references.py`, in a process of their own; needs the
`bench` extra, numba and CyRK, else a note row): CyRK's numba DOP853 in a `numba.prange`,
with `numpy_rhs` under `@njit` and with a closed-form Schur right-hand side, on these
conditions and on a second set with |φ(0)| ∈ [0.15, 0.4]; the limit row is the hand-coded
loop's evaluations × one hand-coded evaluation's measured cost / the threads.

Each throughput is the least time of three calls after the compile, on both sides: on
this shared machine one call can take twice as long as the next. The CyRK rows go further
(`interleaved_references`): in each of four rounds, the batch on a set, then each CyRK loop
on it, so that both sides are timed in the same minutes; each side's least counts.

Run: `python benchmarks/bench_batch.py` (prints a table; `--json` prints the rows as
one JSON line for `jaxsnake bench`). It makes one host device per CPU core
(`XLA_FLAGS=--xla_force_host_platform_device_count`) before JAX starts.
"""

import os
import sys

if "jax" not in sys.modules and "device_count" not in os.environ.get("XLA_FLAGS", ""):
    # added to flags already set (`import jaxsnake` in a parent adds its loop-kernel option)
    _flags = os.environ.get("XLA_FLAGS", "")
    os.environ["XLA_FLAGS"] = f"{_flags} --xla_force_host_platform_device_count={os.cpu_count() or 1}".strip()

import argparse  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import subprocess  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _harness import best_of, report, timed  # noqa: E402
from _references import READY, SECONDS, missing, numpy_rhs  # noqa: E402

import jaxsnake as js  # noqa: E402

M_, R_, J0_, J1_ = 3.0, 0.5, 1.0, 1.0  # (2.25)
T1, NUM_OUT, TOL, MAX_STEPS = 10.0, 101, 1e-8, 16384

# The batch's solver settings. Dopri8 needs ~3.5x fewer steps than Tsit5 at 1e-8 (median
# 112 vs 387 here). The right-hand side as the scalar program of its entries
# (`scalarize`), with diffrax's own Dopri8 (its stages in a loop, so the rhs is compiled
# once): 1.5-1.9x the throughput of PREVIOUS and a quarter of its compile time
# (2026-12-18, one process, interleaved). With the stages unrolled the scalar rhs is
# compiled 13 times into one loop kernel and runs ~3x slower an evaluation. Since
# 2026-12-21 `LoopedRungeKutta(Dopri8)`: the stages still in a loop (one rhs), but each
# stage input over its nonzero coefficients only (diffrax's loop takes whole rows of the
# tableau): 1.04-1.20x the throughput of diffrax's Dopri8 (one process, 6 interleaved
# rounds), the same compile time.
SETTINGS = dict(linear_solver="schur", solver=js.LoopedRungeKutta(diffrax.Dopri8()), scalarize=True)
# Lanes a device where the pool's loop is one XLA:CPU kernel: 4, not `default_lanes`' 1.
# LoopedRungeKutta's sparse stage inputs vectorise across lanes (diffrax's Dopri8 loop did
# not: 1 lane was its fastest): 1,024 conditions, 2 devices, one process, 5 interleaved
# rounds (2026-12-21), best 4,120 / 5,404 traj/s on 4 lanes against 3,464 / 4,933 on 1, for
# a first call of 15 s instead of 9 s (why `default_lanes` stays 1).
CPU_LANES = 4
# The settings until 2026-12-18: the array rhs, stages unrolled (js.UnrolledRungeKutta).
PREVIOUS = dict(linear_solver="schur", solver=js.UnrolledRungeKutta(diffrax.Dopri8()), scalarize=False)
PREVIOUS_NAME = "array rhs, unrolled Dopri8"


class _TooManySteps(Exception):
    pass


def scipy_trajectory(y0, ts):
    """One `solve_ivp` (RK45) run, stopped (like diffrax) after MAX_STEPS steps."""
    from scipy.integrate import solve_ivp

    count = [0]

    def rhs(t, y):
        count[0] += 1
        if count[0] > 6 * MAX_STEPS + 2:
            raise _TooManySteps
        return numpy_rhs(y)

    try:
        sol = solve_ivp(rhs, (0.0, T1), y0, method="RK45", rtol=TOL, atol=TOL, t_eval=ts)
    except _TooManySteps:
        return None, count[0]
    return sol.y.T, sol.nfev


def initial_conditions(n: int, seed: int = 0, away: bool = False):
    """The benchmark's conditions, or (`away`) a second set with |φ(0)| ~ U[0.15, 0.4]
    (random sign), kept away from 0, and the same p₅(0)."""
    params = js.SnakeboardParams.thesis()
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-0.4, 0.4, n)
    if away:
        phi = np.sign(phi) * rng.uniform(0.15, 0.4, n)
    p5 = rng.normal(0.0, 0.3, n)
    states = jax.jit(jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2]))
    q0, qdot0 = states(jnp.asarray(phi), jnp.asarray(p5 / (2 * J1_)))
    return params, np.asarray(q0), np.asarray(qdot0)


def _reference_command(tmp: str, sets, ts) -> tuple[list[str], str]:
    """The command that runs `_references.py` on `sets` and `ts` (written to `tmp`), and
    the file it writes its results to."""
    src, dst = os.path.join(tmp, "in.npz"), os.path.join(tmp, "out.npz")
    np.savez(src, ts=np.asarray(ts), num_sets=len(sets), **{f"y0_{k}": y for k, y in enumerate(sets)})
    here = os.path.dirname(os.path.abspath(__file__))
    return [sys.executable, os.path.join(here, "_references.py"), src, dst], dst


def cyrk_references(sets, ts) -> dict | str:
    """The CyRK loops of `_references.py` on each set of initial states (rows of (q, q̇)),
    in a process of their own, or why they could not run."""
    why = missing()
    if why:
        return why
    with tempfile.TemporaryDirectory() as tmp:
        command, dst = _reference_command(tmp, sets, ts)
        proc = subprocess.run(command, capture_output=True, text=True)
        if proc.returncode != 0:
            return f"the CyRK references failed: {(proc.stderr.strip().splitlines() or ['?'])[-1]}"
        with np.load(dst) as out:
            return {k: out[k] for k in out.files}


REFERENCES = (
    ("user", "CyRK loop, user rhs", "CyRK DOP853 prange, njit numpy_rhs (np.linalg.solve)"),
    ("hand", "CyRK loop, hand rhs", "CyRK DOP853 prange, closed-form Schur rhs"),
)
ROUNDS = 4  # of the interleaved comparison with the CyRK loops
PAUSE = 0.2  # s between the sides: idle worker threads (numba's, XLA's) spin a while


def interleaved_references(sets, ts, ours, rounds: int = ROUNDS) -> tuple[dict | str, list[float] | None]:
    """The CyRK loops of `_references.py` (in a process of their own, `--serve`) and our
    side, `ours[k]()` on set k, timed in turn: in each round, for each set, ours, then
    each loop. Returns the references (their seconds the least over the rounds) and our
    least seconds per set, or why the references could not run. This machine's speed
    swings by 2x within minutes, so the two sides are timed in the same minutes."""
    why = missing()
    if why:
        return why, None
    with tempfile.TemporaryDirectory() as tmp:
        command, dst = _reference_command(tmp, sets, ts)
        # stderr to a file: a pipe left unread could fill and stall the process
        err = open(os.path.join(tmp, "err.txt"), "w+")
        proc = subprocess.Popen(
            [*command, "--serve"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=err, text=True
        )

        def reply(prefix):
            for line in proc.stdout:
                if line.startswith(prefix):
                    return line[len(prefix) :].strip()
            raise RuntimeError("the reference process ended")

        best = [float("inf")] * len(sets)
        try:
            reply(READY)
            for _ in range(rounds):
                for k in range(len(sets)):
                    best[k] = min(best[k], timed(ours[k])[1])
                    for name, _, _ in REFERENCES:
                        time.sleep(PAUSE)
                        proc.stdin.write(f"time {name} {k}\n")
                        proc.stdin.flush()
                        reply(SECONDS)
                    time.sleep(PAUSE)
            proc.stdin.write("end\n")
            proc.stdin.close()
            proc.wait()
        except (RuntimeError, OSError):
            proc.kill()
            proc.wait()
        err.seek(0)
        last = (err.read().strip().splitlines() or ["?"])[-1]
        err.close()
        if proc.returncode != 0:
            return f"the CyRK references failed: {last}", None
        with np.load(dst) as out:
            return {k: out[k] for k in out.files}, best


def status_counts(traj) -> dict:
    return {js.STATUS_NAMES[i]: int(c) for i, c in enumerate(np.bincount(np.asarray(traj.status))) if c}


def end_difference(q_ref, ok_ref, traj) -> tuple[float, int]:
    """max |q_ref(10) − q_jaxsnake(10)| over the conditions both ran to t1, and how many."""
    both = np.asarray(ok_ref) & (np.asarray(traj.status) == 0)
    if not both.any():
        return float("nan"), 0
    return float(np.max(np.abs(q_ref[both, -1, :7] - np.asarray(traj.q)[both, -1]))), int(both.sum())


def run(
    quick: bool = False, chunk_size: int = 1024, lanes: int | None = None, scipy_every: int | None = None
) -> list[dict]:
    """The figures of this benchmark, each next to its reference where there is one."""
    warnings.simplefilter("ignore", js.PhysicalityWarning)
    if lanes is None and js.loop_kernels():
        lanes = CPU_LANES
    n = 256 if quick else 1024
    stride = scipy_every or (8 if quick else 1)
    params, q0, qdot0 = initial_conditions(n)
    ts = jnp.linspace(0.0, T1, NUM_OUT)
    kw = dict(t1=T1, ts=ts, rtol=TOL, atol=TOL, max_steps=MAX_STEPS, **SETTINGS)
    ndev = len(jax.devices())
    rows = []

    def batch(devices=None, q0=q0, qdot0=qdot0, **extra):
        return js.simulate_batch(
            params,
            q0,
            qdot0,
            chunk_size=chunk_size,
            lanes=lanes,
            cost_hint="speed",
            progress=False,
            devices=devices,
            **(kw | extra),
        )

    # each figure the least of three calls after the compile (the CyRK loops likewise)
    first, t_first = timed(batch)
    traj, t_batch = best_of(batch)
    timed(lambda: batch(devices=jax.devices()[:1]))  # compile for the one-device mesh
    _, t_batch_1dev = best_of(lambda: batch(devices=jax.devices()[:1]))
    timed(lambda: batch(stop_at_singularity=False))
    _, t_noevent = best_of(lambda: batch(stop_at_singularity=False))
    _, q0_b, qdot0_b = initial_conditions(n, seed=1, away=True)
    traj_b, t_batch_b = best_of(lambda: batch(q0=q0_b, qdot0=qdot0_b))
    # the previous settings beside them (array rhs, unrolled stages)
    prev_first, t_prev_first = timed(lambda: batch(**PREVIOUS))
    _, t_prev = best_of(lambda: batch(**PREVIOUS))
    _, t_prev_b = best_of(lambda: batch(q0=q0_b, qdot0=qdot0_b, **PREVIOUS))
    status = np.bincount(np.asarray(traj.status), minlength=5)
    steps = np.asarray(traj.num_steps)

    # SciPy loop (on every `stride`-th condition)
    subset = np.arange(0, n, stride)
    t = time.perf_counter()
    scipy_runs = [scipy_trajectory(np.concatenate([q0[i], qdot0[i]]), np.asarray(ts)) for i in subset]
    t_scipy = time.perf_counter() - t
    t_scipy_full = t_scipy * n / len(subset)
    finished = [k for k, (ys, _) in enumerate(scipy_runs) if ys is not None and ys.shape[0] == NUM_OUT]
    ends = [np.max(np.abs(scipy_runs[k][0][-1, :7] - np.asarray(traj.q[subset[k], -1]))) for k in finished]
    ends = [e for e in ends if np.isfinite(e)]
    end_median = float(np.median(ends)) if ends else float("nan")
    end_max = float(np.max(ends)) if ends else float("nan")

    # The compiled CPU references: CyRK's DOP853 in a numba.prange, in their own process
    sets = [np.concatenate([q0, qdot0], axis=1), np.concatenate([q0_b, qdot0_b], axis=1)]
    refs, t_side = interleaved_references(sets, ts, [batch, lambda: batch(q0=q0_b, qdot0=qdot0_b)])
    ref_rows, ref_info = [], {}
    if isinstance(refs, str):
        print(refs, file=sys.stderr)
        ref_rows.append(dict(figure="note", note=refs))
    else:
        threads, cost = int(refs["threads"]), float(refs["hand_cost"])
        ref_info = dict(
            threads=threads,
            rhs_cost_us=dict(user=1e6 * float(refs["user_cost"]), hand=1e6 * cost),
        )
        # against the batch timed between the reference loops (`interleaved_references`)
        sides = [("bench ICs", traj, t_side[0]), ("phi away from 0", traj_b, t_side[1])]
        for k, (label, tr, tb) in enumerate(sides):
            thr_k = n / tb
            for name, what, how in REFERENCES:
                sec = float(refs[f"{name}_{k}_seconds"])
                diff, count = end_difference(refs[f"{name}_{k}_ys"], refs[f"{name}_{k}_ok"], tr)
                ref_rows += [
                    dict(figure=f"batch vs {what} ({label})", value=thr_k, unit="traj/s", reference=n / sec,
                         reference_name=f"{how}, {threads} threads", better="higher"),
                    dict(figure=f"end-state max|q_{name} - q_jaxsnake| ({label})", value=diff, unit="",
                         reference=None, reference_name=f"over {count} trajectories", better="lower"),
                ]  # fmt: skip
            evals = int(refs[f"hand_{k}_evals"].sum())
            limit = n / (evals * cost / threads)
            ref_rows.append(
                dict(figure=f"batch vs limit, evals x hand rhs cost ({label})", value=thr_k,
                     unit="traj/s", reference=limit,
                     reference_name=f"{evals} evals x {1e6 * cost:.3g} us / {threads} cores", better="higher")
            )  # fmt: skip
            ref_info[label] = dict(
                jaxsnake_steps=int(np.asarray(tr.num_steps).sum()),
                jaxsnake_status=status_counts(tr),
                cyrk_evals={m: int(refs[f"{m}_{k}_evals"].sum()) for m in ("user", "hand")},
                cyrk_failed={m: int((~refs[f"{m}_{k}_ok"]).sum()) for m in ("user", "hand")},
                # core time per DOP853 step (12 evaluations) of the hand-coded loop
                hand_step_us=1e6 * float(refs[f"hand_{k}_seconds"]) * threads / (evals / 12),
            )  # fmt: skip

    # The single-lane step (what a heavy tail costs): the costliest condition alone, on
    # one lane of one device, against the hand-coded loop's core time per DOP853 step
    heavy = int(np.argmax(steps))
    one_lane = dict(kw, devices=jax.devices()[:1], lanes=1, progress=False)
    timed(lambda: js.simulate_batch(params, q0[heavy : heavy + 1], qdot0[heavy : heavy + 1], **one_lane))
    tr_heavy, t_heavy = timed(
        lambda: js.simulate_batch(params, q0[heavy : heavy + 1], qdot0[heavy : heavy + 1], **one_lane)
    )
    heavy_steps = int(np.asarray(tr_heavy.num_steps)[0])
    single_lane_us = 1e6 * t_heavy / heavy_steps
    if "bench ICs" in ref_info:
        rows.append(
            dict(figure=f"single-lane step, us ({heavy_steps} steps of the costliest condition)",
                 value=single_lane_us, unit="us", reference=ref_info["bench ICs"]["hand_step_us"],
                 reference_name="hand-coded CyRK loop, core time per DOP853 step", better="lower")
        )  # fmt: skip

    # One trajectory after compilation: `simulate`, and a batch of one.
    single_kw = kw
    _, t_single_compile = timed(lambda: js.simulate(params, q0[0], qdot0[0], **single_kw).q)
    _, t_single = timed(lambda: js.simulate(params, q0[1], qdot0[1], **single_kw).q)

    maxrss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    machine = f"{platform.machine()}, {os.cpu_count()} cores, {ndev} JAX CPU devices, {jax.default_backend()}"
    thr, thr_ref = n / t_batch, n / t_scipy_full
    rows += [
        dict(figure=f"batch throughput, {n} trajectories, {ndev} devices", value=thr, unit="traj/s",
             reference=thr_ref, reference_name="scipy RK45 loop", better="higher"),
        dict(figure="batch throughput, 1 device", value=n / t_batch_1dev, unit="traj/s", reference=thr_ref,
             reference_name="scipy RK45 loop", better="higher"),
        dict(figure="batch throughput, no singularity event", value=n / t_noevent, unit="traj/s",
             reference=thr_ref, reference_name="scipy RK45 loop", better="higher"),
        dict(figure="batch throughput against the previous settings (bench ICs)", value=thr,
             unit="traj/s", reference=n / t_prev, reference_name=PREVIOUS_NAME, better="higher"),
        dict(figure="batch throughput against the previous settings (phi away from 0)", value=n / t_batch_b,
             unit="traj/s", reference=n / t_prev_b, reference_name=PREVIOUS_NAME, better="higher"),
        dict(figure="compile time of the first batch call, against the previous settings",
             value=t_first - t_batch, unit="s", reference=t_prev_first - t_prev,
             reference_name=PREVIOUS_NAME, better="lower"),
        dict(figure=f"batch wall time ({n} traj)", value=t_batch, unit="s", reference=t_scipy_full,
             reference_name=f"scipy loop ({len(subset)} timed, scaled)", better="lower"),
        dict(figure="compile time of the first batch call (first - compiled)", value=t_first - t_batch,
             unit="s", reference=None, reference_name="", better="lower"),
        dict(figure="single trajectory latency (simulate, Dopri8, compiled)", value=t_single, unit="s",
             reference=t_scipy / len(subset), reference_name="scipy, mean per trajectory", better="lower"),
        dict(figure="single trajectory, first call (compile)", value=t_single_compile, unit="s",
             reference=None, reference_name="", better="lower"),
        dict(figure="peak memory (max RSS of the process)", value=maxrss_mb, unit="MB", reference=None,
             reference_name="", better="lower"),
        dict(figure="end-state max|q_scipy(10) - q_jaxsnake(10)|, median", value=end_median, unit="",
             reference=None, reference_name=f"over {len(ends)} trajectories", better="lower"),
        dict(figure="end-state difference, max", value=end_max, unit="", reference=None, reference_name="",
             better="lower"),
    ]  # fmt: skip
    rows += ref_rows
    info = dict(
        machine=machine,
        status={js.STATUS_NAMES[i]: int(c) for i, c in enumerate(status) if c},
        steps=dict(
            mean=float(steps.mean()),
            median=float(np.median(steps)),
            p99=float(np.percentile(steps, 99)),
            max=int(steps.max()),
        ),
        scipy_subset=len(subset),
        scipy_capped=int(sum(ys is None for ys, _ in scipy_runs)),
        scipy_rhs_evaluations=int(sum(nfev for _, nfev in scipy_runs)),
        chunk_size=chunk_size,
        lanes=lanes if lanes is not None else js.simulation.default_lanes(jax.devices()),
        loop_kernels=js.loop_kernels(),
        single_lane_step_us=single_lane_us,
        solver="LoopedRungeKutta(Dopri8), scalarize=True, linear_solver='schur', cost_hint='speed', "
        "pool of lanes",
        end_difference_from_previous=float(np.nanmax(np.abs(np.asarray(prev_first.q - traj.q)[:, -1]))),
        references=ref_info,
    )
    for row in rows:
        row["benchmark"] = "batch"
    rows.append(dict(benchmark="batch", figure="info", info=info))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="256 trajectories instead of 1024")
    parser.add_argument("--chunk-size", type=int, default=1024)
    parser.add_argument(
        "--lanes",
        type=int,
        default=None,
        help="lanes of each device's pool (default: CPU_LANES with loop kernels, else default_lanes)",
    )
    parser.add_argument("--scipy-every", type=int, default=None, help="time SciPy on every k-th condition")
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON line")
    args = parser.parse_args(argv)
    rows = run(quick=args.quick, chunk_size=args.chunk_size, lanes=args.lanes, scipy_every=args.scipy_every)
    report("batch", rows, args.json)


if __name__ == "__main__":
    main()
