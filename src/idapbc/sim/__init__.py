"""Simulation of closed loops and their frozen results."""

from idapbc.sim._metrics import compute_metrics, settling_time
from idapbc.sim._simulate import simulate
from idapbc.sim._trajectory import Trajectory, atomic_write_bytes

__all__ = ["Trajectory", "atomic_write_bytes", "compute_metrics", "settling_time", "simulate"]
