"""The GIF writer draws each frame over a saved background; its frames must equal those of
the full redraw it replaced (`FuncAnimation` + `PillowWriter`, kept here as the oracle)."""

import io
import types

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.animation import FuncAnimation, PillowWriter  # noqa: E402
from PIL import Image  # noqa: E402

from jaxsnake.plotting import animate_board  # noqa: E402
from jaxsnake.plotting._animation import _setup, render_frames  # noqa: E402
from jaxsnake.plotting._board import board_length, draw_board, valid_coordinates  # noqa: E402


def _trajectory(n=401, stop=None):
    t = np.linspace(0.0, 8.0, n)
    q = np.stack([0.3 * t, 0.4 * np.sin(0.7 * t), 0.3 * np.sin(t), 2 * np.sin(t), 0.6 * np.sin(t + 1)], 1)
    if stop is not None:
        q[stop:] = np.nan
    params = types.SimpleNamespace(r=0.3)
    return types.SimpleNamespace(q=q, ts=t, model="nonholonomic", system=types.SimpleNamespace(params=params))


def _old_animate_board(traj, path, *, frames=60, fps=20, dpi=80, r=None, title=None):
    """The writer before issue 9, verbatim: a full redraw of the figure for every frame."""
    import matplotlib.pyplot as plt

    r = board_length(traj, r)
    q = valid_coordinates(traj)
    ts = np.asarray(traj.ts)[: len(q)]
    idx = np.unique(np.linspace(0, len(q) - 1, min(frames, len(q))).round().astype(int))
    fig, ax = plt.subplots(figsize=(5, 4.4))
    pad = 1.3 * r
    ax.set_xlim(q[:, 0].min() - pad, q[:, 0].max() + pad)
    ax.set_ylim(q[:, 1].min() - pad, q[:, 1].max() + pad)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.3)
    ax.set_title(title or "snakeboard")
    fig.tight_layout()
    (trail,) = ax.plot([], [], color="0.4", linewidth=1.0)
    artists = draw_board(ax, q[0], r)
    head = title or f"snakeboard ({traj.model} model)"

    def update(k):
        i = idx[k]
        trail.set_data(q[: i + 1, 0], q[: i + 1, 1])
        draw_board(ax, q[i], r, artists=artists)
        ax.set_title(f"{head}, t = {ts[i]:.2f} s")
        return [trail, *artists.values()]

    anim = FuncAnimation(fig, update, frames=len(idx), blit=False)
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path


def _full_redraw_frame(traj, k, frames, dpi=80, title=None):
    """Frame k as the old writer grabbed it: savefig(format="rgba", dpi=dpi) of the figure."""
    import matplotlib.pyplot as plt

    fig, _, _, update, _ = _setup(traj, frames, None, title)
    update(k)
    buf = io.BytesIO()
    fig.savefig(buf, format="rgba", dpi=dpi)
    w, h = fig.canvas.get_width_height()
    plt.close(fig)
    scale = dpi / fig.dpi
    return np.frombuffer(buf.getvalue(), np.uint8).reshape(round(h * scale), round(w * scale), 4)


@pytest.mark.parametrize("title", [None, "a title"])
def test_frames_equal_the_full_redraw_pixel_for_pixel(title):
    """Oracle: savefig of the whole figure after the same update (what PillowWriter grabbed),
    at frames 0, 1, a middle one and the last; exact equality of every RGBA byte."""
    traj = _trajectory()
    count, frames = render_frames(traj, frames=24, title=title)
    rendered = list(frames)
    assert count == len(rendered) == 24
    for k in (0, 1, 11, 23):
        reference = _full_redraw_frame(traj, k, 24, title=title)
        assert rendered[k].shape == reference.shape
        np.testing.assert_array_equal(rendered[k], reference)


def test_gif_bytes_equal_the_old_writer(tmp_path):
    """Oracle: the old writer (FuncAnimation + PillowWriter) on the same trajectory, a
    trajectory that stops early (NaN rows dropped): the GIF files are byte-identical."""
    traj = _trajectory(stop=300)
    old = _old_animate_board(traj, tmp_path / "old.gif", frames=8)
    calls = []
    new = animate_board(traj, tmp_path / "new.gif", frames=8, progress=lambda i, n: calls.append((i, n)))
    assert new.read_bytes() == old.read_bytes()
    assert calls == [(i, 8) for i in range(8)]
    with Image.open(new) as im:
        assert im.n_frames == 8
