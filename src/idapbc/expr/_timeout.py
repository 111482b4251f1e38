"""A wall-clock budget for symbolic work that SymPy cannot bound itself."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["BudgetExceeded", "time_limit"]


class BudgetExceeded(BaseException):
    """Raised inside a :func:`time_limit` block when its budget runs out.

    A ``BaseException`` (like ``KeyboardInterrupt``), so library code that catches ``Exception`` (SymPy does, in
    places) cannot swallow it; and the alarm repeats every 50 ms until the block has exited, in case it is.
    """


_INTERRUPTIBLE = (f"{os.sep}sympy{os.sep}", f"{os.sep}mpmath{os.sep}", f"{os.sep}idapbc{os.sep}")


def _interruptible(filename: str) -> bool:
    """Whether the alarm may raise in code from ``filename`` (SymPy, mpmath or idapbc itself)."""
    return any(part in filename for part in _INTERRUPTIBLE)


@contextmanager
def time_limit(seconds: float | None) -> Iterator[bool]:
    """Interrupt the block with :class:`BudgetExceeded` after ``seconds``.

    Uses ``SIGALRM`` (``setitimer``), so the limit is enforced only in the main
    thread of a POSIX process; elsewhere the block runs unbounded and the
    context value is ``False`` so the caller can say so.
    """
    usable = (
        seconds is not None
        and seconds > 0
        and hasattr(signal, "setitimer")
        and threading.current_thread() is threading.main_thread()
    )
    if not usable:
        yield False
        return

    def _raise(signum: int, frame: Any) -> None:
        # Raise only inside the work being bounded: a handler runs in whatever Python code is executing, and an
        # exception raised in, e.g., a garbage-collector callback (hypothesis installs one) is "unraisable": it
        # would be lost and reported as a warning.  Elsewhere, wait for the next alarm (every 50 ms).
        if frame is None or not _interruptible(frame.f_code.co_filename):
            return
        raise BudgetExceeded(f"symbolic work exceeded its budget of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _raise)
    signal.setitimer(signal.ITIMER_REAL, float(seconds), 0.05)  # type: ignore[arg-type]
    try:
        yield True
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)
