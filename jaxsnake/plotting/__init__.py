"""Plots and animations (matplotlib). Nothing in the package depends on this layer."""

# --- time series and thesis figures ---
from ._figures import COMPARISON_FIGURE as COMPARISON_FIGURE
from ._figures import axis_label as axis_label
from ._figures import plot_coordinates as plot_coordinates
from ._figures import plot_formulation_comparison as plot_formulation_comparison
from ._figures import plot_time_series as plot_time_series
from ._figures import save_thesis_figures as save_thesis_figures
from ._figures import thesis_figure_names as thesis_figure_names

# --- board drawing, paths, animation ---
# isort: split
from ._animation import animate_board as animate_board
from ._board import board_segments as board_segments
from ._board import draw_board as draw_board
from ._board import plot_path as plot_path

# --- optimisation plots ---
from ._optimization import plot_before_after as plot_before_after
from ._optimization import plot_loss_curve as plot_loss_curve
