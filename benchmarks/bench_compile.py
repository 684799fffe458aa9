"""Benchmark: compile time (first-call time in a fresh process), cold and with the
persistent compilation cache warm, next to a bare `diffrax.diffeqsolve` (issue 9 §1).

Each case runs in its own fresh process (nothing compiled in memory), twice: first with
an empty persistent compilation cache (cold: compiles and writes the cache), then in a
second process with that cache warm. A case's figure is the time of its first call (its
trace, lowering, compilation and run; imports not included), or for a whole command the
wall time of the process. The reference of every cold figure is the same measurement of a
bare `diffrax.diffeqsolve` (Dopri8, PID at rtol = atol = 1e-8, y' = tanh(A y) + sin(t) b
with a dense 14 × 14 A, 101 outputs), made in a fresh process (its own empty cache) started
just before the case's; for the commands, a process that imports JAX and diffrax and makes
that solve. Pairing each case with a reference seconds apart matters here: the machine's
speed drifts by up to 1.7× within minutes, and the bare solve's own first call has ranged
from 1.17 to 2.0 s between runs. `--rounds N` repeats everything and reports medians: of each
case's seconds, and of its paired ratios. The reference of every warm figure is the case's
own cold figure (ratio = cold / warm).

For each call case the table also splits the cold first call by JAX's compile events
(`jax.monitoring`'s time spans within the call, each phase's intervals merged so that none
is counted twice; JAX records a trace at the top level only): tracing to jaxprs, lowering
to MLIR, and XLA's compilation. What is left is the run, Python outside JAX's traces
(e.g. `simulate`'s host-side checks) and the cache's own reads and writes.

Cases: `simulate` of the thesis problem (2.25) in the Lagrangian and Hamiltonian
formulations (Dopri8, 1e-8, t ∈ [0, 10], 101 outputs); `simulate` of the nonholonomic
board under `PrescribedShape(drive_gait())` (defaults, t ∈ [0, 4π]);
`simulate_batch` of 64 thesis initial conditions on 2 devices with the batch benchmark's
settings (`bench_batch.py`); one reverse-mode gradient of the drive task
(`optimize._tasks.task_problem()`, x(4π) by `jax.value_and_grad`); the same for the
bare solve, diffrax's own reverse-mode gradient (`RecursiveCheckpointAdjoint`, of the
first component at t = 10 with respect to y(0)), the floor against which the gradient's
ratio is read (the table prints the gradient over it); and the commands
`jaxsnake thesis --no-figures` and `jaxsnake simulate --preset drive`.

    python benchmarks/bench_compile.py            # all cases (several minutes on 2 cores)
    python benchmarks/bench_compile.py --quick    # the bare solve and simulate (Lagrangian)
    python benchmarks/bench_compile.py --rounds 3 # medians of three rounds
    python benchmarks/bench_compile.py --json     # rows for `jaxsnake bench`
"""

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

# case name -> (description, kind): "call" cases run in `_child`, "command" cases are
# timed as whole processes.
CASES = {
    "bare": ("bare diffrax.diffeqsolve (Dopri8, PID, 14-dim dense, 101 outputs)", "call"),
    "lagrangian": ("simulate, thesis problem, Lagrangian (Dopri8, 1e-8)", "call"),
    "hamiltonian": ("simulate, thesis problem, Hamiltonian (Dopri8, 1e-8)", "call"),
    "drive": ("simulate, nonholonomic, PrescribedShape(drive)", "call"),
    "batch": ("simulate_batch, 64 thesis conditions, 2 devices", "call"),
    "gradient": ("value_and_grad of the drive task x(4pi)", "call"),
    "bare_gradient": ("diffrax's own value_and_grad of the bare solve", "call"),
    "bare_process": ("process: import jax, diffrax + the bare solve", "command"),
    "thesis_command": ("jaxsnake thesis --no-figures", "command"),
    "simulate_command": ("jaxsnake simulate --preset drive", "command"),
}
QUICK = ("bare", "lagrangian")
# cases that import diffrax alone (no jaxsnake)
DIFFRAX_ONLY = ("bare", "bare_gradient")
COMMAND_REFERENCE = "bare_process"


# --- the cases, run inside a fresh child process ---


def _bare_solve(adjoint=None):
    """`(solve, y0)`: the bare solve as a function of its initial state (`adjoint` as
    diffrax's `diffeqsolve` takes it; its default where `None`)."""
    import diffrax
    import jax
    import jax.numpy as jnp
    import numpy as np

    jax.config.update("jax_enable_x64", True)
    rng = np.random.default_rng(0)
    A = jnp.asarray(rng.normal(size=(14, 14)) / np.sqrt(14))
    b = jnp.asarray(rng.normal(size=14))
    extra = {} if adjoint is None else dict(adjoint=adjoint)

    def solve(y0):
        term = diffrax.ODETerm(lambda t, y, args: jnp.tanh(args[0] @ y) + jnp.sin(t) * args[1])
        sol = diffrax.diffeqsolve(
            term,
            diffrax.Dopri8(),
            0.0,
            10.0,
            0.01,
            y0,
            args=(A, b),
            saveat=diffrax.SaveAt(ts=jnp.linspace(0.0, 10.0, 101)),
            stepsize_controller=diffrax.PIDController(rtol=1e-8, atol=1e-8),
            **extra,
        )
        return sol.ys

    return solve, jnp.asarray(rng.normal(size=14))


def _bare():
    import jax

    solve, y0 = _bare_solve()
    solve = jax.jit(solve)
    return lambda: solve(y0)


def _bare_gradient():
    """diffrax's own reverse-mode gradient of the bare solve (`RecursiveCheckpointAdjoint`,
    its default, as the drive task's gradient uses): the first component at t = 10 with
    respect to the initial state. What the gradient case's ratio is to be read against."""
    import diffrax
    import jax

    solve, y0 = _bare_solve(diffrax.RecursiveCheckpointAdjoint())
    grad = jax.jit(jax.value_and_grad(lambda y: solve(y)[-1, 0]))
    return lambda: grad(y0)


def _thesis_state():
    import warnings

    import jaxsnake as js

    warnings.simplefilter("ignore", js.PhysicalityWarning)
    params = js.SnakeboardParams.thesis()
    q0, qdot0, p0 = js.initial_state_from_momenta(params, phi=0.2)
    return js, params, q0, qdot0, p0


def _lagrangian():
    import diffrax

    js, params, q0, qdot0, _ = _thesis_state()
    return lambda: js.simulate(params, q0, qdot0, t1=10.0, solver=diffrax.Dopri8(), rtol=1e-8, atol=1e-8).q


def _hamiltonian():
    import diffrax

    js, params, q0, _, p0 = _thesis_state()
    return lambda: (
        js.simulate(
            params,
            q0,
            p0=p0,
            t1=10.0,
            formulation="hamiltonian",
            solver=diffrax.Dopri8(),
            rtol=1e-8,
            atol=1e-8,
        ).q
    )


def _drive():
    import jax.numpy as jnp
    import numpy as np

    import jaxsnake as js

    board = js.Snakeboard(js.SnakeboardParams.realistic())
    control = js.PrescribedShape(js.drive_gait())
    return lambda: (
        js.simulate(board, jnp.zeros(5), jnp.zeros(5), t1=4 * np.pi, model="nonholonomic", control=control).q
    )


def _batch():
    import jax
    import jax.numpy as jnp

    sys.path.insert(0, str(HERE))
    import bench_batch

    import jaxsnake as js

    params, q0, qdot0 = bench_batch.initial_conditions(64)
    kw = dict(
        t1=bench_batch.T1,
        ts=jnp.linspace(0.0, bench_batch.T1, bench_batch.NUM_OUT),
        rtol=bench_batch.TOL,
        atol=bench_batch.TOL,
        max_steps=bench_batch.MAX_STEPS,
        **bench_batch.SETTINGS,
    )
    assert len(jax.devices()) == 2, jax.devices()
    return lambda: (
        js.simulate_batch(params, q0, qdot0, chunk_size=64, cost_hint="speed", progress=False, **kw).q
    )


def _gradient():
    import jax
    import jax.numpy as jnp

    from jaxsnake.optimize import _tasks as tasks

    problem = tasks.task_problem()

    def x_final(a):
        return problem.simulate(tasks.drive_task_gait(a[0], a[1], a[2])).q_final[0]

    grad = jax.jit(jax.value_and_grad(x_final))
    a = jnp.array([1.2, 0.6, 0.3])
    return lambda: grad(a)


# JAX's compile events, by phase (`jax._src.dispatch`'s names, recorded by `jax.monitoring`)
PHASE_EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "compile",
}
PHASES = ("trace", "lower", "compile")


def covered(spans) -> float:
    """The length [s] of the union of the intervals `spans` ((start, end) pairs): time
    within overlapping or nested intervals counted once."""
    total, end = 0.0, -float("inf")
    for a, b in sorted(spans):
        if b > end:
            total += b - max(a, end)
            end = b
    return total


def phases_of(call):
    """`(out, first, phases)`: `call()`'s result (ready), its wall time [s] and the seconds
    of it that JAX spent in each of `PHASES` (the union of that phase's event spans that
    lie within the call)."""
    import jax

    spans = {phase: [] for phase in PHASES}

    def listener(event, start, end, **kwargs):
        if event in PHASE_EVENTS:
            spans[PHASE_EVENTS[event]].append((start, end))

    jax.monitoring.register_event_time_span_listener(listener)
    try:
        t0 = time.time()
        t = time.perf_counter()
        out = jax.block_until_ready(call())
        first = time.perf_counter() - t
        t1 = time.time()
    finally:
        jax.monitoring.unregister_event_time_span_listener(listener)
    inside = {phase: [(a, b) for a, b in s if a >= t0 and b <= t1] for phase, s in spans.items()}
    return out, first, {phase: covered(s) for phase, s in inside.items()}


def _child(case: str) -> None:
    """Set up `case`, then time its first and second calls; prints one JSON line."""
    import jax

    setup = dict(
        bare=_bare,
        lagrangian=_lagrangian,
        hamiltonian=_hamiltonian,
        drive=_drive,
        batch=_batch,
        gradient=_gradient,
        bare_gradient=_bare_gradient,
    )[case]
    call = setup()
    _, first, phases = phases_of(call)
    t = time.perf_counter()
    jax.block_until_ready(call())
    second = time.perf_counter() - t
    print(json.dumps(dict(first=first, second=second, phases=phases)))


# --- the parent: one fresh process per case and cache state ---


def _env(cache: Path | None) -> dict:
    env = {
        k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAXSNAKE_CACHE"))
    }
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=2"
    env["JAX_PLATFORMS"] = "cpu"
    env["MPLBACKEND"] = "Agg"
    env["JAXSNAKE_CACHE_DIR"] = "off" if cache is None else str(cache)
    return env


# The bare solve as a whole process: JAX's own cache, set as jaxsnake sets it.
_BARE_PROCESS = (
    "import sys, jax; sys.path.insert(0, {here!r}); import bench_compile as b; "
    "d = {cache!r}; "
    "d and jax.config.update('jax_compilation_cache_dir', d); "
    "d and jax.config.update('jax_persistent_cache_min_compile_time_secs', {min_time!r}); "
    "jax.block_until_ready(b._bare()())"
)


def _measure(case: str, cache: Path | None, out: Path, timeout: float) -> tuple[float, dict | None]:
    """Seconds of the case in a fresh process (its first call, or the whole process),
    and for a call its seconds by phase (`phases_of`; `None` for a command)."""
    env = _env(cache)
    kind = CASES[case][1]
    if kind == "call":
        if case in DIFFRAX_ONLY and cache is not None:
            # diffrax alone does not know JAXSNAKE_CACHE_DIR: the child sets JAX's cache
            cmd = [sys.executable, "-c", _child_with_cache(cache, case)]
        else:
            cmd = [sys.executable, str(Path(__file__).resolve()), "--child", case]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
        if proc.returncode != 0:
            raise RuntimeError(f"{case}: {proc.stderr.strip().splitlines()[-1:]}")
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        return result["first"], result["phases"]
    jaxsnake = [sys.executable, "-m", "jaxsnake"]
    if case == "bare_process":
        code = _BARE_PROCESS.format(here=str(HERE), cache=str(cache or ""), min_time=_min_compile_time())
        cmd = [sys.executable, "-c", code]
    elif case == "thesis_command":
        cmd = jaxsnake + ["thesis", "--no-figures", "--no-progress", "--out", str(out)]
    else:
        cmd = jaxsnake + ["simulate", "--preset", "drive", "--quiet", "--out", str(out)]
    t = time.perf_counter()
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - t
    if proc.returncode != 0:
        raise RuntimeError(f"{case}: exit {proc.returncode}: {proc.stderr.strip().splitlines()[-1:]}")
    return wall, None


def _min_compile_time() -> float:
    """The threshold jaxsnake's cache writes entries from (for the diffrax-only children,
    which must not import jaxsnake: its import sets XLA's flags)."""
    from jaxsnake._cache import MIN_COMPILE_TIME_SECS

    return MIN_COMPILE_TIME_SECS


def _child_with_cache(cache: Path, case: str = "bare") -> str:
    return (
        "import sys, jax; "
        f"jax.config.update('jax_compilation_cache_dir', {str(cache)!r}); "
        f"jax.config.update('jax_persistent_cache_min_compile_time_secs', {_min_compile_time()!r}); "
        f"sys.argv = ['bench_compile', '--child', {case!r}]; sys.path.insert(0, {str(HERE)!r}); "
        "import bench_compile; bench_compile.main()"
    )


def _reference(case: str) -> str:
    """The reference case of `case`: the bare solve for a call, the bare process for a
    command."""
    return "bare" if CASES[case][1] == "call" else COMMAND_REFERENCE


def run(quick: bool = False, timeout: float = 1800.0, cases=None, rounds: int = 1) -> list[dict]:
    """Measure `cases` (all, or `QUICK`) in `rounds` rounds.

    In each round every case's cold process comes right after a cold process of its
    reference (`_reference`), so that each ratio compares two processes started seconds
    apart. This machine's speed drifts by up to 1.7x within minutes (issue 9), and a
    reference measured once at the start of a run was minutes older than the cases after it.
    A case's figures are the medians over the rounds: its cold and warm seconds, its ratio
    (each round's cold over that round's paired reference) and its phases. A reference's own
    cold figure is the median of all its paired runs."""
    if rounds < 1:
        raise ValueError(f"rounds must be at least 1, got {rounds}")
    cases = list(cases or (QUICK if quick else CASES))
    if "bare" not in cases:
        cases.insert(0, "bare")
    if any(CASES[c][1] == "command" for c in cases) and COMMAND_REFERENCE not in cases:
        cases.insert(1, COMMAND_REFERENCE)
    references = [c for c in cases if c in ("bare", COMMAND_REFERENCE)]
    measured = [c for c in cases if c not in references]
    cold = {c: [] for c in cases}
    warm = {c: [] for c in cases}
    phases = {c: [] for c in cases}
    ratio = {c: [] for c in cases}
    phase_ratio = {c: [] for c in cases}
    scratch = Path(tempfile.mkdtemp(prefix="bench-compile-"))
    try:
        for r in range(rounds):
            for ref in references:  # the reference's own warm figure, once a round
                cache = scratch / f"cache-{ref}-{r}"
                t, ph = _measure(ref, cache, scratch / f"out-{ref}-{r}-cold", timeout)
                cold[ref].append(t)
                phases[ref].append(ph)
                warm[ref].append(_measure(ref, cache, scratch / f"out-{ref}-{r}-warm", timeout)[0])
            for case in measured:
                ref = _reference(case)
                # one cache per process pair: nothing shared between cases or rounds
                ref_cache = scratch / f"cache-{case}-{r}-ref"
                ref_cold, ref_phases = _measure(ref, ref_cache, scratch / f"out-{case}-{r}-ref", timeout)
                cold[ref].append(ref_cold)
                phases[ref].append(ref_phases)
                cache = scratch / f"cache-{case}-{r}"
                t, ph = _measure(case, cache, scratch / f"out-{case}-{r}-cold", timeout)
                cold[case].append(t)
                phases[case].append(ph)
                ratio[case].append(t / ref_cold)
                if ph:
                    phase_ratio[case].append({k: _over(v, ref_phases[k]) for k, v in ph.items()})
                warm[case].append(_measure(case, cache, scratch / f"out-{case}-{r}-warm", timeout)[0])
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    med = {c: _median(cold[c]) for c in cases}
    med_warm = {c: _median(warm[c]) for c in cases}
    exact = {c: (1.0 if c in references else _median(ratio[c])) for c in cases}
    over = {c: round(x, 2) for c, x in exact.items()}
    rows = []
    for case in cases:
        name, kind = CASES[case]
        ref_name = "bare diffrax, first call" if kind == "call" else "bare diffrax, whole process"
        if case not in references:
            # the reference chosen so that value / reference is the median paired ratio
            rows.append(
                dict(figure=f"{name}: cold", value=med[case], unit="s", reference=med[case] / exact[case],
                     reference_name=ref_name + " (cold, paired)", better="lower")
            )  # fmt: skip
        rows.append(
            dict(figure=f"{name}: cache warm", value=med_warm[case], unit="s", reference=med[case],
                 reference_name="the same, cold", better="lower")
        )  # fmt: skip
    info = dict(
        machine=f"{platform.machine()}, {os.cpu_count()} cores, CPU",
        rounds=rounds,
        cold_s={c: round(med[c], 3) for c in cases},
        warm_s={c: round(med_warm[c], 3) for c in cases},
        # every run, for the spread
        cold_runs_s={c: [round(t, 3) for t in cold[c]] for c in cases},
        # the convention: multiples of the bare solve (targets: simulate <= 2x,
        # batch and gradient <= 4x) and warm as a fraction of cold (targets 25%, 40%)
        cold_over_bare=over,
        cold_over_bare_runs={c: [round(x, 2) for x in ratio[c]] for c in measured},
        warm_over_cold={c: round(med_warm[c] / med[c], 3) for c in cases},
        # the cold first call by phase (`phases_of`), seconds and multiples of the paired
        # bare solve's, medians over the rounds
        cold_phases_s={
            c: {k: round(_median([p[k] for p in phases[c]]), 3) for k in PHASES}
            for c in cases
            if phases[c][0]
        },
        cold_phases_over_bare={
            c: {k: _median_or_none([p[k] for p in phase_ratio[c]]) for k in PHASES}
            for c in cases
            if phase_ratio[c]
        },
    )
    info["cold_phases_over_bare"]["bare"] = {k: 1.0 for k in PHASES}
    if "gradient" in cold and "bare_gradient" in cold:
        # the gradient against diffrax's own gradient of the bare solve, cold, round by round
        info["gradient_over_bare_gradient"] = round(
            _median([g / b for g, b in zip(cold["gradient"], cold["bare_gradient"], strict=True)]), 2
        )
    for row in rows:
        row["benchmark"] = "compile"
    rows.append(dict(benchmark="compile", figure="info", info=info))
    return rows


def _median(values) -> float:
    return float(statistics.median(values))


def _median_or_none(values) -> float | None:
    values = [v for v in values if v is not None]
    return round(_median(values), 2) if values else None


def _over(value: float, reference: float) -> float | None:
    return round(value / reference, 2) if reference > 0 else None


def _table(rows) -> str:
    info = rows[-1]["info"]
    phases, over = info["cold_phases_s"], info["cold_phases_over_bare"]
    lines = [
        f"{'case':58s} {'cold s':>8s} {'x bare':>7s} {'warm s':>8s} {'warm/cold':>9s}   "
        + "   ".join(f"{p + ' s (x bare)':>17s}" for p in PHASES)
    ]
    for case, cold in info["cold_s"].items():
        split = ""
        if case in phases:
            ratio = {p: "-" if over[case][p] is None else over[case][p] for p in PHASES}
            split = "   " + "   ".join(f"{phases[case][p]:7.2f} ({ratio[p]:>5}x)" for p in PHASES)
        lines.append(
            f"{CASES[case][0][:58]:58s} {cold:8.2f} {info['cold_over_bare'][case]:6.2f}x "
            f"{info['warm_s'][case]:8.2f} {100 * info['warm_over_cold'][case]:8.0f}%" + split
        )
    lines.append("(phases: the cold first call's tracing, lowering and XLA compilation, by JAX's events)")
    lines.append(
        "(x bare: each cold process over a bare one started just before it"
        + (f"; medians of {info['rounds']} rounds)" if info["rounds"] > 1 else ")")
    )
    if info["rounds"] > 1:
        for case, runs in info["cold_over_bare_runs"].items():
            lines.append(f"  {case}: x bare by round " + ", ".join(f"{x:.2f}" for x in runs))
    if "gradient_over_bare_gradient" in info:
        ratio = info["gradient_over_bare_gradient"]
        lines.append(f"the gradient, cold: {ratio:.2f}x diffrax's own gradient of the bare solve")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the bare solve and simulate (Lagrangian)")
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON line")
    parser.add_argument("--cases", nargs="*", choices=list(CASES), help="run these cases only")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds per process")
    parser.add_argument(
        "--rounds", type=int, default=1, help="repeat every measurement; medians over the rounds (default 1)"
    )
    parser.add_argument("--child", choices=list(CASES), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        _child(args.child)
        return
    rows = run(quick=args.quick, timeout=args.timeout, cases=args.cases, rounds=args.rounds)
    if args.json:
        print(_table(rows), file=sys.stderr)
        print(json.dumps(rows))
    else:
        print(_table(rows))


if __name__ == "__main__":
    main()
