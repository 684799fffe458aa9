"""notebooks/04_hamilton_jacobi.ipynb: executed with nbclient; the numbers it computes are read
back and checked against independent oracles.

Slow (about 4 minutes on the 2-core machine, most of it compiling the nested derivatives of
the four analyses again in a kernel of its own): every oracle it asserts is also asserted in
the default run, on the same examples, by tests/test_hamilton_jacobi.py and
tests/test_singular.py (Landau circle and Dirac bracket, gauge quadrature, the disk's μ₁ and
(1.34), snakeboard-mu against the extended model, L₁'s ranks at 60° and 90°).
"""

import numpy as np
import pytest
from _notebooks import execute_notebook, notebook_results

NOTEBOOK = "04_hamilton_jacobi.ipynb"


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    return notebook_results(execute_notebook(NOTEBOOK, tmp_path_factory.mktemp("nb04")))


@pytest.mark.slow
def test_notebook_numbers(results):
    """Oracles: the Landau circle at rate k/B (≤ 1e-10) and the hand-derived Dirac bracket
    {x, y}* = −1/B (≤ 1e-12); the gauge quadrature q₁ = 1 − cos t (≤ 1e-10); the disk's
    μ₁ = A − mRθ̇ cos φ (≤ 1e-9) while (1.34) as printed (μ̇₁) misses by > 0.01; the extended
    model with c₆ = c₇ = 0, μ = λ̇ (≤ 1e-8); det a = 8J₀J₁cos²φ(mr² − J₀sin²φ) = 0 at φ = ±60°
    and ±90° (ranks < 7), and (2.2)–(2.3) of rank 1 at 90°."""
    r = results
    assert r["landau_circle_error"] <= 1e-10
    assert r["dirac_xy"] == pytest.approx(-0.5, abs=1e-12)
    assert r["gauge_quadrature_error"] <= 1e-10
    assert r["disk_mu1_error"] <= 1e-9 and r["disk_mu1dot_gap"] > 1e-2
    assert r["board_vs_extended"] <= 1e-8
    assert r["L1_ranks"][:2] == [6, 6] and r["L1_ranks"][2] < 7
    np.testing.assert_array_equal(r["L1_form_ranks"], [2, 2, 1])
