"""Animation of a snakeboard trajectory as a GIF (matplotlib with Pillow)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter

from ._board import board_length, draw_board, valid_coordinates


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
        return [trail, *artists.values()]

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    anim = FuncAnimation(fig, update, frames=len(idx), blit=False)
    callback = None if progress is None else (lambda i, n: progress(i, n))
    anim.save(path, writer=PillowWriter(fps=fps), dpi=dpi, progress_callback=callback)
    plt.close(fig)
    return path
