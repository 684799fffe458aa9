"""Benchmark: batch simulation of the thesis problem against a SciPy loop.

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

Run: `python benchmarks/bench_batch.py` (prints a table; `--json` prints the rows as
one JSON line for `jaxsnake bench`). It makes one host device per CPU core
(`XLA_FLAGS=--xla_force_host_platform_device_count`) before JAX starts.
"""

import os
import sys

if "jax" not in sys.modules:
    os.environ.setdefault("XLA_FLAGS", f"--xla_force_host_platform_device_count={os.cpu_count() or 1}")

import argparse  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402
import warnings  # noqa: E402

import diffrax  # noqa: E402
import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from _harness import report, timed  # noqa: E402

import jaxsnake as js  # noqa: E402

M_, R_, J0_, J1_ = 3.0, 0.5, 1.0, 1.0  # (2.25)
T1, NUM_OUT, TOL, MAX_STEPS = 10.0, 101, 1e-8, 16384


class _TooManySteps(Exception):
    pass


def numpy_rhs(y):
    """y' for y = (q, q̇) of L₁ (2.8): M q̈ = f with M = (2.27) and the hand-derived
    f = ∂L₁/∂q − (d/dt M) q̇ (a = θ + φ, b = θ − φ):
    f_x = cos a ȧ λ̇₁ + cos b ḃ λ̇₂,  f_y = sin a ȧ λ̇₁ + sin b ḃ λ̇₂,
    f_θ = −λ̇₁(cos a ẋ + sin a ẏ) − λ̇₂(cos b ẋ + sin b ẏ) − r sin φ φ̇ (λ̇₁ − λ̇₂),  f_ψ = 0,
    f_φ = λ̇₁(−cos a ẋ − sin a ẏ + r sin φ θ̇) + λ̇₂(cos b ẋ + sin b ẏ − r sin φ θ̇)  (2.20),
    f_λ₁ = ȧ(cos a ẋ + sin a ẏ) − r sin φ φ̇ θ̇,  f_λ₂ = ḃ(cos b ẋ + sin b ẏ) + r sin φ φ̇ θ̇."""
    th, ph = y[2], y[4]
    xd, yd, thd, _, phd, l1d, l2d = y[7:]
    a, b = th + ph, th - ph
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    sp, cp = np.sin(ph), np.cos(ph)
    m, r, J0, J1 = M_, R_, J0_, J1_
    M = np.array(
        [
            [m, 0, 0, 0, 0, -sa, -sb],
            [0, m, 0, 0, 0, ca, cb],
            [0, 0, m * r * r, J0, 0, -r * cp, r * cp],
            [0, 0, J0, J0, 0, 0, 0],
            [0, 0, 0, 0, 2 * J1, 0, 0],
            [-sa, ca, -r * cp, 0, 0, 0, 0],
            [-sb, cb, r * cp, 0, 0, 0, 0],
        ]
    )
    ad, bd = thd + phd, thd - phd
    f = np.array(
        [
            ca * ad * l1d + cb * bd * l2d,
            sa * ad * l1d + sb * bd * l2d,
            -l1d * (ca * xd + sa * yd) - l2d * (cb * xd + sb * yd) - r * sp * phd * (l1d - l2d),
            0.0,
            l1d * (-ca * xd - sa * yd + r * sp * thd) + l2d * (cb * xd + sb * yd - r * sp * thd),
            ad * (ca * xd + sa * yd) - r * sp * phd * thd,
            bd * (cb * xd + sb * yd) + r * sp * phd * thd,
        ]
    )
    return np.concatenate([y[7:], np.linalg.solve(M, f)])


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


def initial_conditions(n: int, seed: int = 0):
    params = js.SnakeboardParams.thesis()
    rng = np.random.default_rng(seed)
    phi = rng.uniform(-0.4, 0.4, n)
    p5 = rng.normal(0.0, 0.3, n)
    states = jax.jit(jax.vmap(lambda a, b: js.initial_state_from_momenta(params, phi=a, phidot=b)[:2]))
    q0, qdot0 = states(jnp.asarray(phi), jnp.asarray(p5 / (2 * J1_)))
    return params, np.asarray(q0), np.asarray(qdot0)


def run(
    quick: bool = False, chunk_size: int = 1024, lanes: int = 32, scipy_every: int | None = None
) -> list[dict]:
    """The figures of this benchmark, each next to its reference where there is one."""
    warnings.simplefilter("ignore", js.PhysicalityWarning)
    n = 256 if quick else 1024
    stride = scipy_every or (8 if quick else 1)
    params, q0, qdot0 = initial_conditions(n)
    ts = jnp.linspace(0.0, T1, NUM_OUT)
    # Dopri8 needs ~3.5x fewer steps than Tsit5 at 1e-8 (median 112 vs 387 here): measured
    # 1.24x the Tsit5 batch throughput, end states equal to 6e-7. Its stages unrolled
    # (js.UnrolledRungeKutta, the same method in fewer XLA kernels): 1.17x again, for a
    # compile about twice as long.
    kw = dict(
        t1=T1, ts=ts, rtol=TOL, atol=TOL, max_steps=MAX_STEPS, linear_solver="schur",
        solver=js.UnrolledRungeKutta(diffrax.Dopri8()),
    )  # fmt: skip
    ndev = len(jax.devices())
    rows = []

    def batch(devices=None, **extra):
        return js.simulate_batch(
            params,
            q0,
            qdot0,
            chunk_size=chunk_size,
            lanes=lanes,
            cost_hint="speed",
            progress=False,
            devices=devices,
            **kw,
            **extra,
        )

    first, t_first = timed(batch)
    traj, t_batch = timed(batch)
    timed(lambda: batch(devices=jax.devices()[:1]))  # compile for the one-device mesh
    _, t_batch_1dev = timed(lambda: batch(devices=jax.devices()[:1]))
    _, t_noevent = timed(lambda: batch(stop_at_singularity=False))
    _, t_noevent = timed(lambda: batch(stop_at_singularity=False))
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

    # One trajectory after compilation: `simulate`, and a batch of one.
    # what `simulate` of one board costs with the stock Dopri8 (the unrolled stages pay
    # off in batches; for one trajectory they run slower on this CPU)
    single_kw = dict(kw, solver=diffrax.Dopri8())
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
        lanes=lanes,
        solver="UnrolledRungeKutta(Dopri8), linear_solver='schur', cost_hint='speed', pool of lanes",
    )
    for row in rows:
        row["benchmark"] = "batch"
    rows.append(dict(benchmark="batch", figure="info", info=info))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="256 trajectories instead of 1024")
    parser.add_argument("--chunk-size", type=int, default=1024)
    parser.add_argument("--lanes", type=int, default=32, help="lanes of each device's pool")
    parser.add_argument("--scipy-every", type=int, default=None, help="time SciPy on every k-th condition")
    parser.add_argument("--json", action="store_true", help="print the rows as one JSON line")
    args = parser.parse_args(argv)
    rows = run(quick=args.quick, chunk_size=args.chunk_size, lanes=args.lanes, scipy_every=args.scipy_every)
    report("batch", rows, args.json)


if __name__ == "__main__":
    main()
