"""The vector fields the one driver (:mod:`._driver`) and the one RK45 step attempt (:func:`._dopri5.attempt45`)
integrate: what a field does at the points where the loop's ordinary right-hand side and a sign law's Filippov field
differ, as functions of the field value ``fld`` specialised when the caller is compiled.

A field is a namedtuple with at least ``rhs`` and ``dist`` (the loop's right-hand side and tension distribution,
used as they are for the initial step, the held input and the samples' outputs).  Its kind implements every hook
below with :func:`implements`; the driver calls the hook and numba compiles the implementation of the field it is
typed with into it (no dispatch at run time).  The kinds: :class:`~._scalar.Plain` (the law's own field, mode
switches and jumps of the controller) and :class:`~._filippov.FilippovField` (exact signs, sliding modes).
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

from numba import types as nt
from numba.extending import overload

__all__ = [
    "accepted",
    "crossing",
    "event_law",
    "field",
    "implements",
    "jump",
    "margins",
    "metrics_at",
    "metrics_point",
    "prepare",
    "prepare_row",
    "stage",
    "start",
]


def implements(stub: Callable[..., Any], kind: type) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Register ``impl`` as ``stub`` for fields of namedtuple class ``kind`` (inlined into the caller's code)."""

    def register(impl: Callable[..., Any]) -> Callable[..., Any]:
        def typer(*args: Any) -> Callable[..., Any] | None:
            fld = args[0]
            if isinstance(fld, nt.BaseNamedTuple) and fld.instance_class is kind:
                return impl
            return None

        typer.__signature__ = inspect.signature(impl)  # type: ignore[attr-defined]  # numba compares the two
        overload(stub, inline="always")(typer)
        stub.impls.append((kind, impl))  # type: ignore[attr-defined]  # read by the warm-up's call graph
        return impl

    return register


def _hook(fn: Callable[..., Any]) -> Callable[..., Any]:
    fn.impls = []  # type: ignore[attr-defined]
    return fn


@_hook
def stage(fld, t, x, w, K, s):  # noqa: ANN001, ANN201
    """``K[s]`` = the field at ``(t, x)`` (a stage of a step attempt; the law there left in ``w``)."""
    raise NotImplementedError


@_hook
def field(fld, t, x, w, out):  # noqa: ANN001, ANN201
    """The field at ``(t, x)`` into ``out`` (the law there left in ``w``)."""
    raise NotImplementedError


@_hook
def start(fld, t, y, w):  # noqa: ANN001, ANN201
    """The modes at the initial state ``y`` (``y`` made a state of them, in place)."""
    raise NotImplementedError


@_hook
def margins(fld, t, x, w, out):  # noqa: ANN001, ANN201
    """The margins of the mode switches at ``(t, x)`` into ``out`` (>= 0 while each mode holds)."""
    raise NotImplementedError


@_hook
def event_law(fld, held, t, x, w, scratch):  # noqa: ANN001, ANN201
    """The applied input at an interpolated point into ``w``, for the terminal events' margins."""
    raise NotImplementedError


@_hook
def accepted(fld):  # noqa: ANN001, ANN201
    """A step was accepted (before its events and mode switches are looked at)."""
    raise NotImplementedError


@_hook
def crossing(fld, method, t, y, K, F, h, w, ytmp, nsw, sw_old, sw_new, sw_mid, sw_flags, b_s, t_stop, t_new, y_new):  # noqa: ANN001, ANN201, PLR0913
    """A mode switch located at fraction ``b_s`` of the step: whether it cuts the step there (before ``t_stop``);
    ``sw_flags`` then holds the switches that fire.  A crossing that does not cut the step may change ``y_new``,
    ``K``'s last stage and ``sw_new`` (the step stands with the new mode)."""
    raise NotImplementedError


@_hook
def prepare(fld, t, x, w):  # noqa: ANN001, ANN201
    """A point of the step's interpolant made a state of the field (stored at a sample or a stop)."""
    raise NotImplementedError


@_hook
def prepare_row(fld, t, Y, k, w):  # noqa: ANN001, ANN201
    """:func:`prepare` of row ``k`` of ``Y``."""
    raise NotImplementedError


@_hook
def metrics_at(fld, held, t, x, w, scratch, observe, nm, macc, target, band):  # noqa: ANN001, ANN201, PLR0913
    """The metrics at a state where the field was just evaluated (the start, an accepted step's end)."""
    raise NotImplementedError


@_hook
def metrics_point(fld, t, x, w, scratch, observe, nm, macc, target, band):  # noqa: ANN001, ANN201, PLR0913
    """The metrics at a prepared point of the interpolant (a terminal event's stop point)."""
    raise NotImplementedError


@_hook
def jump(fld, stream, t, x, y, w, flags, scratch, observe, nm, macc, target, band):  # noqa: ANN001, ANN201, PLR0913
    """The mode change at ``(t, x)`` (the switches ``flags`` fired): ``y`` gets the state after it; with ``stream``
    the metrics of the change (before it, or after it, as the kind defines)."""
    raise NotImplementedError
