"""Tension distribution for redundantly actuated robots: the controller uses
:func:`idapbc.model.distribute_tensions` (closed form with clamping, see
``idapbc/model/_distribution.py``); it lives in the model layer because the
designs use it too (the constants of Theorem 1 are static tensions)."""

from idapbc.model import distribute_tensions, reference_tensions

__all__ = ["distribute_tensions", "reference_tensions"]
