"""Simulation of closed loops and their frozen results."""

from idapbc.sim._batch import BatchResult
from idapbc.sim._linearize import Linearization, linearize_closed_loop
from idapbc.sim._measured import measured_states, measurement
from idapbc.sim._metrics import compute_metrics, settling_time
from idapbc.sim._native import METRICS, STATUS, NativeLoop, compile_closed_loop
from idapbc.sim._options import BATCH_METHOD, RUN_METHOD, SimOptions, default_integrator, native_method, realism_options
from idapbc.sim._realism import STOP_REASONS, StopReason
from idapbc.sim._simulate import simulate
from idapbc.sim._trajectory import Trajectory, atomic_write_bytes, json_safe
from idapbc.sim._warmup import start_background as start_kernel_warmup
from idapbc.sim._warmup import warm_kernel

__all__ = ["BATCH_METHOD", "RUN_METHOD", "default_integrator", "native_method", "realism_options", "METRICS", "STATUS", "BatchResult", "Linearization", "linearize_closed_loop", "NativeLoop", "Trajectory", "atomic_write_bytes", "compile_closed_loop", "compute_metrics", "json_safe",
           "measured_states", "measurement", "STOP_REASONS", "SimOptions", "StopReason", "settling_time", "simulate", "start_kernel_warmup", "warm_kernel"]
