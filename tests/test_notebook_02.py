"""notebooks/02_gaits_and_controls.ipynb: executed with nbclient; the numbers it computes are
read back and checked against closed forms and theory."""

import numpy as np
import pytest
from _notebooks import execute_notebook, notebook_results, saved_without_outputs

NOTEBOOK = "02_gaits_and_controls.ipynb"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return notebook_results(execute_notebook(NOTEBOOK, tmp_path_factory.mktemp("nb02")))


def test_notebook_saved_without_outputs():
    """Oracle: the repository convention — notebooks are committed without outputs."""
    assert saved_without_outputs(NOTEBOOK)


def test_notebook_numbers(results):
    """Oracles: the disk's closed forms (1.64), (1.67) and (1.55) (≤ 1e-8 at the notebook's
    default tolerances); Green's theorem Δz = −2A for the Heisenberg loop; the measured
    presets (drive forward 1.756 m, rotate 1.01 rad, park 0.707 m sideways after 4π s);
    |W q̇| ≤ 1e-9; extended = nonholonomic with φ held (≤ 1e-8) but not under drive; the
    accessibility ranks (2,3,4), (2,3), (3,4,5) and the drop (2,3,4) at φ = 90°."""
    r = results
    assert r["disk_free_error"] < 1e-8
    assert r["disk_driven_theta_error"] < 1e-8
    assert r["disk_residual"] < 1e-9
    np.testing.assert_allclose(r["heisenberg_dz"], r["heisenberg_minus_two_area"], atol=1e-8)
    np.testing.assert_allclose(r["heisenberg_minus_two_area"], -2 * np.pi * 0.86, rtol=1e-12)
    np.testing.assert_allclose(r["drive_final"][0], 1.756, atol=2e-3)
    np.testing.assert_allclose(r["rotate_final"][2], 1.01, atol=5e-3)
    np.testing.assert_allclose(r["park_final"], [0.0, 0.707, 0.0], atol=2e-3)
    for name in ("drive", "rotate", "park", "extended"):
        assert r[f"{name}_residual"] <= 1e-9
    assert r["drive_gap"] > 0.1
    assert r["held_gap"] < 1e-8
    assert r["gif_bytes"] > 1000
    assert r["rank rolling disk"] == [2, 3, 4]
    assert r["rank Heisenberg"] == [2, 3, 3]
    assert r["rank snakeboard, phi = 0.3"] == [3, 4, 5]
    assert r["rank snakeboard, phi = 90 deg"] == [2, 3, 4]
