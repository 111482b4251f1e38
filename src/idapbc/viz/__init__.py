"""Plots (kept out of the numerical modules)."""

from idapbc.viz._plots import plot_trajectory, save_figure
from idapbc.viz._roa import plot_roa
from idapbc.viz._workspace import plot_equilibrium_manifold, plot_workspace

__all__ = ["plot_roa", "plot_equilibrium_manifold", "plot_trajectory", "plot_workspace", "save_figure"]
