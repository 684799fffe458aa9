"""The compiled CPU references of `bench_batch.py`: CyRK's numba DOP853 in a `numba.prange`
over the initial conditions, with two right-hand sides of the thesis problem (2.25):

- "user": the benchmark's hand-derived `numpy_rhs` under `@njit` (it builds the 7 × 7
  matrix (2.27) and calls `np.linalg.solve`), what a speed-minded user would write;
- "hand": the same equations with the saddle-point system [[A, Bᵀ], [B, 0]] solved in
  closed form by the Schur complement on the two constraint rows (A is the 5 × 5 mass
  matrix of L, B the two constraint rows); scalars only, no matrix is formed.

This module needs NumPy only (numba and CyRK for the loops: `pip install ".[bench]"`);
it imports no JAX, so `bench_batch.py` runs it in a process of its own:
`python benchmarks/_references.py IN.npz OUT.npz` reads sets of initial states `y0_k`
(n, 14) and the output times `ts`, and writes, for each right-hand side and set, the
states at `ts`, the
success flags, the right-hand-side evaluations and the wall time of the loop, and the
measured cost of one evaluation of each right-hand side.
"""

import inspect
import io
import sys
import time

import numpy as np

M_, R_, J0_, J1_ = 3.0, 0.5, 1.0, 1.0  # (2.25)
T1, TOL = 10.0, 1e-8
REPEATS = 3  # timed runs of each loop; the least counts
RIGHT_HAND_SIDES = ("user", "hand")  # `numpy_rhs`, `schur_rhs`
MAX_STEPS = 16384  # as bench_batch's (diffrax's max_steps): a loop stops there too
MISSING = "numba and CyRK are not installed: the CyRK reference rows are skipped (pip install '.[bench]')"


def missing() -> str | None:
    """Why the CyRK references cannot run here, or None when they can."""
    import importlib.util

    if importlib.util.find_spec("numba") is None or importlib.util.find_spec("CyRK") is None:
        return MISSING
    return None


def numpy_rhs(y):
    """y' for y = (q, q̇) of L₁ (2.8): M q̈ = f with M = (2.27) and the hand-derived
    f = ∂L₁/∂q − (d/dt M) q̇ (a = θ + φ, b = θ − φ):
    f_x = cos a ȧ λ̇₁ + cos b ḃ λ̇₂,  f_y = sin a ȧ λ̇₁ + sin b ḃ λ̇₂,
    f_θ = −λ̇₁(cos a ẋ + sin a ẏ) − λ̇₂(cos b ẋ + sin b ẏ) − r sin φ φ̇ (λ̇₁ − λ̇₂),  f_ψ = 0,
    f_φ = λ̇₁(−cos a ẋ − sin a ẏ + r sin φ θ̇) + λ̇₂(cos b ẋ + sin b ẏ − r sin φ θ̇)  (2.20),
    f_λ₁ = ȧ(cos a ẋ + sin a ẏ) − r sin φ φ̇ θ̇,  f_λ₂ = ḃ(cos b ẋ + sin b ẏ) + r sin φ φ̇ θ̇.
    Plain NumPy; the "user" reference runs it as it is under `@njit`."""
    th, ph = y[2], y[4]
    xd, yd, thd, _, phd, l1d, l2d = y[7:]
    a, b = th + ph, th - ph
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    sp, cp = np.sin(ph), np.cos(ph)
    m, r, J0, J1 = M_, R_, J0_, J1_
    M = np.array(
        [
            [m, 0.0, 0.0, 0.0, 0.0, -sa, -sb],
            [0.0, m, 0.0, 0.0, 0.0, ca, cb],
            [0.0, 0.0, m * r * r, J0, 0.0, -r * cp, r * cp],
            [0.0, 0.0, J0, J0, 0.0, 0.0, 0.0],
            [0.0, 0.0, 0.0, 0.0, 2 * J1, 0.0, 0.0],
            [-sa, ca, -r * cp, 0.0, 0.0, 0.0, 0.0],
            [-sb, cb, r * cp, 0.0, 0.0, 0.0, 0.0],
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
    return np.concatenate((y[7:], np.linalg.solve(M, f)))


def schur_rhs(y):
    """`numpy_rhs` with the 7 × 7 system solved in closed form. With A = diag(m, m,
    [[m r², J₀], [J₀, J₀]], 2J₁) and the constraint rows b₁ = (−sin a, cos a, −r cos φ, 0, 0),
    b₂ = (−sin b, cos b, r cos φ, 0, 0): g = A⁻¹f₁ (the (θ, ψ) block has the inverse
    w [[1, −1], [−1, m r²/J₀]], w = 1/(m r² − J₀)), the Schur complement S = B A⁻¹ Bᵀ
    (S₁₁ = S₂₂ = 1/m + w r² cos²φ, S₁₂ = cos 2φ / m − w r² cos²φ), λ̈ = S⁻¹(B g − f₂) and
    q̈ = g − A⁻¹Bᵀλ̈. Scalars only: the one array is the result."""
    th, ph = y[2], y[4]
    xd, yd, thd, phd, l1d, l2d = y[7], y[8], y[9], y[11], y[12], y[13]
    m, r, J0, J1 = M_, R_, J0_, J1_
    a, b = th + ph, th - ph
    sa, ca, sb, cb = np.sin(a), np.cos(a), np.sin(b), np.cos(b)
    sp, cp = np.sin(ph), np.cos(ph)
    ad, bd = thd + phd, thd - phd
    va, vb = ca * xd + sa * yd, cb * xd + sb * yd
    rsp = r * sp
    f0 = ca * ad * l1d + cb * bd * l2d
    f1 = sa * ad * l1d + sb * bd * l2d
    f2 = -l1d * va - l2d * vb - rsp * phd * (l1d - l2d)
    f4 = l1d * (rsp * thd - va) + l2d * (vb - rsp * thd)
    f5 = ad * va - rsp * phd * thd
    f6 = bd * vb + rsp * phd * thd
    u = 1.0 / m
    w = 1.0 / (m * r * r - J0)
    rcp = r * cp
    # g = A⁻¹ f₁ (f₃ = 0: the ψ row has no velocity terms)
    gx, gy, gth = u * f0, u * f1, w * f2
    gps, gph = -w * f2, f4 / (2.0 * J1)
    # S μ = B g − f₂
    c1 = -sa * gx + ca * gy - rcp * gth - f5
    c2 = -sb * gx + cb * gy + rcp * gth - f6
    k = w * rcp * rcp
    s11 = u + k
    s12 = u * (ca * cb + sa * sb) - k
    det = s11 * s11 - s12 * s12
    mu1 = (s11 * c1 - s12 * c2) / det
    mu2 = (s11 * c2 - s12 * c1) / det
    # q̈ = g − A⁻¹ Bᵀ μ
    h0 = -sa * mu1 - sb * mu2
    h1 = ca * mu1 + cb * mu2
    h2 = rcp * (mu2 - mu1)
    out = np.empty(14)
    out[:7] = y[7:]
    out[7] = gx - u * h0
    out[8] = gy - u * h1
    out[9] = gth - w * h2
    out[10] = gps + w * h2
    out[11] = gph
    out[12] = mu1
    out[13] = mu2
    return out


def build():
    """The compiled loops `{name: loop(y0s, ts, counts) -> (ys, ok)}` and right-hand sides
    `{name: rhs}` (numba-compiled; raises ImportError without numba or CyRK)."""
    import numba
    from CyRK import nbsolve_ivp

    rhs = dict(zip(RIGHT_HAND_SIDES, (numba.njit(numpy_rhs), numba.njit(schur_rhs)), strict=True))
    # CyRK >= 0.13 prints a deprecation notice in every call unless warnings=False; older
    # releases (the manylinux2014 wheels, up to 0.12) have no such argument.
    quiet = "warnings" in inspect.signature(getattr(nbsolve_ivp, "py_func", nbsolve_ivp)).parameters
    if quiet:

        @numba.njit
        def solve(diffeq, y0, ts, count):
            return nbsolve_ivp(
                diffeq, (ts[0], ts[-1]), y0, args=(count,), rtol=TOL, atol=TOL, rk_method=2, t_eval=ts,
                max_num_steps=MAX_STEPS, warnings=False,
            )  # fmt: skip

    else:

        @numba.njit
        def solve(diffeq, y0, ts, count):
            return nbsolve_ivp(
                diffeq, (ts[0], ts[-1]), y0, args=(count,), rtol=TOL, atol=TOL, rk_method=2, t_eval=ts,
                max_num_steps=MAX_STEPS,
            )  # fmt: skip

    loops = {}
    for name, f in rhs.items():

        def make(f):
            @numba.njit
            def diffeq(t, y, count):
                count[0] += 1  # one add per evaluation: how many the loop needed
                return f(y)

            @numba.njit(parallel=True)
            def loop(y0s, ts, counts):
                n = y0s.shape[0]
                ys = np.full((n, ts.size, y0s.shape[1]), np.nan)
                ok = np.zeros(n, np.bool_)
                for i in numba.prange(n):
                    res = solve(diffeq, y0s[i], ts, counts[i])
                    ok[i] = res.success
                    if res.success:
                        ys[i] = res.y.T
                return ys, ok

            return loop

        loops[name] = make(f)

    @numba.njit
    def cost_loop(f, states, repeats):
        acc = 0.0
        for _ in range(repeats):
            for j in range(states.shape[0]):
                acc += f(states[j])[9]
        return acc

    def cost(name, states, repeats=200):
        """Seconds per evaluation of a right-hand side on one core."""
        f = rhs[name]
        cost_loop(f, states[:1], 1)
        start = time.perf_counter()
        cost_loop(f, states, repeats)
        return (time.perf_counter() - start) / (repeats * states.shape[0])

    return loops, rhs, cost


def run_loops(sets: list[np.ndarray], ts: np.ndarray) -> dict:
    """Both loops on each set of initial states (k = 0, 1, …), timed `REPEATS` times
    after a compile on two conditions (the least counts), and the cost of one evaluation
    of each right-hand side: `serve` with those requests."""
    sets_k = range(len(sets))
    requests = [f"time {name} {k}" for name in RIGHT_HAND_SIDES for k in sets_k for _ in range(REPEATS)]
    return serve(sets, ts, requests, io.StringIO())


READY, SECONDS = "REFERENCES READY", "REFERENCE SECONDS"


def serve(sets: list[np.ndarray], ts: np.ndarray, requests, replies) -> dict:
    """The loops of `run_loops`, each timed when asked: for every line `time NAME K` read
    from `requests`, one run of loop NAME on set K, its seconds written to `replies`
    (`REFERENCE SECONDS s`), until a line `end`. The caller times its own side between
    the requests, so that both sides are measured in the same minutes (this machine's
    speed swings by 2x within minutes). Returns what `run_loops` returns, each loop's
    seconds the least of its runs."""
    import numba

    loops, _, cost = build()
    for loop in loops.values():
        loop(sets[0][:2], ts, np.zeros((2, 1), np.int64))  # compile
    out = {"threads": np.array(numba.get_num_threads())}
    print(READY, file=replies, flush=True)
    for line in requests:
        words = line.split()
        if not words or words[0] == "end":
            break
        name, k = words[1], int(words[2])
        counts = np.zeros((sets[k].shape[0], 1), np.int64)
        start = time.perf_counter()
        ys, ok = loops[name](sets[k], ts, counts)
        seconds = time.perf_counter() - start
        print(f"{SECONDS} {seconds!r}", file=replies, flush=True)
        key = f"{name}_{k}_seconds"
        out[key] = np.array(min(seconds, float(out.get(key, np.inf))))
        out[f"{name}_{k}_ys"], out[f"{name}_{k}_ok"], out[f"{name}_{k}_evals"] = ys, ok, counts[:, 0]
    states = np.concatenate([s[:32] for s in sets])
    for name in loops:
        out[f"{name}_cost"] = np.array(cost(name, states))
    return out


def main(argv=None) -> int:
    """`_references.py IN.npz OUT.npz [--serve]`: `run_loops`, or with `--serve` the loops
    timed on request (`serve`, requests on stdin, replies on stdout)."""
    argv = sys.argv[1:] if argv is None else argv
    why = missing()
    if why:
        print(why, file=sys.stderr)
        return 3
    data = np.load(argv[0])
    sets = [np.ascontiguousarray(data[f"y0_{k}"], np.float64) for k in range(int(data["num_sets"]))]
    ts = np.asarray(data["ts"], np.float64)
    out = serve(sets, ts, sys.stdin, sys.stdout) if "--serve" in argv[2:] else run_loops(sets, ts)
    np.savez(argv[1], **out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
