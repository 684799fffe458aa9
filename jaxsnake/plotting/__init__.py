"""Plots and animations (matplotlib). Nothing in the package depends on this layer."""

# --- time series and thesis figures ---

# --- board drawing, paths, animation ---

# --- optimisation plots ---
