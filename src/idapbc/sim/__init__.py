"""Simulation of closed loops and their frozen results."""

from idapbc.sim._metrics import compute_metrics, settling_time
from idapbc.sim._ph import simulate_ph
from idapbc.sim._simulate import simulate
from idapbc.sim._trajectory import Trajectory, atomic_write_bytes

__all__ = ["Trajectory", "atomic_write_bytes", "compute_metrics", "settling_time", "simulate", "simulate_ph"]
