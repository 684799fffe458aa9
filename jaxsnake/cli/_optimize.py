"""`jaxsnake optimize`: the drive and park gait optimisations, written as JSON, plots and a GIF.

    jaxsnake optimize --task drive --out runs/drive
    jaxsnake optimize --task park --out runs/park --iters 100 --outer 8
    jaxsnake optimize --task park --out runs/park2 --init runs/park/result.json
    jaxsnake optimize --task drive --out runs/drive5 --starts 5

The default optimiser is the bound-aware quasi-Newton method (projected L-BFGS); with
--starts N it runs N starts (the shipped or --init gait, then seeded random ones) in one
batched gradient call per round and keeps the best. Writes DIR/result.json (gait, model
parameters, objective, final (x, y, θ), optimiser, stopping reason, iterations,
simulation equivalents, final projected-gradient norm, and per start the same),
DIR/loss.png, DIR/paths.png (before and after), DIR/animation.gif and DIR/manifest.json
(written last). Exit status 1 if the optimised gait's trajectory stops early. Progress and
warnings (a run stopped on its iteration limit is not converged) go to stderr.
"""

import math
import sys

from ._output import OutputDir, add_output_arguments

TASKS = ("drive", "park")
OPTIMIZERS = ("projected-lbfgs", "adam", "lbfgs")


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "optimize",
        help="optimise a snakeboard gait (drive: maximise x(4π); park: reach (0, 0.25, 0) with least effort)",
        description=__doc__,
    )
    parser.add_argument("--task", required=True, choices=TASKS, help="which task")
    add_output_arguments(parser)
    parser.add_argument("--iters", type=int, default=None, help="iterations (per outer step for park)")
    parser.add_argument("--outer", type=int, default=8, help="park: augmented-Lagrangian outer steps")
    parser.add_argument(
        "--optimizer",
        choices=OPTIMIZERS,
        default="projected-lbfgs",
        help="projected-lbfgs (default: bound-aware quasi-Newton), adam (drive: with projection), "
        "lbfgs (optax.lbfgs)",
    )
    parser.add_argument("--starts", type=int, default=1, help="starts run together (projected-lbfgs)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the random starts")
    parser.add_argument(
        "--gtol", type=float, default=1e-6, help="stop when the projected-gradient norm is below this"
    )
    parser.add_argument(
        "--bounds",
        type=float,
        nargs=2,
        default=None,
        metavar=("A_PSI", "A_PHI"),
        help="drive: |a_psi| <= A_PSI, |a_phi| <= A_PHI (default 1.5 1.0)",
    )
    parser.add_argument("--lr", type=float, default=0.05, help="Adam learning rate")
    parser.add_argument("--outputs", type=int, default=65, help="output times over [0, 4π]")
    parser.add_argument("--rtol", type=float, default=1e-8, help="integration tolerance (rtol = atol)")
    parser.add_argument("--tol", type=float, default=1e-4, help="park: tolerance on the final pose")
    parser.add_argument("--init", default=None, help="start from the gait of a result.json")
    parser.add_argument("--frames", type=int, default=40, help="animation frames")
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.set_defaults(run=run)
    return parser


def _check(args):
    if args.iters is not None and args.iters < 1:
        raise ValueError(f"--iters must be at least 1, got {args.iters}")
    if args.outer < 1:
        raise ValueError(f"--outer must be at least 1, got {args.outer}")
    if not (math.isfinite(args.lr) and args.lr > 0):
        raise ValueError(f"--lr must be positive, got {args.lr}")
    if args.outputs < 3:
        raise ValueError(f"--outputs must be at least 3, got {args.outputs}")
    if not (math.isfinite(args.rtol) and 0 < args.rtol < 1e-2):
        raise ValueError(f"--rtol must lie in (0, 1e-2), got {args.rtol}")
    if not (math.isfinite(args.tol) and args.tol > 0):
        raise ValueError(f"--tol must be positive, got {args.tol}")
    if args.frames < 1:
        raise ValueError(f"--frames must be at least 1, got {args.frames}")
    if args.starts < 1:
        raise ValueError(f"--starts must be at least 1, got {args.starts}")
    if args.starts > 1 and args.optimizer != "projected-lbfgs":
        raise ValueError(f"--starts {args.starts} needs --optimizer projected-lbfgs")
    if not (math.isfinite(args.gtol) and args.gtol > 0):
        raise ValueError(f"--gtol must be positive, got {args.gtol}")
    if args.bounds is not None and args.task != "drive":
        raise ValueError("--bounds applies to the drive task only")


def _finite_or_none(v):
    return float(v) if v is not None and math.isfinite(v) else None


def _median_time(fn, repeat: int = 7) -> float:
    import time

    import jax

    jax.block_until_ready(fn())
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2]


def run(args) -> int:
    _check(args)
    import matplotlib

    matplotlib.use("Agg")

    from .. import optimize as opt
    from ..inputs import FourierGait, SinusoidalGait

    gait0 = None
    if args.init is not None:
        gait0, _, _ = opt.load_result(args.init)
        wanted = SinusoidalGait if args.task == "drive" else FourierGait
        if not isinstance(gait0, wanted):
            raise ValueError(
                f"--init {args.init} holds a {type(gait0).__name__}; "
                f"task {args.task} needs a {wanted.__name__}"
            )
    with OutputDir.open(args, "optimize") as out:
        return _optimize_and_write(args, out, gait0)


def _optimize_and_write(args, out, gait0) -> int:
    """Optimise, write the files into `out` and commit; returns the exit status."""
    import equinox as eqx
    import matplotlib.pyplot as plt

    from .. import optimize as opt
    from ..plotting import animate_board, plot_before_after, plot_loss_curve

    problem = opt.task_problem(args.outputs, args.rtol)
    progress = not args.no_progress
    optimizer = args.optimizer
    if optimizer == "projected-lbfgs":
        optax_opt = opt.ProjectedLBFGS()
    else:
        optax_opt = opt._tasks.adam(args.lr) if optimizer == "adam" else opt._tasks.lbfgs()
    extra = {}
    if args.task == "drive":
        if args.bounds is None:
            bounds = opt._tasks.drive_bounds("tanh" if optimizer == "lbfgs" else "project")
        else:
            a_psi, a_phi = args.bounds
            bounds = opt.Box.around(
                opt.drive_initial_gait(),
                {"amplitude": ([-a_psi, -a_phi], [a_psi, a_phi])},
                method="tanh" if optimizer == "lbfgs" else "project",
            )
        starts = opt._tasks.drive_starts(args.starts, args.seed, first=gait0)
        kwargs = dict(bounds=bounds, trainable=opt._tasks.drive_trainable(), max_iters=args.iters or 150)
        if optimizer == "projected-lbfgs":
            multi = opt.optimize_gait_multistart(
                problem, opt._tasks.drive_objective(), starts, optax_opt, gtol=args.gtol,
                progress=progress, desc="drive", **kwargs,
            )  # fmt: skip
        else:
            one = opt.optimize_gait(
                problem, opt._tasks.drive_objective(), starts[0], optax_opt, progress=progress,
                desc="drive", **kwargs,
            )  # fmt: skip
            multi = opt.MultiStartResult((one,), 0)
        objectives = [-float(r.loss) for r in multi.results]  # x(4π)
        extra["objective_name"] = "x(4π) [m], maximised"
    else:
        starts = opt._tasks.park_starts(args.starts, args.seed, first=gait0)
        kwargs = dict(
            tol=args.tol,
            penalty=opt._tasks.PARK_PENALTY,
            max_outer=args.outer,
            max_iters=args.iters or 100,
            trainable=opt._tasks.park_trainable(),
            progress=progress,
        )
        if optimizer == "projected-lbfgs":
            multi = opt.optimize_gait_constrained_multistart(
                problem, opt._tasks.park_cost(), opt._tasks.park_constraint(), starts, optax_opt,
                gtol=args.gtol, **kwargs,
            )  # fmt: skip
        else:
            one, residual = opt.optimize_gait_constrained(
                problem, opt._tasks.park_cost(), opt._tasks.park_constraint(), starts[0], optax_opt, **kwargs
            )
            extra["residual"] = [float(v) for v in residual]
            multi = opt.MultiStartResult((one,), 0)
        objectives = [float(r.loss) for r in multi.results]
        extra["objective_name"] = "∫(ψ̇² + φ̇²) dt [rad²/s], minimised subject to the final pose"
        extra["target"] = list(opt._tasks.PARK_TARGET)
    result = multi.best

    simulate = eqx.filter_jit(problem.simulate)
    before, after = simulate(starts[multi.best_index]), simulate(result.gait)
    # One gradient in forward simulations, measured in this run: the optimiser's median
    # time per evaluation (one lane of its batched call) over a compiled forward run.
    forward_s = _median_time(lambda: simulate(result.gait).q_final)
    cost = result.seconds_per_evaluation / forward_s if math.isfinite(result.seconds_per_evaluation) else None

    def summary(r, value):
        equivalents = None if cost is None else r.num_evaluations * cost + r.num_forward
        out = {
            "objective": value,
            "stop_reason": r.stop_reason,
            "converged": r.converged,
            "iterations": r.num_iterations,
            "gradient_evaluations": r.num_evaluations,
            "forward_simulations": r.num_forward,
            "simulation_equivalents": equivalents,
            "projected_grad_norm": _finite_or_none(r.projected_grad_norm),
            "gait": opt.gait_to_dict(r.gait),
        }
        if r.multipliers is not None:
            out["multipliers"] = [float(v) for v in r.multipliers]
            out["residual"] = [float(v) for v in r.residual]
        return out

    per_start = [summary(r, v) for r, v in zip(multi.results, objectives, strict=True)]
    best = per_start[multi.best_index]
    if "residual" in best:
        extra["residual"], extra["multipliers"] = best["residual"], best["multipliers"]
    for i, row in enumerate(per_start):
        print(
            f"start {i}: objective {row['objective']:.8g}, {row['stop_reason']} after "
            f"{row['iterations']} iterations, {row['gradient_evaluations']} gradients, "
            f"projected gradient {row['projected_grad_norm']}",
            file=sys.stderr,
        )
        if not row["converged"]:
            print(
                f"jaxsnake: warning: start {i} stopped on {row['stop_reason']} "
                f"(projected gradient {row['projected_grad_norm']}): not converged",
                file=sys.stderr,
            )
    opt.save_result(
        out / "result.json",
        task=args.task,
        gait=result.gait,
        params=problem.system.params,
        model=problem.model,
        objective=objectives[multi.best_index],
        final_state=after.q_final,
        optimizer=result.optimizer if optimizer == "projected-lbfgs" else optimizer,
        stop_reason=result.stop_reason,
        converged=result.converged,
        iterations=result.num_iterations,
        gradient_evaluations=result.num_evaluations,
        forward_simulations=result.num_forward,
        simulation_equivalents=best["simulation_equivalents"],
        gradient_cost_in_simulations=cost,
        projected_grad_norm=best["projected_grad_norm"],
        best_start=multi.best_index,
        starts=per_start,
        **extra,
    )
    ax = plot_loss_curve(result.history, title=f"{args.task}: loss ({optimizer}, best start)")
    ax.figure.savefig(out / "loss.png", dpi=100)
    plt.close(ax.figure)
    fig = plot_before_after(before, after, title=f"{args.task}: path before and after optimisation")
    fig.savefig(out / "paths.png", dpi=100)
    plt.close(fig)
    animate_board(after, out / "animation.gif", frames=args.frames, title=f"{args.task}: optimised gait")
    status = after.status_name
    stopped = status != "success"
    out.commit(
        status="stopped_early" if stopped else "success",
        detail=f"optimised gait: {status} at t = {float(after.t_stop):.17g} s; {result.stop_reason}",
        exit_code=1 if stopped else 0,
    )
    x, y, theta = (float(v) for v in after.q_final[:3])
    best_value = objectives[multi.best_index]
    print(
        f"{args.task}: objective {best_value:.6g}, final (x, y, θ) = ({x:.6g}, {y:.6g}, {theta:.6g}); "
        f"wrote {out.dest / 'result.json'}",
        file=sys.stdout,
    )
    if stopped:
        print(
            f"jaxsnake: warning: the optimised gait's trajectory stops early ({status})",
            file=sys.stderr,
        )
    return 1 if stopped else 0
