"""`jaxsnake thesis --out DIR`: reproduce the thesis's Chapter 2 example (figures and data).

Integrates L₁ (2.8) with (2.25) on [0, 10] s by the Euler–Lagrange equations (2.10) and by
Hamilton's equations (2.29), writes `thesis_lagrangian.csv`, `thesis_hamiltonian.csv`,
Figures 2.2–2.17 (`fig2_2_x.png` … `fig2_17_p5.png`) and a comparison figure, and prints a
summary: the largest difference between the formulations, the energy drift, the constraint
values G₁, G₂ and the drift of the conserved momenta.
"""

import argparse
import warnings

from tqdm.auto import tqdm

from ..systems import PhysicalityWarning, SnakeboardParams
from ..thesis import DEFAULT_INITIAL, DEFAULT_MOMENTA, reproduce_thesis, write_thesis_csv
from ._output import OutputDir, add_output_arguments


def add_parser(subparsers) -> argparse.ArgumentParser:
    parser = subparsers.add_parser(
        "thesis",
        help="reproduce the thesis's Figures 2.2-2.17 and data",
        description=__doc__.splitlines()[0],
    )
    add_output_arguments(parser, help="output directory (created if missing)")
    init = parser.add_argument_group("initial values at t = 0 (defaults: the reproduction's choice)")
    units = dict(x="m", y="m", theta="rad", psi="rad", phi="rad", lambda1="kg m", lambda2="kg m")
    units.update(thetadot="rad/s", phidot="rad/s")
    for name, value in DEFAULT_INITIAL.items():
        init.add_argument(f"--{name}", type=float, default=value, help=f"[{units[name]}] (default {value})")
    mom = parser.add_argument_group("conserved momenta p1, p2, p4, p6, p7 (2.30) (defaults (2.25))")
    for name, value in DEFAULT_MOMENTA.items():
        mom.add_argument(f"--{name}", type=float, default=value, help=f"(default {value})")
    par = parser.add_argument_group("board parameters (defaults (2.25))")
    par.add_argument("--m", type=float, default=3.0, help="mass [kg] (default 3)")
    par.add_argument("--r", type=float, default=0.5, help="centre-to-axle distance [m] (default 0.5)")
    par.add_argument("--J0", type=float, default=1.0, help="rotor inertia [kg m^2] (default 1)")
    par.add_argument("--J1", type=float, default=1.0, help="wheel inertia [kg m^2] (default 1)")
    par.add_argument("--J", type=float, default=None, help="board inertia [kg m^2] (default: I = m r^2)")
    num = parser.add_argument_group("integration")
    num.add_argument("--t1", type=float, default=10.0, help="final time [s] (default 10)")
    num.add_argument("--num-points", type=int, default=501, help="output times in [0, t1] (default 501)")
    num.add_argument("--rtol", type=float, default=1e-10, help="relative tolerance (default 1e-10)")
    num.add_argument("--atol", type=float, default=1e-10, help="absolute tolerance (default 1e-10)")
    parser.add_argument("--no-figures", action="store_true", help="write the CSV files only")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PhysicalityWarning)
        params = SnakeboardParams(m=args.m, r=args.r, J0=args.J0, J1=args.J1, J=args.J)
    unphysical = any(issubclass(w.category, PhysicalityWarning) for w in caught)
    values = {k: getattr(args, k) for k in (*DEFAULT_INITIAL, *DEFAULT_MOMENTA)}
    stages = 3 + (0 if args.no_figures else 17)
    with OutputDir.open(args, "thesis") as out:
        with tqdm(total=stages, desc="jaxsnake thesis", disable=args.no_progress, leave=False) as bar:
            bar.set_postfix_str("integrating")
            repro = reproduce_thesis(
                params, t1=args.t1, num_points=args.num_points, rtol=args.rtol, atol=args.atol, **values
            )
            bar.update(2)
            csv_paths = [out.dest / p.name for p in write_thesis_csv(repro, out.staging)]
            bar.update(1)
            figures = []
            if not args.no_figures:
                from ..plotting import save_thesis_figures

                bar.set_postfix_str("figures")
                figures = save_thesis_figures(repro, out.staging, progress=bar.update)
        s = repro.summary()
        ok = s["status_lagrangian"] == s["status_hamiltonian"] == "success"
        out.commit(
            status="success" if ok else "stopped_early",
            detail=f"lagrangian {s['status_lagrangian']}, hamiltonian {s['status_hamiltonian']}",
            exit_code=0 if ok else 1,
        )
    c = repro.momenta
    print(
        f"thesis example: m={args.m:g} r={args.r:g} J0={args.J0:g} J1={args.J1:g}"
        + ("" if args.J is None else f" J={args.J:g}")
        + ", "
        + " ".join(f"{k}={v:g}" for k, v in c.items())
        + f", theta0={args.theta:g} phi0={args.phi:g} thetadot0={args.thetadot:g} phidot0={args.phidot:g}"
        + f", t in [0, {args.t1:g}] s, {s['num_points']} points"
    )
    print(
        f"status: lagrangian {s['status_lagrangian']} (t_stop {s['t_stop_lagrangian']:g} s), "
        f"hamiltonian {s['status_hamiltonian']} (t_stop {s['t_stop_hamiltonian']:g} s)"
    )
    print(f"max |q_lagrangian - q_hamiltonian| = {s['max_difference']:.3e}")
    print(
        f"energy H = {s['energy_lagrangian']:.10g} J, drift max |H(t) - H(0)|: "
        f"lagrangian {s['energy_drift_lagrangian']:.3e}, hamiltonian {s['energy_drift_hamiltonian']:.3e}"
    )
    print(f"conserved momenta p1 p2 p4 p6 p7: max |p - c| = {s['momentum_drift']:.3e}")
    print(
        f"constraints: G1 = {s['G1']:.12g} (c6 = {c['c6']:g}), G2 = {s['G2']:.12g} (c7 = {c['c7']:g}), "
        f"max |G - (c6, c7)| = {s['G_drift']:.3e}"
        + (
            ""
            if c["c6"] == c["c7"] == 0
            else "; the wheels slip at this constant rate (G = 0 needs c6 = c7 = 0)"
        )
    )
    if unphysical:
        print("note: these parameters make L's kinetic energy indefinite (I <= J0): not a physical board")
    print(f"wrote {csv_paths[0]}, {csv_paths[1]}" + (f" and {len(figures)} figures" if figures else ""))
    return 0 if ok else 1
