"""notebooks/01_thesis.ipynb: executed with nbclient; the numbers it computes are read back
and checked against closed forms."""

import numpy as np
import pytest
from _notebooks import execute_notebook, notebook_results, saved_without_outputs

NOTEBOOK = "01_thesis.ipynb"


@pytest.fixture(scope="module")
def executed(tmp_path_factory):
    return execute_notebook(NOTEBOOK, tmp_path_factory.mktemp("nb01"))


def _results(nb):
    return notebook_results(nb)


def test_notebook_saved_without_outputs():
    """Oracle: the repository convention — notebooks are committed without outputs."""
    assert saved_without_outputs(NOTEBOOK)


def test_notebook_numbers(executed):
    """Oracles: (2.27) typed by hand (≤ 1e-14); (2.44) (relative ≤ 1e-9); the second
    formulation (≤ 1e-8) and conservation of H and p₁, p₂, p₄, p₆, p₇ (≤ 1e-8);
    G ≡ c₆ = c₇ = 1, and G ≡ 0 for c₆ = c₇ = 0 (≤ 1e-8); the smallest eigenvalue of L's
    mass matrix, (1.75 − √4.0625)/2 from [[m r², J₀], [J₀, J₀]] = [[0.75, 1], [1, 1]];
    det a = 8J₀J₁cos²φ(m r² − J₀ sin²φ): zero at φ = 60° (to 0.01°), 6 at φ = 0."""
    nb = executed
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    r = _results(nb)
    assert r["mass_matrix_error"] <= 1e-14
    assert r["theta_ddot_rel_error"] <= 1e-9
    assert r["max_difference"] <= 1e-8
    assert r["energy_drift_lagrangian"] <= 1e-8 and r["energy_drift_hamiltonian"] <= 1e-8
    assert r["momentum_drift"] <= 1e-8
    assert r["G_max_dev_c1"] <= 1e-8 and r["G_max_abs_c0"] <= 1e-8
    assert r["min_eigenvalue"] == pytest.approx((1.75 - np.sqrt(4.0625)) / 2, abs=1e-12)
    assert r["det_zero_deg"] == pytest.approx(60.0, abs=0.01)
    assert r["det_at_zero"] == pytest.approx(6.0, abs=1e-12)
