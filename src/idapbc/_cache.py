"""One explicit cache type for values derived from frozen objects.

A frozen value (a compiled loop, a controller, a model's equilibrium tools) often derives something costly from its
fields the first time it is needed: function values for the kernel, a work vector, a lambdified gradient.  Such a
value is held in a :class:`Memo` declared as a field of its owner::

    _fns: Memo = field(default_factory=Memo, init=False, repr=False, compare=False)

so the cache is visible in the class, is not an argument, takes no part in equality or ``repr``, and starts empty
in a copy made by :func:`dataclasses.replace`.  What a key means is documented where the field is declared; a memo
whose keys come from callers' arguments is given a ``maxsize``.

A class whose parts are each built once (a scenario's model, design, certificate) declares them as
:func:`functools.cached_property` and derives from :class:`Pieces`, which says whether one has been built.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable, Iterator
from functools import cached_property
from typing import Any, Generic, TypeVar

__all__ = ["Memo", "Pieces"]

V = TypeVar("V")
_MISSING: Any = object()
_LOCK = threading.Lock()  # guards the bookkeeping of every memo (never held while a value is computed)


class Memo(Generic[V]):
    """Values computed once per key and kept.

    Parameters
    ----------
    maxsize : int, optional
        The most entries kept; when a new key would exceed it, the oldest entry is dropped (first in, first
        out).  None (the default): unbounded, for keys from a small fixed set (a flag, a piece's name).

    A value is computed outside any lock: two threads asking for the same missing key may both compute it, and
    both get the one kept first.

    Examples
    --------
    >>> memo = Memo(maxsize=2)
    >>> memo.get_or_compute("a", lambda: 1), memo.get_or_compute("a", lambda: 2)
    (1, 1)
    >>> memo.has("a"), memo.has("b"), len(memo)
    (True, False, 1)
    >>> _ = memo.get_or_compute("b", lambda: 2), memo.get_or_compute("c", lambda: 3)
    >>> sorted(memo)
    ['b', 'c']
    """

    __slots__ = ("_values", "maxsize")

    def __init__(self, maxsize: int | None = None) -> None:
        if maxsize is not None and maxsize < 1:
            raise ValueError(f"Memo maxsize must be a positive number of entries or None (unbounded), got {maxsize}")
        self.maxsize = maxsize
        self._values: dict[Hashable, V] = {}

    def get_or_compute(self, key: Hashable, compute: Callable[[], V]) -> V:
        """The value kept for ``key``, or ``compute()`` kept for it now."""
        value = self._values.get(key, _MISSING)
        if value is not _MISSING:
            return value
        value = compute()
        with _LOCK:
            kept = self._values.get(key, _MISSING)
            if kept is not _MISSING:  # another thread kept one meanwhile: every caller gets the same value
                return kept
            if self.maxsize is not None and len(self._values) >= self.maxsize:
                del self._values[next(iter(self._values))]
            self._values[key] = value
        return value

    def get(self, key: Hashable, default: Any = None) -> V | Any:
        """The value kept for ``key``, or ``default``; computes nothing."""
        return self._values.get(key, default)

    def has(self, key: Hashable) -> bool:
        """Whether a value is kept for ``key``."""
        return key in self._values

    def clear(self) -> None:
        """Drop every kept value."""
        with _LOCK:
            self._values.clear()

    def __len__(self) -> int:
        return len(self._values)

    def __iter__(self) -> Iterator[Hashable]:
        return iter(self._values)

    def __repr__(self) -> str:
        size = "unbounded" if self.maxsize is None else f"maxsize={self.maxsize}"
        return f"Memo({len(self._values)} entries, {size})"


class Pieces:
    """A frozen class whose costly parts are :func:`functools.cached_property` pieces, each built at its first
    read (a scenario's model, design, certificate, ...): :meth:`built` says whether one has been, without building
    it; :meth:`preset` supplies one built elsewhere."""

    __slots__ = ()

    @classmethod
    def _piece(cls, name: str) -> None:
        if not isinstance(getattr(cls, name, None), cached_property):
            names = sorted(k for k in dir(cls) if isinstance(getattr(cls, k, None), cached_property))
            raise ValueError(f"{cls.__name__} has no piece {name!r}; its pieces are {names}")

    def built(self, piece: str) -> Any:
        """The piece named ``piece`` if it has been built, else None (nothing is built)."""
        type(self)._piece(piece)
        return vars(self).get(piece)

    def preset(self, **pieces: Any) -> None:
        """Take pieces built elsewhere for this object's configuration (e.g. a design already solved for it), so
        reading them builds nothing.  A piece already built is not replaced: that raises ValueError."""
        for name in pieces:
            type(self)._piece(name)
            if name in vars(self):
                raise ValueError(f"{type(self).__name__}.{name} is already built; preset supplies pieces not built yet")
        vars(self).update(pieces)  # where cached_property keeps what it built
