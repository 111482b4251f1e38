"""Metrics of a closed-loop run."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["compute_metrics", "settling_time"]


def settling_time(t: np.ndarray, q: np.ndarray, target: np.ndarray, band: float = 0.02) -> float | None:
    """First time after which ``|q - q*|`` stays within ``band`` of ``|q(0) - q*|``.

    ``None`` when the error leaves the band again before the end (not settled).
    """
    err = np.linalg.norm(q - target, axis=1)
    if err[0] == 0:
        return 0.0
    outside = np.nonzero(err > band * err[0])[0]
    if outside.size == 0:
        return float(t[0])
    last = outside[-1]
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def compute_metrics(t: np.ndarray, q: np.ndarray, u: np.ndarray, Hd: np.ndarray, target: np.ndarray,
                    lengths: np.ndarray, input_kind: str) -> dict[str, Any]:
    final_error = float(np.linalg.norm(q[-1] - target))
    dHd = np.diff(Hd)
    metrics: dict[str, Any] = {
        "final_error": final_error,
        "settling_time": settling_time(t, q, target),
        "min_input": u.min(axis=0).tolist(),
        "max_input": u.max(axis=0).tolist(),
        "max_abs_input": float(np.max(np.abs(u))),
        "Hd_initial": float(Hd[0]),
        "Hd_final": float(Hd[-1]),
        "Hd_max_increase": float(max(0.0, dHd.max())) if dHd.size else 0.0,
        "t_final": float(t[-1]),
    }
    if input_kind == "tension":
        metrics["min_tension"] = float(u.min())
    if lengths.size:
        metrics["final_lengths"] = lengths[-1].tolist()
    return metrics
