"""`jaxsnake constraints`: the report, analysis.json, trajectory.csv and the bad options."""

import json

import numpy as np
import pytest

from jaxsnake.analysis import load_report
from jaxsnake.cli import main


@pytest.fixture(scope="module")
def landau_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("landau")
    code = main(["constraints", "--system", "landau", "--json", "--out", str(out), "--simulate", "--t1", "1"])
    return code, out


def test_landau_json_and_trajectory(landau_run, capsys):
    """Oracles: REFERENCE — rank 0, two second-class constraints in one generation; the
    trajectory.csv rows every 0.02 s follow the circle x = cos(t/2), y = sin(t/2) (k/B = 1/2,
    from x = 1, y = 0) to 1e-9; analysis.json reloads to the same report."""
    code, out = landau_run
    assert code == 0
    data = json.loads((out / "analysis.json").read_text())
    assert data["rank"] == 0 and data["num_second_class"] == 2 and data["num_first_class"] == 0
    assert [len(g["indices"]) for g in data["generations"]] == [2]
    assert data["integrable"] is True and data["fixed_times"] == ["x", "y"]
    assert load_report(out).to_dict() == data
    header = (out / "trajectory.csv").read_text().splitlines()[0]
    assert header == "t,x,y"
    table = np.loadtxt(out / "trajectory.csv", delimiter=",", skiprows=1)
    assert table.shape == (51, 3)
    np.testing.assert_allclose(table[:, 0], 0.02 * np.arange(51), atol=1e-14)
    np.testing.assert_allclose(table[:, 1], np.cos(table[:, 0] / 2), atol=1e-9)
    np.testing.assert_allclose(table[:, 2], np.sin(table[:, 0] / 2), atol=1e-9)


def test_gauge_text_report_and_quadrature(tmp_path, capsys):
    """Oracles: REFERENCE — gauge: p₂ ≈ 0 then p₁ ≈ 0, both first class, q₂'s time free;
    trajectory q₁ = ∫ sin = 1 − cos t (closed-form quadrature) to 1e-9, q₂ = sin t."""
    code = main(["constraints", "--system", "gauge", "--out", str(tmp_path), "--simulate", "--t1", "0.5"])
    assert code == 0
    text = capsys.readouterr().out
    assert "rank 1 of 2" in text and "2 first class, 0 second class" in text
    assert "dt_mu free (gauge, user supplies t_mu(t)): q2" in text
    table = np.loadtxt(tmp_path / "trajectory.csv", delimiter=",", skiprows=1)
    assert (tmp_path / "trajectory.csv").read_text().startswith("t,q1,q2\n")
    np.testing.assert_allclose(table[:, 1], 1 - np.cos(table[:, 0]), atol=1e-9)
    np.testing.assert_allclose(table[:, 2], np.sin(table[:, 0]), atol=1e-14)


@pytest.mark.parametrize(
    "argv",
    [
        ["constraints", "--system", "nope"],
        ["constraints"],
        ["constraints", "--system", "landau", "--t1", "1"],
        ["constraints", "--system", "landau", "--simulate"],
        ["constraints", "--system", "landau", "--simulate", "--t1", "-1"],
        ["constraints", "--system", "landau", "--simulate", "--t1", "1", "--dt", "0"],
        ["constraints", "--system", "landau", "--simulate", "--t1", "x"],
    ],
)
def test_bad_options_exit_2_with_one_line(argv, capsys, tmp_path):
    """Oracle: the CLI convention (issue): a bad option exits 2 with one line on stderr."""
    assert main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("jaxsnake: error:") and err.count("\n") == 1
