"""Remark 6: excursion of each coordinate from the level ``Vd(q* + d e_i) - Vd(q*) = Hd(t0)``.

The thesis's recipe fixes the other coordinates at ``q*`` (the axis lines); the
rigorous excursion, the range of ``q_i`` over the whole sublevel set, is
:func:`idapbc.bounds.excursions` (branch and bound).  The axis value is a lower
bound of the rigorous one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import sympy as sp

from idapbc.design import Design

__all__ = ["axis_excursions"]


def axis_excursions(design: Design, level: float, box: Sequence[Sequence[float]], grid: int = 4001) -> dict[str, dict[str, Any]]:
    """Per coordinate: the values ``q_i* + d`` (d < 0 and d > 0) where ``Vd - Vd(q*)`` first reaches ``level``
    along the axis line through ``q*`` inside ``box`` (``reached_box`` when it never does).

    Points where ``Vd`` is undefined count as beyond the level (the design's domain ends there).

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import benchmark_design
    >>> d = benchmark_design(get_model("ball-beam"), gains={"kp": 5.0}, Kv=5.0)
    >>> ax = axis_excursions(d, 0.2415, [(-1.9, 1.9), (-0.6, 0.6)])
    >>> [round(v, 4) for v in ax["q2"]["range"]]
    [-0.1808, 0.1808]
    """
    from scipy import optimize  # here, not at import: the command line loads this module for every command

    model = design.model
    sub = dict(zip(model.parameter_symbols, model.param_values(), strict=True))
    q = model.coordinates
    Vd = sp.lambdify(q, design.Vd.xreplace(sub), modules="numpy")
    star = np.asarray(design.target, dtype=float)
    v_star = float(Vd(*star))
    out = {}
    for i, name in enumerate(model.coordinate_names):

        def f(t: float, i: int = i) -> float:
            x = star.copy()
            x[i] = t
            with np.errstate(all="ignore"):
                val = float(Vd(*x)) - v_star - level
            return val if np.isfinite(val) else np.inf

        ends = []
        reached = []
        for end in (float(box[i][0]), float(box[i][1])):
            ts = np.linspace(star[i], end, grid)
            vals = np.array([f(t) for t in ts])
            above = np.flatnonzero(vals > 0)
            if above.size == 0:
                ends.append(end)
                reached.append(True)
                continue
            j = int(above[0])
            a, b = ts[j - 1], ts[j]
            ends.append(optimize.brentq(f, a, b, xtol=1e-13) if np.isfinite(vals[j]) else _bisect_inf(f, a, b))
            reached.append(False)
        out[name] = {"range": [float(ends[0]), float(ends[1])], "max_abs_deviation": float(max(star[i] - ends[0], ends[1] - star[i])),
                     "reached_box": reached}
    return out


def _bisect_inf(f: Any, a: float, b: float) -> float:
    """The level crossing in ``[a, b]`` where ``f(a) <= 0`` and ``f(b)`` is +inf (undefined): bisection."""
    for _ in range(200):
        mid = 0.5 * (a + b)
        if f(mid) > 0:
            b = mid
        else:
            a = mid
        if abs(b - a) < 1e-13:
            break
    return 0.5 * (a + b)
