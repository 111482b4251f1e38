"""Plots, geometry pictures and animations (kept out of the numerical modules)."""

from idapbc.viz._compare import plot_comparison
from idapbc.viz._geometry import animate, plot_geometry
from idapbc.viz._mechanism import Mechanism, mechanism_for
from idapbc.viz._plots import (
    PANELS,
    hd_behaviour,
    plot_overview,
    plot_trajectory,
    resolve_model,
    save_figure,
    target_segments,
    trajectory_units,
    trajectory_velocities,
)
from idapbc.viz._roa import plot_roa
from idapbc.viz._units import SignalUnits, quantity_label, signal_units
from idapbc.viz._workspace import plot_equilibrium_manifold, plot_workspace

__all__ = ["PANELS", "Mechanism", "SignalUnits", "animate", "hd_behaviour", "mechanism_for", "plot_comparison", "plot_equilibrium_manifold",
           "plot_geometry", "plot_overview", "plot_roa", "plot_trajectory", "plot_workspace", "quantity_label", "resolve_model", "save_figure",
           "signal_units", "target_segments", "trajectory_units", "trajectory_velocities"]
