"""notebooks/03_batch_and_optimization.ipynb: executed with nbclient at small sizes; the numbers
it computes are read back and checked against independent oracles."""

import json
import os
from pathlib import Path

import nbformat
import numpy as np
import pytest
from nbclient import NotebookClient

NOTEBOOK = Path(__file__).resolve().parents[1] / "notebooks" / "03_batch_and_optimization.ipynb"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    nb = nbformat.read(NOTEBOOK, as_version=4)
    os.environ.setdefault("MPLBACKEND", "Agg")
    cwd = tmp_path_factory.mktemp("nb03")
    NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
    ).execute()
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            assert out.get("output_type") != "error", out
            text = out.get("text", "")
            if out.get("output_type") == "stream" and "NOTEBOOK_RESULTS " in text:
                return json.loads(text.split("NOTEBOOK_RESULTS ", 1)[1])
    raise AssertionError("the notebook printed no NOTEBOOK_RESULTS line")


def test_notebook_saved_without_outputs():
    """Oracle: the repository convention — notebooks are committed without outputs."""
    nb = nbformat.read(NOTEBOOK, as_version=4)
    assert all(
        not c.get("outputs") and c.get("execution_count") is None for c in nb.cells if c.cell_type == "code"
    )


def test_fan_is_sharded_and_matches_single_runs(results):
    """Oracle: element 3 of the sharded batch equals one `simulate` call (≤ 1e-12), on 2
    devices; the fan's x(4π) is π-antiperiodic in δ: δ → δ + π flips φ → −φ, which
    (mirror symmetry of the board) reverses the drive, x(δ + π) = −x(δ), checked to 1e-6."""
    assert results["num_devices"] == 2
    assert results["fan_vs_single"] <= 1e-12
    x = np.asarray(results["fan_x_final"])
    B = len(x)
    np.testing.assert_allclose(x, -np.roll(x, B // 2), atol=1e-6)


def test_gradient_matches_finite_differences(results):
    """Oracle: central finite differences, relative error ≤ 1e-5."""
    assert results["grad_rel_err"] <= 1e-5


def test_tasks(results):
    """Oracles: the drive optimum matches or beats the notebook's grid search over the same
    box; the park run ends within 1e-3 of (0, 0.25, 0) with less effort than the closed-form
    2π(1.5² + 0.5²) of its starting gait."""
    assert results["drive_x"] >= results["drive_grid_x"] - 1e-9
    assert abs(results["drive_gait"]["psi"][0]) <= 1.5 and abs(results["drive_gait"]["phi"][0]) <= 1.0
    np.testing.assert_allclose(results["park_final"], [0.0, 0.25, 0.0], atol=1e-3)
    np.testing.assert_allclose(results["park_initial_effort"], 2 * np.pi * (1.5**2 + 0.5**2), rtol=1e-10)
    assert results["park_effort"] < results["park_initial_effort"]
