"""`jaxsnake optimize`: outputs, the result.json round trip, convergence records, and bad
options (exit 2)."""

import json

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsnake import optimize as opt
from jaxsnake.cli import main
from jaxsnake.optimize import _tasks as tasks


@pytest.fixture(scope="module")
def drive_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("drive")
    # 33 outputs: the compiled step of tests/test_optimize.py is reused in one session
    rc = main(["optimize", "--task", "drive", "--out", str(out), "--iters", "10", "--outputs", "33",
               "--frames", "3", "--no-progress"])  # fmt: skip
    assert rc == 0
    return out


def test_drive_writes_result_plots_and_animation(drive_run):
    """Oracle: the final state and objective in result.json against an independent
    simulation of the saved gait (reloaded by `load_result`), to 1e-10."""
    for name in ("result.json", "loss.png", "paths.png", "animation.gif"):
        assert (drive_run / name).stat().st_size > 0
    data = json.loads((drive_run / "result.json").read_text())
    assert data["gait"]["type"] == "sinusoidal" and len(data["gait"]["psi"]) == 3
    assert data["params"] == {"m": 1.0, "r": 1.0, "J0": 0.3, "J1": 0.05, "J": 0.6}
    gait, params, _ = opt.load_result(drive_run / "result.json")
    problem = tasks.task_problem(33, params=params)
    traj = eqx.filter_jit(lambda p, g: p.simulate(g))(problem, gait)
    final = data["final_state"]
    np.testing.assert_allclose(
        np.asarray(traj.q_final[:3]), [final["x"], final["y"], final["theta"]], atol=1e-10
    )
    np.testing.assert_allclose(data["objective"], final["x"], rtol=1e-14)
    assert abs(data["gait"]["psi"][0]) <= 1.5 and abs(data["gait"]["phi"][0]) <= 1.0


def test_fourier_gait_round_trip(tmp_path):
    """Oracle: save then load gives back the same Fourier coefficients exactly."""
    gait = tasks.park_initial_gait(0.7, -0.3)
    params = tasks.task_problem(5).system.params
    path = opt.save_result(
        tmp_path / "r.json", task="park", gait=gait, params=params, model="nonholonomic", objective=1.0,
        final_state=[0.0, 0.25, 0.0],
    )  # fmt: skip
    back, params, data = opt.load_result(path)
    np.testing.assert_array_equal(np.asarray(back.sin), np.asarray(gait.sin))
    np.testing.assert_array_equal(np.asarray(back.cos), np.asarray(gait.cos))
    assert float(back.omega) == 0.5 and float(params.J) == 0.6 and data["final_state"]["y"] == 0.25


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "walk"], "invalid choice"),
        (["--task", "drive", "--iters", "0"], "--iters"),
        (["--task", "drive", "--lr", "-1"], "--lr"),
        (["--task", "park", "--outputs", "2"], "--outputs"),
        (["--task", "drive", "--init", "/nonexistent/result.json"], "no result file"),
    ],
)
def test_bad_options_exit_2_with_one_line(argv, message, tmp_path, capsys):
    """Bad options: exit status 2 and a single line on stderr naming the problem."""
    rc = main(["optimize", "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and message in err


def test_init_of_the_wrong_gait_type_exits_2(drive_run, tmp_path, capsys):
    """--init with a sinusoidal result for the park task (which needs a Fourier gait)."""
    rc = main(
        ["optimize", "--task", "park", "--out", str(tmp_path), "--init", str(drive_run / "result.json")]
    )
    assert rc == 2 and "FourierGait" in capsys.readouterr().err


# --- issue 12: the bound-aware quasi-Newton default, starts, result fields, bad input ---


@eqx.filter_jit
def _x_final(problem, a):
    return problem.simulate(tasks.drive_task_gait(a[0], a[1], a[2])).q_final[0]


def _fd_projected_gradient(a, h=1e-4):
    """‖a − P(a − ∇f)‖ for f = −x(4π) by central differences at rtol 1e-10 (one-sided
    inwards for a coordinate on its bound), P the projection onto the drive box."""
    tight = tasks.task_problem(33, rtol=1e-10)
    a = np.asarray(a, float)
    lo, hi = np.array([-1.5, -1.0, -np.inf]), np.array([1.5, 1.0, np.inf])
    f = lambda v: -float(_x_final(tight, jnp.asarray(v)))  # noqa: E731
    g = np.empty(3)
    for i in range(3):
        e = np.eye(3)[i] * h
        if a[i] + h > hi[i]:
            g[i] = (3 * f(a) - 4 * f(a - e) + f(a - 2 * e)) / (2 * h)
        elif a[i] - h < lo[i]:
            g[i] = (-3 * f(a) + 4 * f(a + e) - f(a + 2 * e)) / (2 * h)
        else:
            g[i] = (f(a + e) - f(a - e)) / (2 * h)
    return float(np.linalg.norm(a - np.clip(a - g, lo, hi)))


def _drive_params(gait_dict):
    return [gait_dict["psi"][0], gait_dict["phi"][0], gait_dict["phi"][2]]


def _run(tmp_path, *argv):
    out = tmp_path / "o"
    rc = main(["optimize", "--out", str(out), "--outputs", "33", "--frames", "2", "--no-progress", *argv])
    return rc, out


def test_result_json_records_convergence(tmp_path, capsys):
    """Drive with the default optimiser (projected L-BFGS). Oracles: the recorded
    projected-gradient norm and 'converged' against central differences of x(4π) at
    rtol 1e-10 at the saved gait (below 1e-4, the difference quotient's noise floor);
    each start's recorded objective against re-simulation of its gait; a gradient
    costs more than one forward simulation (it includes one)."""
    rc, out = _run(tmp_path, "--task", "drive", "--iters", "40")
    assert rc == 0
    data = json.loads((out / "result.json").read_text())
    assert data["optimizer"] == "projected_lbfgs" and data["stop_reason"] == "gtol" and data["converged"]
    assert 0 < data["iterations"] <= data["gradient_evaluations"] <= 40
    assert data["projected_grad_norm"] <= 1e-6
    assert _fd_projected_gradient(_drive_params(data["gait"])) <= 1e-4
    assert data["gradient_cost_in_simulations"] > 1.0
    np.testing.assert_allclose(
        data["simulation_equivalents"], data["gradient_evaluations"] * data["gradient_cost_in_simulations"]
    )
    problem = tasks.task_problem(33)
    for row in data["starts"]:
        x = float(_x_final(problem, jnp.asarray(_drive_params(row["gait"]))))
        np.testing.assert_allclose(row["objective"], x, rtol=1e-12)
    assert "start 0: objective" in capsys.readouterr().err


def test_iteration_limit_is_reported_and_not_converged(tmp_path, capsys):
    """--iters 2 from the shipped start. Oracle: central differences at rtol 1e-10 give a
    projected gradient far above 1e-6 at the saved gait, so the run must say it stopped
    on its iteration limit, in result.json and on stderr, and not claim convergence."""
    rc, out = _run(tmp_path, "--task", "drive", "--iters", "2")
    assert rc == 0
    data = json.loads((out / "result.json").read_text())
    assert data["stop_reason"] == "max_iters" and data["converged"] is False
    assert _fd_projected_gradient(_drive_params(data["gait"])) > 1e-3
    err = capsys.readouterr().err
    assert "stopped on max_iters" in err and "not converged" in err


def _write_drive_result(path, psi_amplitude):
    gait = tasks.drive_task_gait(psi_amplitude, 0.5, 0.3)
    params = tasks.task_problem(5).system.params
    opt.save_result(path, task="drive", gait=gait, params=params, model="nonholonomic", objective=0.0,
                    final_state=[0.0, 0.0, 0.0])  # fmt: skip
    return path


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--task", "drive", "--starts", "0"], "--starts must be at least 1"),
        (["--task", "drive", "--starts", "2", "--optimizer", "adam"], "--starts 2 needs"),
        (["--task", "drive", "--bounds", "-1.5", "1.0"], "lower bound exceeds upper bound"),
        (["--task", "drive", "--gtol", "0"], "--gtol"),
        (["--task", "park", "--bounds", "1", "1"], "drive task only"),
    ],
)
def test_bad_starts_and_bounds_exit_2(argv, message, tmp_path, capsys):
    """Bad --starts/--bounds/--gtol: exit status 2 and one line on stderr naming the problem."""
    rc, _ = _run(tmp_path, *argv)
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and message in err


def test_start_outside_bounds_or_not_finite_exits_2(tmp_path, capsys):
    """--init with |a_ψ| = 2 > 1.5 (outside the box) and with a NaN in the gait (the gait's
    own check names the field when the file is loaded, before any objective is
    evaluated): exit status 2 and one line on stderr naming the problem."""
    bad = _write_drive_result(tmp_path / "outside.json", 2.0)
    rc, _ = _run(tmp_path, "--task", "drive", "--init", str(bad))
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "outside the bounds" in err
    nan = _write_drive_result(tmp_path / "nan.json", 1.0)
    data = json.loads(nan.read_text())
    data["gait"]["phi"][0] = float("nan")
    nan.write_text(json.dumps(data))
    rc, _ = _run(tmp_path, "--task", "drive", "--init", str(nan))
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "SinusoidalGait.amplitude must be finite" in err


def test_older_result_files_still_load(tmp_path):
    """A result.json written before issue 12 (no optimiser, stopping reason or starts
    entries) loads. Oracle: the gait written by hand comes back exactly."""
    path = tmp_path / "old.json"
    old = {
        "task": "drive",
        "gait": {"type": "sinusoidal", "psi": [1.5, 1.0, 0.0], "phi": [0.6, 1.0, 3.2]},
        "model": "nonholonomic",
        "params": {"m": 1.0, "r": 1.0, "J0": 0.3, "J1": 0.05, "J": 0.6},
        "objective": 8.32,
        "final_state": {"x": 8.32, "y": 0.4, "theta": 1.1},
        "optimizer": "adam",
        "iterations": 63,
        "gradient_evaluations": 63,
    }
    path.write_text(json.dumps(old))
    gait, params, data = opt.load_result(path)
    np.testing.assert_array_equal(np.asarray(gait.amplitude), [1.5, 0.6])
    np.testing.assert_array_equal(np.asarray(gait.phase), [0.0, 3.2])
    assert float(params.J0) == 0.3 and "stop_reason" not in data


@pytest.mark.slow
def test_starts_run_batched_and_keep_the_best(tmp_path):
    """--starts 3: all converge. Oracles: each start's objective by re-simulation; the
    best start's objective is the maximum of them; SciPy-free check of the KKT point by
    central differences at rtol 1e-10."""
    rc, out = _run(tmp_path, "--task", "drive", "--starts", "3", "--iters", "60")
    assert rc == 0
    data = json.loads((out / "result.json").read_text())
    problem = tasks.task_problem(33)
    xs = [float(_x_final(problem, jnp.asarray(_drive_params(r["gait"])))) for r in data["starts"]]
    assert data["best_start"] == int(np.argmax(xs)) and data["objective"] == pytest.approx(max(xs), rel=1e-12)
    assert all(r["converged"] for r in data["starts"])
    assert _fd_projected_gradient(_drive_params(data["gait"])) <= 1e-4
