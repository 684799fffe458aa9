"""`jaxsnake optimize`: the drive and park gait optimisations, written as JSON, plots and a GIF.

    jaxsnake optimize --task drive --out runs/drive
    jaxsnake optimize --task park --out runs/park --iters 100 --outer 8
    jaxsnake optimize --task park --out runs/park2 --init runs/park/result.json

Writes DIR/result.json (gait, model parameters, objective, final (x, y, θ)), DIR/loss.png,
DIR/paths.png (before and after), DIR/animation.gif and DIR/manifest.json (written last).
Exit status 1 if the optimised gait's trajectory stops early.
"""

import math
import sys

from ._output import OutputDir, add_output_arguments

TASKS = ("drive", "park")
OPTIMIZERS = ("adam", "lbfgs")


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
        "--optimizer", choices=OPTIMIZERS, default=None, help="default: drive adam, park lbfgs"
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
    optimizer = args.optimizer or ("adam" if args.task == "drive" else "lbfgs")
    optax_opt = opt._tasks.adam(args.lr) if optimizer == "adam" else opt._tasks.lbfgs()
    extra = {}
    if args.task == "drive":
        start = gait0 if gait0 is not None else opt.drive_initial_gait()
        result = opt.optimize_gait(
            problem,
            opt._tasks.drive_objective(),
            start,
            optax_opt,
            bounds=opt._tasks.drive_bounds("project" if optimizer == "adam" else "tanh"),
            trainable=opt._tasks.drive_trainable(),
            max_iters=args.iters or 150,
            progress=progress,
            desc="drive",
        )
        objective = -float(result.loss)  # x(4π)
        extra["objective_name"] = "x(4π) [m], maximised"
    else:
        start = gait0 if gait0 is not None else opt.park_initial_gait()
        result, residual = opt.optimize_gait_constrained(
            problem,
            opt._tasks.park_cost(),
            opt._tasks.park_constraint(),
            start,
            optax_opt,
            tol=args.tol,
            penalty=opt._tasks.PARK_PENALTY,
            max_outer=args.outer,
            max_iters=args.iters or 100,
            trainable=opt._tasks.park_trainable(),
            progress=progress,
        )
        objective = float(result.loss)
        extra["objective_name"] = "∫(ψ̇² + φ̇²) dt [rad²/s], minimised subject to the final pose"
        extra["target"] = list(opt._tasks.PARK_TARGET)
        extra["residual"] = [float(v) for v in residual]

    simulate = eqx.filter_jit(problem.simulate)
    before, after = simulate(start), simulate(result.gait)
    opt.save_result(
        out / "result.json",
        task=args.task,
        gait=result.gait,
        params=problem.system.params,
        model=problem.model,
        objective=objective,
        final_state=after.q_final,
        optimizer=optimizer,
        iterations=result.num_iterations,
        gradient_evaluations=result.num_evaluations,
        stop_reason=result.stop_reason,
        **extra,
    )
    ax = plot_loss_curve(result.history, title=f"{args.task}: loss ({optimizer})")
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
    print(
        f"{args.task}: objective {objective:.6g}, final (x, y, θ) = ({x:.6g}, {y:.6g}, {theta:.6g}); "
        f"wrote {out.dest / 'result.json'}",
        file=sys.stdout,
    )
    if stopped:
        print(
            f"jaxsnake: warning: the optimised gait's trajectory stops early ({status})",
            file=sys.stderr,
        )
    return 1 if stopped else 0
