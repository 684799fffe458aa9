"""`jaxsnake constraints`: Dirac's and Güler's analysis of a shipped singular Lagrangian.

jaxsnake constraints --system landau
jaxsnake constraints --system gauge --json --out runs/gauge --simulate --t1 5

Prints the report; with `--out DIR` also writes DIR/analysis.json (and with `--simulate`
DIR/trajectory.csv), through the safe-output module every command shares (`--out` checked
before the work, `--force`, staged files, `manifest.json` last).
"""

import json
import math

import numpy as np

from ._output import OutputDir, add_output_arguments

SYSTEM_NAMES = ("snakeboard-mu", "disk-mu", "landau", "gauge")


def add_parser(subparsers) -> None:
    p = subparsers.add_parser(
        "constraints",
        help="constraint analysis (Dirac, Hamilton-Jacobi/Güler) of a singular Lagrangian",
        description=(
            "Analyse a shipped singular Lagrangian: Hessian rank (1.78), the regular/singular split, "
            "primary constraints (1.79), the constraints the integrability conditions generate, their "
            "classes, and integrability. Prints the report and writes DIR/analysis.json; with "
            "--simulate integrates the complete system along t and writes DIR/trajectory.csv."
        ),
    )
    p.add_argument("--system", required=True, choices=SYSTEM_NAMES, help="the example system")
    p.add_argument("--json", action="store_true", help="print the report as JSON instead of text")
    add_output_arguments(p, "output directory for analysis.json (and trajectory.csv)", required=False)
    p.add_argument("--simulate", action="store_true", help="integrate the complete system")
    p.add_argument("--t1", type=float, default=None, help="end time [s] (with --simulate)")
    p.add_argument("--dt", type=float, default=0.02, help="CSV row spacing [s] (default 0.02)")
    p.set_defaults(run=run)


def run(args) -> int:
    if args.simulate:
        if args.t1 is None:
            raise ValueError("--simulate needs --t1")
        if not (math.isfinite(args.t1) and args.t1 > 0):
            raise ValueError(f"--t1 must be positive, got {args.t1}")
        if not (math.isfinite(args.dt) and 0 < args.dt <= args.t1):
            raise ValueError(f"--dt must be positive and at most --t1, got {args.dt}")
        if args.out is None:
            raise ValueError("--simulate needs --out DIR (for trajectory.csv)")
    elif args.t1 is not None:
        raise ValueError("--t1 needs --simulate")
    if args.out is None:
        return _analyse(args, None)
    with OutputDir.open(args, "constraints") as out:
        code = _analyse(args, out)
        out.commit()
    return code


def _analyse(args, out) -> int:
    """The analysis (and with --simulate the integration) of `args.system`, printed, and
    written into `out` when given."""
    import jax.numpy as jnp

    from ..analysis import analyze_constraints, save_report
    from ..simulation import integrate_guler
    from ..systems import SINGULAR_EXAMPLES

    system = SINGULAR_EXAMPLES[args.system]()
    q, qdot = system.initial_state()
    guler, report = analyze_constraints(
        system.lagrangian,
        q,
        qdot,
        system.coordinates,
        name=args.system,
        description=system.description(),
    )
    if out is not None:
        save_report(report, out / "analysis.json")
    print(json.dumps(report.to_dict(), indent=2) if args.json else str(report))
    if args.simulate:
        rows = int(math.floor(args.t1 / args.dt + 1e-9)) + 1
        ts = args.dt * np.arange(rows)
        traj = integrate_guler(guler, q, t1=float(ts[-1]) if rows > 1 else args.t1, ts=jnp.asarray(ts),
                               times=system.times)  # fmt: skip
        if int(traj.result) != 0:
            raise ValueError(f"the integration failed (diffrax result {int(traj.result)})")
        table = np.concatenate([ts[:, None], np.asarray(traj.q)], axis=1)
        header = ",".join(("t", *system.coordinates))
        np.savetxt(out / "trajectory.csv", table, delimiter=",", header=header, comments="", fmt="%.17g")
        if not args.json:
            print(f"{rows} rows -> {out.dest / 'trajectory.csv'}")
    return 0
