"""Realism options shared by the integrators: sampled-data control, measurement noise, stop events.

Both closed-loop integrators (the SciPy reference :func:`idapbc.sim.simulate`
and the compiled :class:`idapbc.sim.NativeLoop`) take the same options with
the same meaning:

* ``control_rate`` (Hz): zero-order hold.  The input is computed at the
  sample instants ``t_k = k / control_rate`` from the measured state and held
  until ``t_{k+1}``; the integrator lands on every ``t_k`` and restarts there.
* ``noise`` (one number, or 2n standard deviations for the entries of q and p)
  with ``seed``: the measured state at ``t_k`` is ``x(t_k) + noise_k``, with
  ``noise_k`` row ``min(k, rows - 1)`` of one table drawn up front by
  ``default_rng(seed).standard_normal((rows, 2n)) * sigma`` (``rows =
  ceil(t_final * control_rate) + 2``), so both integrators see the same noise.
* ``box`` (n pairs ``[low, high]``): the run stops with ``left_box`` when a
  coordinate leaves its interval.
* ``saturate``: apply the input bounds (5.48).  With ``False`` and cable
  tensions as inputs, a tension below its lower bound (0 when none is given)
  stops the run with ``cable_slack``; in continuous time the law is watched
  along the trajectory, with a zero-order hold the held input is checked at the
  sample instants (it does not change in between).
* a non-finite state (or a floating-point failure of the right-hand side)
  stops the run with ``non_finite`` at the last good step.

``metrics["stop_reason"]`` is the name of a :class:`StopReason` (whose values
are the status codes of the native loop; :data:`STOP_REASONS` maps codes to
names); :meth:`StopReason.message` says what it means and what to try.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["STOP_REASONS", "Realism", "StopReason", "realism_problems"]


class StopReason(enum.IntEnum):
    """Why a run ended; the value is the native loop's status code, the name (lower case) ``metrics["stop_reason"]``."""

    COMPLETED = 0
    NON_FINITE = 1
    CABLE_SLACK = 2
    LEFT_BOX = 3
    STEP_TOO_SMALL = 4
    MAX_STEPS = 5

    @property
    def label(self) -> str:
        """The name used in metrics, tables and JSON (``"completed"``, ``"cable_slack"``, ...)."""
        return self.name.lower()

    @classmethod
    def of(cls, value: int | str) -> StopReason:
        """The reason of a status code or a label."""
        if isinstance(value, str):
            try:
                return cls[value.upper()]
            except KeyError:
                raise ValueError(f"unknown stop reason {value!r}; one of {[r.label for r in cls]}") from None
        return cls(int(value))

    @property
    def message(self) -> str:
        """What the reason means for the run, and what to try."""
        return _MESSAGES[self]


_MESSAGES = {
    StopReason.COMPLETED: "the run reached t_final",
    StopReason.NON_FINITE: "the state or the input became non-finite (NaN or inf): the closed loop left the model's "
                           "domain (e.g. a singular M(q) or G(q)); the run ends at the last good step",
    StopReason.CABLE_SLACK: "a cable tension fell below its lower bound with saturation off (saturate = false): "
                            "bound the inputs (Chapter 5 laws) or turn saturation on",
    StopReason.LEFT_BOX: "a coordinate left simulation.box: the closed loop leaves the workspace from this start",
    StopReason.STEP_TOO_SMALL: "the step size fell below the spacing of floats at t (a finite-time blow-up of the "
                               "closed loop or its disturbance)",
    StopReason.MAX_STEPS: "the step budget (max_steps) ran out before t_final: the closed loop is stiff or fast "
                          "here; loosen rtol/atol, shorten t_final or raise max_steps",
}
STOP_REASONS = {int(r): r.label for r in StopReason}


@dataclass(frozen=True, eq=False)
class Realism:
    """Validated realism options of one run (see the module docstring).

    Attributes
    ----------
    period : float
        Sampling period ``1 / control_rate`` (0 for continuous control).
    sigma : ndarray (2n,)
        Standard deviations of the measurement noise on (q, p).
    noise_rows : int
        Rows of the noise table (sample instants covered, plus margin).
    seed : int or None
    box : ndarray (n, 2) or None
    saturate : bool
    check_slack : bool
        ``input_kind == "tension" and not saturate``.
    lo_slack : ndarray (m,)
        Lower bounds with -inf replaced by 0 (the slack threshold).
    """

    period: float
    sigma: np.ndarray
    noise_rows: int
    seed: int | None
    box: np.ndarray | None
    saturate: bool
    check_slack: bool
    lo_slack: np.ndarray

    @property
    def held(self) -> bool:
        return self.period > 0.0

    def noise_table(self) -> np.ndarray:
        """Measurement noise at the sample instants (rows), seeded; the draw order of ``NativeLoop.noise``."""
        if not np.any(self.sigma > 0):
            return np.zeros((1, self.sigma.size))
        rng = np.random.default_rng(self.seed)
        return rng.standard_normal((self.noise_rows, self.sigma.size)) * self.sigma

    def box_margin(self, q: np.ndarray) -> float:
        """Smallest distance of q to the faces of the box (negative outside); +inf without a box."""
        if self.box is None:
            return float("inf")
        return float(np.min(np.minimum(q - self.box[:, 0], self.box[:, 1] - q)))

    def slack_margin(self, u: np.ndarray) -> float:
        """Smallest tension above its lower bound (negative when a cable is slack); +inf when not checked."""
        if not self.check_slack:
            return float("inf")
        return float(np.min(np.asarray(u, dtype=float) - self.lo_slack))


def realism_problems(model: Any, lower: Sequence[float], t_final: float, control_rate: float | None, noise: Any,
                     seed: int | None, box: Any, saturate: bool) -> tuple[Realism | None, list[str]]:
    """Validate the realism options of a run of ``model`` (messages as in ``NativeLoop.run``).

    Returns the options and an empty list, or ``None`` and every problem found.
    """
    n = model.n
    problems: list[str] = []
    if control_rate is not None and not (np.isfinite(control_rate) and control_rate > 0):
        problems.append(f"control_rate must be a positive number of samples per second, got {control_rate}")
    label = "noise (one standard deviation per q and p entry)"
    try:
        sigma = np.zeros(2 * n) if noise is None else np.asarray(noise, dtype=float)
    except (TypeError, ValueError):
        problems.append(f"{label}: expected 1 or {2 * n} numbers, got {noise!r}")
        sigma = np.zeros(2 * n)
    if sigma.ndim == 0:
        sigma = np.full(2 * n, float(sigma))
    if sigma.shape != (2 * n,):
        problems.append(f"{label} has {sigma.size} entries, expected 1 or {2 * n}")
        sigma = np.zeros(2 * n)
    if np.any(sigma < 0) or np.any(np.isnan(sigma)):
        problems.append(f"noise standard deviations must be >= 0, got {sigma.tolist()}")
    if np.any(sigma > 0) and control_rate is None:
        problems.append("measurement noise needs sampled-data control: set control_rate (samples per second)")
    b = None
    if box is not None:
        try:
            b = np.asarray(box, dtype=float)
        except (TypeError, ValueError):
            b = np.zeros((0,))
        if b.shape != (n, 2) or np.any(b[:, 0] >= b[:, 1]):
            shown = b.tolist() if b.size else box
            problems.append(f"box must be {n} pairs [low, high] with low < high (one per coordinate "
                            f"{list(model.coordinate_names)}), got {shown}")
            b = None
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        problems.append(f"seed must be a non-negative integer, got {seed!r}")
    if problems:
        return None, problems
    lo = np.asarray(lower, dtype=float)
    rows = 1 if control_rate is None or not np.isfinite(t_final) else int(np.ceil(t_final * control_rate)) + 2
    return Realism(period=0.0 if control_rate is None else 1.0 / float(control_rate), sigma=np.ascontiguousarray(sigma),
                   noise_rows=rows, seed=None if seed is None else int(seed), box=b, saturate=bool(saturate),
                   check_slack=bool(model.input_kind == "tension" and not saturate),
                   lo_slack=np.where(np.isfinite(lo), lo, 0.0)), []
