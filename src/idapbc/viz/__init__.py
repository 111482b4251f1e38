"""Plots (kept out of the numerical modules)."""

from idapbc.viz._plots import plot_trajectory, save_figure

__all__ = ["plot_trajectory", "save_figure"]
