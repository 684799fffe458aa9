"""`jaxsnake optimize`: outputs, the result.json round trip, and bad options (exit 2)."""

import json

import equinox as eqx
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
