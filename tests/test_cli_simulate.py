"""`jaxsnake simulate` (jaxsnake.cli._simulate): the files it promises, their values, and
exit status 2 with a one-line message for bad options."""

import jax.numpy as jnp
import numpy as np
import pytest
from PIL import Image

import jaxsnake as js
from jaxsnake.cli import main

FAST = ["--t1", "1", "--dt", "0.01", "--frames", "3", "--boards", "2", "--quiet"]


def _read(path):
    header = path.read_text().splitlines()[0].split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


def _constraints(data, header, r):
    """(2.2)–(2.3) evaluated from the CSV columns."""
    c = {name: data[:, header.index(name)] for name in header}
    th, ph = c["theta"], c["phi"]
    g1 = -np.sin(th + ph) * c["xdot"] + np.cos(th + ph) * c["ydot"] - r * np.cos(ph) * c["thetadot"]
    g2 = -np.sin(th - ph) * c["xdot"] + np.cos(th - ph) * c["ydot"] + r * np.cos(ph) * c["thetadot"]
    return np.abs(np.concatenate([g1, g2]))


def test_simulate_writes_csv_plots_and_gif(tmp_path, capsys):
    """Oracles: the rows are every --dt; the shape columns equal the drive preset's formula
    ψ = sin t, φ = 0.5 sin(t + π); the CSV satisfies (2.2)–(2.3) to 1e-9; the solved
    u_φ = 2J₁φ̈ (closed form); and x, y, θ equal a library `simulate` of the same run."""
    out = tmp_path / "drive"
    assert main(["simulate", "--preset", "drive", "--out", str(out), *FAST]) == 0
    for name in ("trajectory.csv", "path.png", "coordinates.png", "trajectory.gif"):
        assert (out / name).stat().st_size > 0
    assert Image.open(out / "trajectory.gif").n_frames == 3
    assert "success" in capsys.readouterr().out
    header, data = _read(out / "trajectory.csv")
    assert header[:6] == ["t", "x", "y", "theta", "psi", "phi"]
    assert data.shape[0] == 101
    t = data[:, 0]
    np.testing.assert_allclose(t, 0.01 * np.arange(101), atol=1e-12)
    np.testing.assert_allclose(data[:, 4], np.sin(t), atol=1e-12)
    np.testing.assert_allclose(data[:, 5], 0.5 * np.sin(t + np.pi), atol=1e-12)
    assert np.max(_constraints(data, header, 0.3)) <= 1e-9
    J1 = 0.00167
    np.testing.assert_allclose(
        data[:, header.index("u_phi")], 2 * J1 * (-0.5 * np.sin(t + np.pi)), atol=1e-12
    )
    lib = js.simulate(
        js.Snakeboard(js.SnakeboardParams.realistic()),
        jnp.zeros(5),
        jnp.zeros(5),
        t1=1.0,
        ts=jnp.asarray(0.01 * np.arange(101)),
        model="nonholonomic",
        control=js.PrescribedShape(js.drive_gait()),
    )
    np.testing.assert_allclose(data[:, 1:4], lib.q[:, :3], atol=1e-12)


def test_simulate_extended_torque_with_explicit_parameters(tmp_path):
    """Oracles: in the extended model the CSV has the coordinates λ₁, λ₂ and the constraint
    values (2.2)–(2.3), computed from the CSV, stay 0 (p_λ conserved, (2.34)–(2.35)); the
    torque columns equal the given gait u = a sin(ωt + δ)."""
    out = tmp_path / "torque"
    args = ["--model", "extended", "--inputs", "torque", "--psi", "0.02,1.0,1.5707963267948966"]
    args += ["--phi", "0.0005,2.0", "--params", "m=6,r=0.3,J0=0.167,J1=0.00167,J=0.06"]
    assert main(["simulate", *args, "--out", str(out), *FAST]) == 0
    header, data = _read(out / "trajectory.csv")
    assert {"lambda1", "lambda2", "u_psi", "u_phi"} <= set(header)
    t = data[:, 0]
    np.testing.assert_allclose(data[:, header.index("u_psi")], 0.02 * np.cos(t), atol=1e-15)
    np.testing.assert_allclose(data[:, header.index("u_phi")], 0.0005 * np.sin(2 * t), atol=1e-15)
    assert np.max(_constraints(data, header, 0.3)) <= 1e-9
    assert np.max(np.abs(data[:, header.index("x")])) > 1e-5  # the torques move the board


@pytest.mark.parametrize(
    "bad",
    [
        ["--model", "vakonomic"],
        ["--inputs", "force"],
        ["--psi", "1"],
        ["--psi", "1,2", "--phi", "a,b"],
        ["--psi", "1,2"],
        ["--preset", "drive", "--psi", "1,1", "--phi", "1,1"],
        ["--preset", "slalom"],
        ["--params", "m=1,r=1"],
        ["--params", "heavy"],
        ["--params", "m=-1,r=1,J0=0.1,J1=0.1"],
        ["--t1", "-1"],
        ["--dt", "0"],
        ["--frames", "0"],
    ],
)
def test_bad_options_exit_2_with_one_line(bad, tmp_path, capsys):
    """Oracle: the CLI contract: exit status 2 and a single line on stderr, no outputs."""
    out = tmp_path / "bad"
    assert main(["simulate", *bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("jaxsnake: error:") and "\n" not in err
    assert not out.exists()


def test_missing_out_exits_2(capsys):
    """Oracle: --out is required."""
    assert main(["simulate", "--preset", "park"]) == 2
    assert "--out" in capsys.readouterr().err
