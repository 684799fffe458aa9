"""Plots of gait optimisation: loss curves and paths before and after."""

import matplotlib.pyplot as plt
import numpy as np

from ._board import plot_path

# --- optimisation plots ---


def plot_loss_curve(
    history, *, ax=None, title: str = "optimisation", label: str | None = None, by: str = "iteration"
):
    """The loss against iterations (`by="iteration"`) or against gradient evaluations
    (`by="evaluations"`), with the best-so-far loss; returns the axes.

    **Arguments:** `history` an `optimize.History`; `ax`; `title`; `label`.
    **Raises:** `ValueError` for an unknown `by`."""
    if by not in ("iteration", "evaluations"):
        raise ValueError(f"by must be 'iteration' or 'evaluations', got {by!r}")
    loss = np.asarray(history.loss)
    x = np.arange(len(loss)) if by == "iteration" else np.asarray(history.evaluations)
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4), layout="constrained")
    ax.plot(x, loss, linewidth=1.0, alpha=0.6, label=label or "loss")
    ax.plot(
        x,
        np.minimum.accumulate(np.where(np.isfinite(loss), loss, np.inf)),
        linewidth=1.8,
        label="best so far",
    )
    ax.set_xlabel("iteration" if by == "iteration" else "gradient evaluations")
    ax.set_ylabel("objective")
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    return ax


def plot_before_after(before, after, *, boards: int = 6, title: str = "path before and after optimisation"):
    """The paths of the board under the initial and the optimised gait, side by side;
    returns the figure."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), layout="constrained")
    plot_path(before, boards=boards, ax=axes[0], title="before")
    plot_path(after, boards=boards, ax=axes[1], title="after")
    fig.suptitle(title)
    return fig
