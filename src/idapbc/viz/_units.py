"""Physical units and quantity names of a trajectory's signals, for axis labels and grouping.

Units come from the model (``MechanicalModel.units``, set by the cable-robot builder and
the benchmark systems); for a model without them (a user's ``[system]`` file) they are
inferred from the coordinate names (``x``, ``y``, ``z``: metres; ``theta``, ``alpha``...:
radians) and otherwise left blank ("no unit given"), never guessed silently.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["SignalUnits", "quantity_label", "signal_units"]

_ANGLES = {"theta", "alpha", "beta", "gamma", "phi", "psi", "th"}
_POSITIONS = {"x", "y", "z", "x_r", "y_r", "z_r"}
_QUANTITY = {"m": "position", "rad": "angle", "N": "force", "N·m": "torque", "m/s²": "acceleration input",
             "rad/s²": "angular acceleration input", "N·s": "linear momentum", "N·m·s": "angular momentum",
             "m/s": "velocity", "rad/s": "angular velocity", "J": "energy", "J/kg": "energy per unit mass"}
_MOMENTUM = {"m": "N·s", "rad": "N·m·s"}


def quantity_label(unit: str, kind: str = "") -> str:
    """Axis label for a group of signals in ``unit`` (``"position [m]"``); ``kind`` overrides the quantity name."""
    name = kind or _QUANTITY.get(unit, "value")
    return f"{name} [{unit}]" if unit else f"{name} (no unit given)"


@dataclass(frozen=True)
class SignalUnits:
    """Units of coordinates ``q``, momenta ``p``, inputs ``u`` (by position) and of the energy ``Hd``."""

    q: tuple[str, ...]
    p: tuple[str, ...]
    u: tuple[str, ...]
    energy: str
    input_quantity: str

    def groups(self, which: str) -> list[tuple[str, list[int]]]:
        """Indices of the signals of ``which`` (``"q"``, ``"p"``, ``"u"``) grouped by unit, first-seen order."""
        units = getattr(self, which)
        out: dict[str, list[int]] = {}
        for i, u in enumerate(units):
            out.setdefault(u, []).append(i)
        return list(out.items())


def _infer(name: str) -> str:
    base = name.lower()
    if base in _ANGLES:
        return "rad"
    if base in _POSITIONS:
        return "m"
    return ""


def signal_units(coordinate_names: Sequence[str], input_names: Sequence[str], model: Any = None,
                 input_kind: str = "force") -> SignalUnits:
    """Units of a trajectory's signals from ``model.units`` (when given), else inferred from the names.

    Parameters
    ----------
    coordinate_names, input_names : names as in the trajectory
    model : MechanicalModel or None
    input_kind : ``"tension"`` labels the input axis "tension"

    Examples
    --------
    >>> su = signal_units(["x", "y", "theta"], ["T1", "T2"], input_kind="tension")
    >>> su.q, su.p, su.u
    (('m', 'm', 'rad'), ('N·s', 'N·s', 'N·m·s'), ('N', 'N'))
    """
    given: Mapping[str, str] = dict(getattr(model, "units", {}) or {})
    q = tuple(given.get(c, _infer(c)) for c in coordinate_names)
    p = tuple(given.get(f"p_{c}", _MOMENTUM.get(u, "")) for c, u in zip(coordinate_names, q, strict=True))
    kind = getattr(model, "input_kind", input_kind)
    u = tuple(given.get(n, "N" if kind == "tension" else "") for n in input_names)
    energy = given.get("energy", "J" if kind == "tension" else "")
    return SignalUnits(q=q, p=p, u=u, energy=energy, input_quantity="tension" if kind == "tension" else "")
