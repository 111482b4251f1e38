"""A wall-clock budget for symbolic work that SymPy cannot bound itself."""

from __future__ import annotations

import os
import signal
import threading
import time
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


_DEADLINES: list[float] = []  # enclosing time_limit deadlines (time.monotonic()), innermost last


@contextmanager
def time_limit(seconds: float | None) -> Iterator[bool]:
    """Interrupt the block with :class:`BudgetExceeded` after ``seconds``.

    Blocks nest: an inner block ends at the earlier of its own and its enclosing blocks' deadlines, and on
    exit re-arms the enclosing deadline (so a total budget around many bounded steps holds).  Uses
    ``SIGALRM`` (``setitimer``), so the limit is enforced only in the main thread of a POSIX process;
    elsewhere the block runs unbounded and the context value is ``False`` so the caller can say so.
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
    assert seconds is not None
    now = time.monotonic()
    deadline = min([now + float(seconds), *_DEADLINES])
    if deadline <= now:
        raise BudgetExceeded(f"symbolic work exceeded its budget of {seconds:g} s")

    def _raise(signum: int, frame: Any) -> None:
        # Raise only inside the work being bounded: a handler runs in whatever Python code is executing, and an
        # exception raised in, e.g., a garbage-collector callback (hypothesis installs one) is "unraisable": it
        # would be lost and reported as a warning.  Elsewhere, wait for the next alarm (every 50 ms).
        # Never inside this module (the bookkeeping of entering and leaving a block must complete), and only when
        # the innermost deadline has passed (a stale alarm raises nothing).
        if frame is None or frame.f_code.co_filename == __file__ or not _interruptible(frame.f_code.co_filename):
            return
        if not _DEADLINES or time.monotonic() < _DEADLINES[-1] - 1e-3:
            return
        raise BudgetExceeded(f"symbolic work exceeded its budget of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, _raise)
    _DEADLINES.append(deadline)
    signal.setitimer(signal.ITIMER_REAL, max(deadline - now, 1e-3), 0.05)  # type: ignore[arg-type]
    try:
        yield True
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        _DEADLINES.pop()
        signal.signal(signal.SIGALRM, previous)
        if _DEADLINES:  # re-arm the enclosing block's alarm (immediately if its deadline has passed)
            signal.setitimer(signal.ITIMER_REAL, max(_DEADLINES[-1] - time.monotonic(), 1e-3), 0.05)
