"""Drawing the snakeboard in the plane: board, wheel axles, rotor; paths with boards."""

import matplotlib.pyplot as plt
import numpy as np


def board_segments(q, r: float) -> dict[str, np.ndarray]:
    """Line segments of the board at configuration q = (x, y, θ, ψ, φ), in metres.

    Geometry of (2.2)–(2.3): the back wheel set sits at −r along the heading and rolls in
    the direction θ + φ (constraint G₁), the front one at +r rolls in θ − φ (G₂); each
    axle is drawn across its rolling direction, 0.7 r long. The rotor is a circle of radius
    0.3 r at the centre with a spoke at angle θ + ψ.

    **Returns:** a dict of (2, 2) arrays of end points (`board`, `back_axle`, `front_axle`,
    `back_wheel`, `front_wheel`, `rotor_spoke`) and `rotor` (32, 2), the rotor circle.
    """
    x, y, theta, psi, phi = (float(v) for v in np.asarray(q)[:5])
    c = np.array([x, y])
    heading = np.array([np.cos(theta), np.sin(theta)])
    half_axle, half_wheel = 0.35 * r, 0.15 * r

    def direction(angle):
        return np.array([np.cos(angle), np.sin(angle)])

    out = {"board": np.stack([c - r * heading, c + r * heading])}
    for name, sign, wheel_angle in (("back", -1.0, theta + phi), ("front", 1.0, theta - phi)):
        centre = c + sign * r * heading
        across = direction(wheel_angle + np.pi / 2)
        along = direction(wheel_angle)
        out[f"{name}_axle"] = np.stack([centre - half_axle * across, centre + half_axle * across])
        out[f"{name}_wheel"] = np.stack([centre - half_wheel * along, centre + half_wheel * along])
    s = np.linspace(0.0, 2 * np.pi, 32)
    out["rotor"] = c + 0.3 * r * np.stack([np.cos(s), np.sin(s)], axis=1)
    out["rotor_spoke"] = np.stack([c, c + 0.3 * r * direction(theta + psi)])
    return out


_STYLE = {
    "board": dict(color="tab:brown", linewidth=3.0),
    "back_axle": dict(color="k", linewidth=1.5),
    "front_axle": dict(color="k", linewidth=1.5),
    "back_wheel": dict(color="tab:red", linewidth=3.0),
    "front_wheel": dict(color="tab:blue", linewidth=3.0),
    "rotor": dict(color="tab:green", linewidth=1.2),
    "rotor_spoke": dict(color="tab:green", linewidth=1.2),
}


def draw_board(ax, q, r: float, *, alpha: float = 1.0, artists=None):
    """Draw (or, given `artists` from an earlier call, move) the board at q on `ax`.

    **Arguments:** `ax` matplotlib axes in metres; `q` (≥ 5,) = (x, y, θ, ψ, φ, …);
    `r` half the wheelbase [m]; `alpha` transparency.

    **Returns:** dict of `Line2D` artists, keyed as `board_segments`.
    """
    segments = board_segments(q, r)
    if artists is None:
        artists = {}
        for name, pts in segments.items():
            (artists[name],) = ax.plot(
                pts[:, 0], pts[:, 1], alpha=alpha, solid_capstyle="round", **_STYLE[name]
            )
    else:
        for name, pts in segments.items():
            artists[name].set_data(pts[:, 0], pts[:, 1])
    return artists


def board_length(traj, r):
    if r is not None:
        return float(r)
    params = getattr(traj.system, "params", None)
    if params is None or not hasattr(params, "r"):
        raise ValueError("give r: the trajectory's system is not a snakeboard")
    return float(params.r)


def valid_coordinates(traj):
    q = np.asarray(traj.q)
    return q[np.all(np.isfinite(q), axis=1)]


def plot_path(
    traj, *, boards: int = 8, r: float | None = None, ax=None, title: str | None = None, label=None
):
    """The path of the board's centre in the plane with the board drawn at `boards`
    evenly spaced output times (first and last included); returns the axes.

    **Arguments:** `traj` a snakeboard `Trajectory`; `boards` ≥ 0; `r` [m] (default the
    system's); `ax`; `title`; `label` for the path's legend entry.

    **Raises:** `ValueError` if `r` is needed and unknown, or `boards` < 0.
    """
    if boards < 0:
        raise ValueError(f"boards must be non-negative, got {boards}")
    r = board_length(traj, r)
    q = valid_coordinates(traj)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 5), layout="constrained")
    ax.plot(q[:, 0], q[:, 1], color="0.3", linewidth=1.0, label=label or "centre path")
    if boards and len(q):
        idx = np.unique(np.linspace(0, len(q) - 1, boards).round().astype(int))
        for k, i in enumerate(idx):
            draw_board(ax, q[i], r, alpha=0.35 + 0.65 * (k + 1) / len(idx))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"path of the board ({traj.model} model)")
    ax.grid(True, alpha=0.3)
    return ax
