"""notebooks/03_batch_and_optimization.ipynb: executed with nbclient at small sizes; the numbers
it computes are read back and checked against independent oracles."""

import numpy as np
import pytest
from _notebooks import execute_notebook, notebook_results, saved_without_outputs

NOTEBOOK = "03_batch_and_optimization.ipynb"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return notebook_results(execute_notebook(NOTEBOOK, tmp_path_factory.mktemp("nb03")))


def test_notebook_saved_without_outputs():
    """Oracle: the repository convention — notebooks are committed without outputs."""
    assert saved_without_outputs(NOTEBOOK)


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
