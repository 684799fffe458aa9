"""`jaxsnake simulate`: one snakeboard run with gait inputs, written as CSV, plots and a GIF.

    jaxsnake simulate --preset drive --out runs/drive
    jaxsnake simulate --model extended --inputs torque --psi 0.02,1.0 --phi 0.001,1.0,1.57 \\
        --params m=6,r=0.3,J0=0.167,J1=0.00167,J=0.06 --t1 10 --out runs/torque
"""

import math
import sys
from pathlib import Path

import numpy as np

from ._output import OutputDir, add_output_arguments

PARAM_PRESETS = ("realistic", "thesis", "gait_study")
PARAM_KEYS = ("m", "r", "J0", "J1", "J")
GAIT_PRESETS = ("drive", "rotate", "park")
# Above this many output rows the integration shows a diffrax progress bar.
PROGRESS_ROWS = 2000


def parse_gait_spec(text: str, name: str) -> tuple[float, ...]:
    """ "A,OMEGA[,PHASE]" → floats; `ValueError` naming the option otherwise."""
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"--{name} must be A,OMEGA[,PHASE] (numbers), got {text!r}") from None
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise ValueError(f"--{name} must be A,OMEGA[,PHASE] (2 or 3 finite numbers), got {text!r}")
    return values


def parse_params(text: str):
    """A preset name (`realistic`, `thesis`, `gait_study`) or `m=..,r=..,J0=..,J1=..[,J=..]`
    (J omitted: the thesis's I = m r²)."""
    from ..systems import SnakeboardParams

    name = text.strip().replace("-", "_")
    if name in PARAM_PRESETS:
        return getattr(SnakeboardParams, name)()
    values = {}
    for item in text.split(","):
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or key not in PARAM_KEYS:
            raise ValueError(
                f"--params must be one of {', '.join(PARAM_PRESETS)} or "
                f"m=..,r=..,J0=..,J1=..[,J=..], got {text!r}"
            )
        try:
            values[key] = float(value)
        except ValueError:
            raise ValueError(f"--params {key} must be a number, got {value!r}") from None
    missing = [k for k in PARAM_KEYS[:4] if k not in values]
    if missing:
        raise ValueError(f"--params is missing {', '.join(missing)}")
    return SnakeboardParams(**values)


def build_gait(args):
    from ..inputs import SinusoidalGait
    from ..systems import drive_gait, park_gait, rotate_gait

    if args.preset is not None and (args.psi is not None or args.phi is not None):
        raise ValueError("give either --preset or --psi/--phi, not both")
    if args.psi is not None or args.phi is not None:
        if args.psi is None or args.phi is None:
            raise ValueError("--psi and --phi must be given together")
        return SinusoidalGait.from_specs(
            psi=parse_gait_spec(args.psi, "psi"), phi=parse_gait_spec(args.phi, "phi")
        )
    presets = {"drive": drive_gait, "rotate": rotate_gait, "park": park_gait}
    return presets[args.preset or "drive"]()


def output_times(t1: float, dt: float) -> np.ndarray:
    """t = 0, dt, 2dt, … ≤ t1."""
    if not (math.isfinite(t1) and t1 > 0):
        raise ValueError(f"--t1 must be positive, got {t1}")
    if not (math.isfinite(dt) and 0 < dt <= t1):
        raise ValueError(f"--dt must be positive and at most --t1, got {dt}")
    n = int(math.floor(t1 / dt + 1e-9)) + 1
    return dt * np.arange(n)


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="simulate the snakeboard with a gait and write CSV, plots and a GIF",
        description=(
            "Simulate the snakeboard from rest at the origin (heading 0) under a sinusoidal gait, "
            "as a prescribed shape psi(t), phi(t) or as torques u_psi, u_phi [N m]. Writes "
            "DIR/trajectory.csv, DIR/path.png, DIR/coordinates.png, DIR/trajectory.gif and "
            "DIR/manifest.json (written last). Exit status 1 if the run stopped early."
        ),
    )
    p.add_argument("--model", choices=("nonholonomic", "extended"), default="nonholonomic")
    p.add_argument("--inputs", choices=("shape", "torque"), default="shape")
    p.add_argument("--psi", metavar="A,OMEGA[,PHASE]", help="rotor gait: a sin(omega t + phase)")
    p.add_argument("--phi", metavar="A,OMEGA[,PHASE]", help="wheel gait: a sin(omega t + phase)")
    p.add_argument(
        "--preset",
        choices=GAIT_PRESETS,
        help="a gait preset (default drive); tuned as shape gaits (with --inputs torque: amplitudes in N m)",
    )
    p.add_argument(
        "--params",
        default="realistic",
        help="parameter preset (realistic, thesis, gait_study) or m=..,r=..,J0=..,J1=..[,J=..]",
    )
    p.add_argument("--t1", type=float, default=20.0, help="end time [s] (default 20)")
    p.add_argument("--dt", type=float, default=0.01, help="CSV row spacing [s] (default 0.01)")
    p.add_argument("--frames", type=int, default=60, help="GIF frames (default 60)")
    p.add_argument("--boards", type=int, default=8, help="boards drawn along the path plot (default 8)")
    add_output_arguments(p)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(run=run)


def write_csv(path: Path, traj) -> int:
    """t, coordinates, velocities (…dot), λ (nonholonomic: the multipliers; extended: the
    coordinates λ₁, λ₂) and the torques u_psi, u_phi; rows up to the stop."""
    valid = np.asarray(traj.valid) & np.all(np.isfinite(np.asarray(traj.q)), axis=1)
    names = list(traj.coordinate_names)
    cols = [np.asarray(traj.ts)[:, None], np.asarray(traj.q), np.asarray(traj.qdot)]
    header = ["t", *names, *(f"{n}dot" for n in names)]
    if traj.multipliers is not None:
        cols.append(np.asarray(traj.multipliers))
        header += [f"lambda{i + 1}" for i in range(traj.multipliers.shape[1])]
    if traj.torques is not None:
        cols.append(np.asarray(traj.torques))
        header += [f"u_{n}" for n in traj.system.actuated]
    table = np.concatenate(cols, axis=1)[valid]
    np.savetxt(path, table, delimiter=",", header=",".join(header), comments="", fmt="%.17g")
    return int(valid.sum())


def run(args) -> int:
    import matplotlib

    matplotlib.use("Agg")

    from ..inputs import PrescribedShape, Torque
    from ..systems import Snakeboard

    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    if args.boards < 0:
        raise ValueError(f"--boards must be non-negative, got {args.boards}")
    params = parse_params(args.params)
    gait = build_gait(args)
    ts = output_times(args.t1, args.dt)
    board = Snakeboard(params)
    control = PrescribedShape(gait) if args.inputs == "shape" else Torque(gait)
    n = 5 if args.model == "nonholonomic" else 7
    long_run = len(ts) > PROGRESS_ROWS and not args.quiet
    with OutputDir.open(args, "simulate") as out:
        status = _write_outputs(args, out, board, control, ts, n, long_run)
    return 0 if status == "success" else 1


def _write_outputs(args, out, board, control, ts, n, long_run) -> str:
    """Simulate, write the files into `out` and commit; returns the status name."""
    import diffrax
    import jax.numpy as jnp
    import matplotlib.pyplot as plt

    from ..plotting import animate_board, plot_coordinates, plot_path
    from ..simulation import simulate

    traj = simulate(
        board,
        jnp.zeros(n),
        jnp.zeros(n),
        t1=float(ts[-1]),
        ts=jnp.asarray(ts),
        model=args.model,
        control=control,
        progress_meter=diffrax.TqdmProgressMeter() if long_run else None,
    )
    rows = write_csv(out / "trajectory.csv", traj)

    title = f"{args.model} model, {args.inputs} inputs"
    ax = plot_path(traj, boards=args.boards, title=f"path of the board ({title})")
    ax.figure.savefig(out / "path.png", dpi=100)
    plt.close(ax.figure)
    fig = plot_coordinates(traj, names=board.coordinates, title=f"coordinates ({title})")
    fig.savefig(out / "coordinates.png", dpi=100)
    plt.close(fig)

    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=min(args.frames, rows), desc="writing GIF", file=sys.stderr, leave=False)
    animate_board(
        traj,
        out / "trajectory.gif",
        frames=args.frames,
        title=f"snakeboard ({args.model})",
        progress=None if bar is None else (lambda i, total: bar.update(1)),
    )
    if bar is not None:
        bar.close()

    stopped = traj.status_name != "success"
    out.commit(
        status="stopped_early" if stopped else "success",
        detail=f"{traj.status_name} at t = {float(traj.t_stop):.17g} s",
        exit_code=1 if stopped else 0,
    )
    q = np.asarray(traj.q_final)
    print(
        f"{traj.status_name} at t = {float(traj.t_stop):.3f} s: x = {q[0]:.4f} m, y = {q[1]:.4f} m, "
        f"theta = {q[2]:.4f} rad; {rows} rows -> {out.dest / 'trajectory.csv'}, path.png, "
        "coordinates.png, trajectory.gif, manifest.json"
    )
    if stopped:
        print(
            f"jaxsnake: warning: the integration stopped early ({traj.status_name}); the outputs end there",
            file=sys.stderr,
        )
    return traj.status_name
