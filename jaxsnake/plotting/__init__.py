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

# --- optimisation plots ---
