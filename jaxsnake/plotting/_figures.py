"""Time series of trajectories and the thesis's Figures 2.2–2.17 (matplotlib)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

# Axis labels with units, by coordinate or momentum name. λ̇ multiplies a velocity G in
# L₁ (2.8), so λ̇ is a momentum [kg·m/s] and λ is in kg·m.
LABELS = {
    "x": "x [m]",
    "y": "y [m]",
    "z": "z [m]",
    "theta": "θ [rad]",
    "psi": "ψ [rad]",
    "phi": "φ [rad]",
    "lambda1": "λ₁ [kg·m]",
    "lambda2": "λ₂ [kg·m]",
    "p3": "p₃ = ∂L₁/∂θ̇ [kg·m²/s]",
    "p5": "p₅ = ∂L₁/∂φ̇ [kg·m²/s]",
    "energy": "H [J]",
}

THESIS_COORDINATES = ("x", "y", "theta", "psi", "phi", "lambda1", "lambda2")
"""The order of Figures 2.2–2.8 and 2.9–2.15."""


def axis_label(name: str) -> str:
    """The axis label with its unit for a coordinate or momentum name (the name if unknown)."""
    return LABELS.get(name, name)


def plot_time_series(ts, values, *, name: str, title: str | None = None, ax=None, label=None, **kwargs):
    """Plot one quantity against time [s] on `ax` (a new figure if `None`); returns `ax`.

    **Arguments:** `ts` (T,) in s; `values` (T,); `name` selects the y label with its unit
    (`LABELS`); `title`; `label` for a legend; further keywords go to `ax.plot`.
    """
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 3.6), layout="constrained")
    ax.plot(np.asarray(ts), np.asarray(values), label=label, **kwargs)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(axis_label(name))
    if title is not None:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return ax


def plot_coordinates(traj, names=None, *, axes=None, title: str | None = None, label=None, **kwargs):
    """One panel per coordinate of a `Trajectory` against time; returns the figure.

    **Arguments:** `traj` a `Trajectory`; `names` coordinate names (default all,
    `traj.coordinate_names`); `axes` existing axes to draw into (one per name), e.g. to
    overlay two trajectories; `title` of the figure; `label` for legends.

    **Raises:** `ValueError` for an unknown coordinate name or a wrong number of axes.
    """
    names = tuple(traj.coordinate_names if names is None else names)
    if axes is None:
        fig, axes = plt.subplots(
            len(names), 1, figsize=(7, 1.9 * len(names)), sharex=True, layout="constrained"
        )
        axes = np.atleast_1d(axes)
    else:
        axes = np.atleast_1d(axes)
        fig = axes[0].figure
    if len(axes) != len(names):
        raise ValueError(f"got {len(axes)} axes for {len(names)} coordinates")
    for ax, name in zip(axes, names, strict=True):
        plot_time_series(traj.ts, traj.coordinate(name), name=name, ax=ax, label=label, **kwargs)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    if title is not None:
        fig.suptitle(title)
    return fig


def plot_formulation_comparison(lagrangian, hamiltonian, names=THESIS_COORDINATES):
    """Both formulations overlaid (left) and their difference q_Lagrange − q_Hamilton
    (right, log scale of the absolute value), one row per coordinate; returns the figure.

    **Arguments:** `lagrangian`, `hamiltonian`: the two `Trajectory`s of the extended
    model on the same output times; `names`: the coordinates to show (default the
    thesis's x, y, θ, ψ, φ, λ₁, λ₂).
    """
    names = tuple(names)
    fig, axes = plt.subplots(len(names), 2, figsize=(11, 1.9 * len(names)), sharex=True, layout="constrained")
    axes = np.atleast_2d(axes)
    ts = np.asarray(lagrangian.ts)
    for row, name in zip(axes, names, strict=True):
        a, b = np.asarray(lagrangian.coordinate(name)), np.asarray(hamiltonian.coordinate(name))
        plot_time_series(ts, a, name=name, ax=row[0], label="Lagrangian (2.10)")
        plot_time_series(ts, b, name=name, ax=row[0], label="Hamiltonian (2.29)", linestyle="--")
        diff = np.abs(a - b)
        row[1].semilogy(ts, np.where(diff > 0, diff, np.nan))
        symbol, _, unit = axis_label(name).partition(" [")
        row[1].set_ylabel(f"|Δ{symbol}| [{unit}" if unit else f"|Δ{symbol}|")
        row[1].grid(True, alpha=0.3)
        if name != names[-1]:
            row[0].set_xlabel("")
    axes[0, 0].legend(fontsize="small")
    axes[0, 0].set_title("both formulations")
    axes[0, 1].set_title("|Lagrangian − Hamiltonian|")
    axes[-1, 0].set_xlabel("t [s]")
    axes[-1, 1].set_xlabel("t [s]")
    fig.suptitle("Thesis example: Euler–Lagrange (2.10) versus Hamilton (2.29)")
    return fig


def thesis_figure_names() -> list[str]:
    """File names of the thesis figures in order: fig2_2_x.png … fig2_17_p5.png."""
    names = [f"fig2_{2 + i}_{c}.png" for i, c in enumerate(THESIS_COORDINATES)]
    names += [f"fig2_{9 + i}_{c}.png" for i, c in enumerate(THESIS_COORDINATES)]
    return names + ["fig2_16_p3.png", "fig2_17_p5.png"]


COMPARISON_FIGURE = "thesis_comparison.png"
"""The file name of the figure that overlays both formulations with their difference."""


def save_thesis_figures(repro, out_dir, *, dpi: int = 100, progress=None) -> list[Path]:
    """Write Figures 2.2–2.17 and the comparison figure of a `ThesisReproduction` as PNGs.

    Figures 2.2–2.8: the Lagrangian solution's x, y, θ, ψ, φ, λ₁, λ₂; 2.9–2.15 the
    Hamiltonian solution's; 2.16–2.17 its p₃ (2.36), p₅ (2.37); `COMPARISON_FIGURE` both
    overlaid with their difference. `progress` is called once per file written (e.g. a
    tqdm bar's `update`). Returns the paths.

    **Arguments:** `repro` a `ThesisReproduction` (`jaxsnake.thesis.reproduce_thesis`);
    `out_dir`, created if missing; `dpi` of the PNGs.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lag, ham = repro.lagrangian, repro.hamiltonian
    names = thesis_figure_names()
    series = [(lag, c, "Lagrangian") for c in THESIS_COORDINATES]
    series += [(ham, c, "Hamiltonian") for c in THESIS_COORDINATES]
    p = np.asarray(ham.p)
    paths = []

    def save(fig, name):
        path = out / name
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        paths.append(path)
        if progress is not None:
            progress(1)

    for fname, (traj, coord, form) in zip(names, series, strict=False):
        number = fname.split("_")[1]
        ax = plot_time_series(traj.ts, traj.coordinate(coord), name=coord)
        ax.set_title(f"Figure 2.{number}: {axis_label(coord).split(' [')[0]} ({form} formulation)")
        save(ax.figure, fname)
    for fname, idx, pname in ((names[-2], 2, "p3"), (names[-1], 4, "p5")):
        number = fname.split("_")[1]
        ax = plot_time_series(ham.ts, p[:, idx], name=pname)
        ax.set_title(f"Figure 2.{number}: {axis_label(pname).split(' = ')[0]} (Hamiltonian formulation)")
        save(ax.figure, fname)
    save(plot_formulation_comparison(lag, ham), COMPARISON_FIGURE)
    return paths
