"""Board drawing, path plots and the GIF animation (jaxsnake.plotting._board, _animation)."""

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np
import pytest
from PIL import Image

import jaxsnake as js
from jaxsnake.plotting import animate_board, board_segments, draw_board, plot_path

R = 0.3


def _rolling_velocity(q, v):
    """A velocity on the constraints (2.2)–(2.3): body velocity (v, 0), θ̇ = −v tan φ / r."""
    th, ph = q[2], q[4]
    return np.array([v * np.cos(th), v * np.sin(th), -v * np.tan(ph) / R, 0.3, 0.0])


def test_wheels_roll_along_their_drawn_direction():
    """Oracle: the constraints (2.2)–(2.3). For a velocity on them, the velocity of each
    drawn wheel centre (central finite differences of the drawing along the motion) is
    parallel to the drawn wheel and perpendicular to the drawn axle: the back wheel at −r
    is turned by +φ (G₁), the front wheel at +r by −φ (G₂)."""
    rng = np.random.default_rng(0)
    for _ in range(4):
        q = np.concatenate([rng.normal(size=4), [rng.uniform(-1.2, 1.2)]])
        qdot = _rolling_velocity(q, 0.8)
        h = 1e-6
        plus, minus = board_segments(q + h * qdot, R), board_segments(q - h * qdot, R)
        here = board_segments(q, R)
        for name in ("back", "front"):
            centre_velocity = (plus[f"{name}_wheel"].mean(0) - minus[f"{name}_wheel"].mean(0)) / (2 * h)
            wheel = here[f"{name}_wheel"][1] - here[f"{name}_wheel"][0]
            axle = here[f"{name}_axle"][1] - here[f"{name}_axle"][0]
            cross = wheel[0] * centre_velocity[1] - wheel[1] * centre_velocity[0]
            np.testing.assert_allclose(cross / np.linalg.norm(wheel), 0.0, atol=1e-8)
            np.testing.assert_allclose(np.dot(axle, centre_velocity), 0.0, atol=1e-8)


def test_board_geometry_at_rest_pose():
    """Oracle: by hand at q = (1, 2, π/2, 0, φ): the board runs from (1, 1.7) to (1, 2.3),
    the back wheel points along θ + φ, the rotor spoke along θ + ψ = π/2."""
    phi = 0.3
    seg = board_segments(np.array([1.0, 2.0, np.pi / 2, 0.0, phi]), R)
    np.testing.assert_allclose(seg["board"], [[1.0, 1.7], [1.0, 2.3]], atol=1e-15)
    d = seg["back_wheel"][1] - seg["back_wheel"][0]
    np.testing.assert_allclose(np.arctan2(d[1], d[0]), np.pi / 2 + phi, atol=1e-14)
    d = seg["front_wheel"][1] - seg["front_wheel"][0]
    np.testing.assert_allclose(np.arctan2(d[1], d[0]), np.pi / 2 - phi, atol=1e-14)
    np.testing.assert_allclose(np.hypot(*(seg["rotor"] - [1.0, 2.0]).T), 0.3 * R, atol=1e-15)


@pytest.fixture(scope="module")
def drive_run():
    board = js.Snakeboard(js.SnakeboardParams.realistic())
    return js.simulate(
        board,
        jnp.zeros(5),
        jnp.zeros(5),
        t1=1.0,
        ts=jnp.asarray(0.01 * np.arange(101)),
        model="nonholonomic",
        control=js.PrescribedShape(js.drive_gait()),
    )


def test_plot_path_draws_boards_and_labels(drive_run):
    """Oracle: the plotted path is the trajectory's (x, y) and each board adds its seven
    lines (board, two axles, two wheels, rotor, spoke); axes are labelled in metres."""
    ax = plot_path(drive_run, boards=3)
    lines = ax.get_lines()
    assert len(lines) == 1 + 3 * 7
    np.testing.assert_allclose(lines[0].get_xydata(), np.asarray(drive_run.q[:, :2]), atol=0)
    assert ax.get_xlabel() == "x [m]" and ax.get_ylabel() == "y [m]" and ax.get_title()
    artists = draw_board(ax, np.zeros(5), R)
    draw_board(ax, np.array([1.0, 0, 0, 0, 0]), R, artists=artists)
    np.testing.assert_allclose(artists["board"].get_xydata(), [[0.7, 0.0], [1.3, 0.0]], atol=1e-15)
    plt.close(ax.figure)
    with pytest.raises(ValueError, match="boards"):
        plot_path(drive_run, boards=-1)


def test_animation_writes_a_gif_with_the_frames(drive_run, tmp_path):
    """Oracle: the GIF has the requested number of frames (and the progress callback is
    called once per frame); frames < 1 is a ValueError."""
    calls = []
    path = animate_board(
        drive_run, tmp_path / "a.gif", frames=4, dpi=40, progress=lambda i, n: calls.append(i)
    )
    assert Image.open(path).n_frames == 4
    assert calls == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="frames"):
        animate_board(drive_run, tmp_path / "b.gif", frames=0)
