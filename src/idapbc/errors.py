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
    "ResourceError",
    "available_memory",
    "check_memory",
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


class ResourceError(IdapbcError):
    """A request would need more memory (or time) than the machine has: a budget was exceeded."""


def available_memory() -> int:
    """Bytes of physical memory available now (``sysconf``), or 4 GiB where that is unknown."""
    import os

    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return 4 << 30


_SMALL = 16 * 2**20


def check_memory(nbytes: float, what: str, fix: str, *, fraction: float = 0.5) -> None:
    """Raise :class:`ResourceError` before allocating ``nbytes`` if that exceeds ``fraction`` of the free memory.

    ``what`` names the allocation (e.g. ``"200,000 trajectory samples x 6 states"``), ``fix`` how to shrink it.
    """
    if 0 <= nbytes < _SMALL:  # no machine here has less free memory than this: skip reading it
        return
    limit = fraction * available_memory()
    if not nbytes <= limit:  # also rejects nan
        raise ResourceError(f"{what} needs about {_size(nbytes)}, more than the {_size(limit)} allowed "
                            f"({fraction:.0%} of the free memory): {fix}")


def _size(nbytes: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(nbytes) < 1024 or unit == "PiB":
            return f"{nbytes:.3g} {unit}"
        nbytes /= 1024
    return f"{nbytes:.3g} PiB"
