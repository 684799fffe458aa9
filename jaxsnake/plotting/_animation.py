"""Animation of a snakeboard trajectory as a GIF (matplotlib's Agg canvas with Pillow).

One figure is drawn once without its moving parts; each frame restores that background
and draws only the moving artists (the trail, the board, the spines above them and the
title) in the order a full draw uses, so the frames are pixel for pixel those of a full
redraw (`tests/test_plotting_animation.py` compares them) at several times the speed.
The GIF is written as `matplotlib.animation.PillowWriter` writes it.
"""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from PIL import Image

from ._board import board_length, draw_board, valid_coordinates


def _setup(traj, frames: int, r, title):
    """The figure, its moving artists and `update(k)` for frame k (shared by the writer
    and the tests' full-redraw reference)."""
    if frames < 1:
        raise ValueError(f"frames must be at least 1, got {frames}")
    r = board_length(traj, r)
    q = valid_coordinates(traj)
    ts = np.asarray(traj.ts)[: len(q)]
    if not len(q):
        raise ValueError("the trajectory has no valid rows to animate")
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

    moving = [trail, *artists.values()]
    return fig, ax, moving, update, len(idx)


def render_frames(traj, *, frames: int = 60, dpi: int = 80, r: float | None = None, title=None):
    """`(count, frames)`: the number of frames and an iterator of them as RGBA arrays
    (H, W, 4) of `dpi`, each drawn by restoring a background and drawing the moving
    artists over it (see the module docstring). Raises the argument errors at once."""
    fig, ax, moving, update, count = _setup(traj, frames, r, title)
    return count, _draw(fig, ax, moving, update, count, dpi)


def _draw(fig, ax, moving, update, count, dpi):
    try:
        fig.set_dpi(dpi)  # what savefig(dpi=dpi) does for each frame of a full redraw
        canvas = fig.canvas
        # In a full draw the axes draw their children by zorder: the lines (2) under the
        # spines (2.5), the title last. Those move or overlap what moves: draw them per frame.
        spines = sorted(ax.spines.values(), key=lambda s: s.get_zorder())
        dynamic = sorted(moving, key=lambda a: a.get_zorder()) + spines + [ax.title]
        for artist in dynamic:
            artist.set_animated(True)
        canvas.draw()
        background = canvas.copy_from_bbox(fig.bbox)
        renderer = canvas.get_renderer()
        for k in range(count):
            update(k)
            canvas.restore_region(background)
            for artist in dynamic:
                artist.draw(renderer)
            yield np.array(canvas.buffer_rgba())
    finally:
        plt.close(fig)


def _pillow_frame(rgba: np.ndarray) -> Image.Image:
    """As `PillowWriter.grab_frame`: RGB unless the frame has transparency."""
    im = Image.fromarray(rgba, "RGBA")
    return im if im.getextrema()[3][0] < 255 else im.convert("RGB")


def animate_board(
    traj,
    path,
    *,
    frames: int = 60,
    fps: int = 20,
    dpi: int = 80,
    r: float | None = None,
    title: str | None = None,
    progress=None,
) -> Path:
    """Write the motion of the board to the GIF `path`: the board (segment, both wheel
    axles turned by ±φ, the rotor) moving along its path, with the time in the title.

    **Arguments:** `traj` a snakeboard `Trajectory` (rows after a stop are skipped);
    `path` of the .gif; `frames` ≥ 1, sampled evenly from the outputs; `fps`; `dpi`;
    `r` [m] (default the system's); `title`; `progress` a callable
    `progress(frame, total)` called as frames are written (e.g. a tqdm update).

    **Returns:** the path written. **Raises:** `ValueError` for frames < 1 or an empty
    trajectory.
    """
    path = Path(path)
    total, rendered = render_frames(traj, frames=frames, dpi=dpi, r=r, title=title)
    images = []
    for k, rgba in enumerate(rendered):
        images.append(_pillow_frame(rgba))
        if progress is not None:
            progress(k, total)
    path.parent.mkdir(parents=True, exist_ok=True)
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return path
