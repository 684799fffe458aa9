"""jaxsnake.thesis and `jaxsnake thesis`: the reproduction's files and numbers against an
independent integration of the thesis's closed forms (2.38)–(2.45) by scipy."""

import contextlib
import csv
import io
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _closed_forms import closed_form_rhs, momenta_231_237, velocities_238_242
from scipy.integrate import solve_ivp

from jaxsnake.cli import main
from jaxsnake.plotting import COMPARISON_FIGURE, thesis_figure_names
from jaxsnake.thesis import HAMILTONIAN_COLUMNS, LAGRANGIAN_COLUMNS, reproduce_thesis


def _cli(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


def _read(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _oracle(
    ts, c=(1.0, 1.0, 1.0, 1.0, 1.0), phi0=0.2, thetadot0=0.0, phidot0=0.0, m=3.0, r=0.5, J0=1.0, J1=1.0
):
    """The thesis's reduced equations (2.44)–(2.45) for (θ, φ, θ̇, φ̇) with the cyclic
    coordinates from (2.38)–(2.42) (the sign of (2.42) corrected), integrated by scipy's
    DOP853 at rtol = atol = 1e-12: an independent second formulation, no autodiff.
    Returns q (T, 7) in the order (2.9) and q̇ (T, 7)."""
    rhs = closed_form_rhs(m, r, J0, J1, c)
    z0 = [0.0, phi0, thetadot0, phidot0, 0.0, 0.0, 0.0, 0.0, 0.0]
    sol = solve_ivp(rhs, (ts[0], ts[-1]), z0, t_eval=ts, method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.status == 0
    th, ph, thd, phd, x, y, psi, l1, l2 = sol.y
    q = np.stack([x, y, th, psi, ph, l1, l2], axis=-1)
    xd, yd, psd, l1d, l2d = velocities_238_242(m, r, J0, c, th, ph, thd)
    return q, np.stack([xd, yd, thd, psd, phd, l1d, l2d], axis=-1)


@pytest.fixture(scope="module")
def default_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("thesis")
    rc, stdout, stderr = _cli(["thesis", "--out", str(out), "--no-progress"])
    return out, rc, stdout, stderr


def test_files_columns_and_rows(default_run):
    """Oracle: issue 2 §5 — the two CSVs with columns t,x,y,theta,psi,phi,lambda1,lambda2
    (+ p3,p5), 501 rows at t = 0, 0.02, …, 10 (to 1e-12), and the PNGs fig2_2_x.png …
    fig2_17_p5.png plus the comparison figure, each a PNG file (signature bytes)."""
    out, rc, _, _ = default_run
    assert rc == 0
    for name, columns in (
        ("thesis_lagrangian.csv", LAGRANGIAN_COLUMNS),
        ("thesis_hamiltonian.csv", HAMILTONIAN_COLUMNS),
    ):
        header, data = _read(out / name)
        assert tuple(header) == columns
        assert data.shape == (501, len(columns))
        np.testing.assert_allclose(data[:, 0], 0.02 * np.arange(501), rtol=0, atol=1e-12)
    expected = [f"fig2_{k}_{c}.png" for k, c in zip(range(2, 9), LAGRANGIAN_COLUMNS[1:], strict=True)]
    expected += [f"fig2_{k}_{c}.png" for k, c in zip(range(9, 16), LAGRANGIAN_COLUMNS[1:], strict=True)]
    expected += ["fig2_16_p3.png", "fig2_17_p5.png"]
    assert thesis_figure_names() == expected
    for name in [*expected, COMPARISON_FIGURE]:
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_csv_values_equal_closed_form_integration(default_run):
    """Oracle: scipy integration of the thesis's closed forms (2.38)–(2.45) (see `_oracle`).
    Both CSVs' seven coordinates agree with it to ≤ 1e-7 (measured ~6e-9, λ's; x ~7e-10),
    and p₃, p₅ of the Hamiltonian CSV with (2.36)–(2.37) on the oracle's velocities."""
    out = default_run[0]
    _, lag = _read(out / "thesis_lagrangian.csv")
    _, ham = _read(out / "thesis_hamiltonian.csv")
    q, qdot = _oracle(lag[:, 0])
    assert np.max(np.abs(lag[:, 1] - q[:, 0])) <= 1e-8  # x(t)
    np.testing.assert_allclose(lag[:, 1:8], q, rtol=0, atol=1e-7)
    np.testing.assert_allclose(ham[:, 1:8], q, rtol=0, atol=1e-7)
    p = momenta_231_237(3.0, 0.5, 1.0, 1.0, q, qdot)
    np.testing.assert_allclose(ham[:, 8], p[:, 2], rtol=0, atol=1e-7)
    np.testing.assert_allclose(ham[:, 9], p[:, 4], rtol=0, atol=1e-7)


def _number(pattern, text):
    return float(re.search(pattern, text).group(1))


def test_stdout_summary(default_run):
    """Oracles: the second formulation (difference ≤ 1e-8), energy conservation (drift
    ≤ 1e-8), G₁ = c₆ = 1, G₂ = c₇ = 1 (p₆ = G₁, p₇ = G₂, (2.34)–(2.35)); and H(0) from
    the closed forms, ½ q̇ᵀ a q̇ = ½ p·q̇ with (2.31)–(2.42) at t = 0."""
    _, _, stdout, _ = default_run
    assert _number(r"max \|q_lagrangian - q_hamiltonian\| = (\S+)", stdout) <= 1e-8
    assert _number(r"lagrangian (\S+), hamiltonian", stdout) <= 1e-8
    assert _number(r"hamiltonian (\S+)\n", stdout.split("energy H")[1]) <= 1e-8
    assert _number(r"G1 = (\S+)", stdout) == pytest.approx(1.0, abs=1e-10)
    assert _number(r"G2 = (\S+)", stdout) == pytest.approx(1.0, abs=1e-10)
    assert "not a physical board" in stdout
    q, qdot = _oracle(np.array([0.0, 1e-9]))
    H0 = 0.5 * momenta_231_237(3.0, 0.5, 1.0, 1.0, q[:1], qdot[:1])[0] @ qdot[0]
    assert _number(r"energy H = (\S+) J", stdout) == pytest.approx(H0, rel=1e-9)


def test_options_change_initial_values_and_momenta(tmp_path):
    """Oracle: the scipy closed-form integration with the same c's and initial values
    (c₆ = c₇ = 0, φ₀ = 0.3, θ̇₀ = 0.1, t1 = 2): CSV coordinates agree ≤ 1e-7, and the
    summary reports G₁ = G₂ = 0 (rolling without slipping)."""
    argv = ["thesis", "--out", str(tmp_path), "--no-progress", "--no-figures"]
    argv += ["--c6", "0", "--c7", "0", "--c1", "0.5", "--phi", "0.3", "--thetadot", "0.1", "--t1", "2"]
    rc, stdout, _ = _cli(argv)
    assert rc == 0
    _, lag = _read(tmp_path / "thesis_lagrangian.csv")
    np.testing.assert_allclose(lag[:, 0], np.linspace(0, 2, 501), atol=1e-12)
    q, _ = _oracle(lag[:, 0], c=(0.5, 1.0, 1.0, 0.0, 0.0), phi0=0.3, thetadot0=0.1)
    np.testing.assert_allclose(lag[:, 1:8], q, rtol=0, atol=1e-7)
    assert abs(_number(r"G1 = (\S+)", stdout)) <= 1e-12 and abs(_number(r"G2 = (\S+)", stdout)) <= 1e-12
    assert not list(tmp_path.glob("*.png"))


def test_singular_stop_is_reported(tmp_path):
    """Oracle: with all c's = 0, φ = 0.9 + 0.5 t exactly, which reaches det a = 0 (φ = 60°)
    at t* = (π/3 − 0.9)/0.5 ≈ 0.294 s: exit status 1, the status named on stdout, NaN rows
    after t*, finite rows before."""
    argv = [
        "thesis",
        "--out",
        str(tmp_path),
        "--no-progress",
        "--no-figures",
        "--phi",
        "0.9",
        "--phidot",
        "0.5",
    ]
    argv += [f"--c{i}=0" for i in (1, 2, 4, 6, 7)]
    rc, stdout, _ = _cli(argv)
    assert rc == 1 and "singular_mass_matrix" in stdout
    _, lag = _read(tmp_path / "thesis_lagrangian.csv")
    before = lag[:, 0] <= (np.pi / 3 - 0.9) / 0.5
    assert np.all(np.isfinite(lag[before])) and np.all(np.isnan(lag[~before, 1:]))


@pytest.mark.parametrize(
    "options, match",
    [
        (["--rtol", "-1"], "rtol must be positive"),
        (["--atol", "0"], "atol must be positive"),
        (["--rtol", "abc"], "invalid float value"),
        (["--t1", "0"], "t1 must be positive"),
        (["--t1", "nan"], "t1 must be positive"),
        (["--phi", "0"], "singular"),
        (["--phi", "nan"], "phi must be finite"),
        (["--m", "-1"], "SnakeboardParams.m must be positive"),
        (["--J0", "inf"], "SnakeboardParams.J0 must be finite"),
        (["--num-points", "1"], "num_points must be at least 2"),
        (["--num-points", "2.5"], "invalid int value"),
        (["--c3", "1"], "unrecognized arguments"),
    ],
)
def test_bad_options_exit_2(tmp_path, options, match):
    """Oracle: issue 2 — a bad option gives exit status 2 and one line on stderr naming it."""
    rc, stdout, stderr = _cli(["thesis", "--out", str(tmp_path), "--no-progress", *options])
    assert rc == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("jaxsnake: error:") and re.search(match, lines[0])


def test_console_script_bad_option_exit_2(tmp_path):
    """Oracle: the installed `jaxsnake` console script exits 2 with one stderr line for a
    missing required option (--out)."""
    exe = shutil.which("jaxsnake") or shutil.which("jaxsnake", path=str(Path(sys.executable).parent))
    if exe is None:
        pytest.skip("the jaxsnake console script is not installed")
    proc = subprocess.run([exe, "thesis", "--phi", "0.3"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--out" in proc.stderr


def test_reproduce_thesis_rejects_unknown_values():
    """Oracle: the message names the unknown keyword."""
    with pytest.raises(ValueError, match="c3"):
        reproduce_thesis(c3=1.0)
