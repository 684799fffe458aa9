"""Simulation: integration of the Hamilton–Jacobi (Güler) system of singular Lagrangians."""

from ._hamilton_jacobi import GulerTrajectory as GulerTrajectory
from ._hamilton_jacobi import integrate_guler as integrate_guler
