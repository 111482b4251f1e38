"""Exception hierarchy of idapbc.

Every error raised on bad input derives from :class:`IdapbcError`, so a caller
(or the CLI, which maps it to exit status 2) can catch the whole family.  The
messages say what was received, what was expected and how to fix it; where
several problems are found at once they are all listed.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = [
    "IdapbcError",
    "ModelError",
    "DesignError",
    "NoSolutionError",
    "PDEError",
    "CertificateError",
    "EquilibriumError",
    "BoundsError",
    "ScenarioError",
    "SimulationError",
]


class IdapbcError(ValueError):
    """Base class of every idapbc input or validation error."""

    def __init__(self, problems: str | Iterable[str], *, header: str | None = None) -> None:
        if isinstance(problems, str):
            problems = [problems]
        self.problems: tuple[str, ...] = tuple(problems)
        if header is None and len(self.problems) == 1:
            text = self.problems[0]
        else:
            head = header or f"{len(self.problems)} problems found"
            text = head + ":\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(text)


class ModelError(IdapbcError):
    """A model (M, V, G, R, parameters) is malformed."""


class DesignError(IdapbcError):
    """A design cannot be built (bad target, gains, shape, ...)."""


class EquilibriumError(DesignError):
    """The requested target is not an equilibrium of the model."""


class CertificateError(DesignError):
    """A design failed one of its certificate checks."""


class BoundsError(IdapbcError):
    """Input bounds are inconsistent (lower > upper, negative tension, ...)."""


class ScenarioError(IdapbcError):
    """A scenario file or an override is malformed."""


class SimulationError(IdapbcError):
    """A simulation could not be set up or run."""


class PDEError(IdapbcError):
    """A PDE is malformed (shapes, symbols)."""


class NoSolutionError(PDEError):
    """No certified solution was found (or none exists); the message says which and why."""
