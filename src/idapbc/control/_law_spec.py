"""A law declares itself in one place, next to its builder: :func:`law`.

::

    @law("ida-pbc", Param("Kv", "matrix", "m x m", DESIGN_KV, "positive semi-definite", "damping injection"),
         summary="IDA-PBC (2.15) with damping injection")
    def _ida(basis, params): ...                       # -> ControllerProgram (without its storage)

The declaration holds the law's parameters (name, value kind, shape, default, range), whether it needs a
design (a law with ``needs_design=False`` is built on a :class:`LawBasis`, a model and a target, and a scenario
does not need a certified ``[design]`` for it) and its storage function (recorded as the trajectory's ``Hd``;
``None``: the design's Hd (2.10)).  Everything else is derived from :data:`LAWS`: the list of law names, the
scenario schema's ``[controller]`` keys and their value kinds (``idapbc.scenarios``), the check that a run
gives its law only the parameters it declares, and that check's message.

A parameter's ``kind`` is the scenario value kind its ``[controller]`` key is read as: ``"matrix"`` (a number,
a list of diagonal entries or a matrix), ``"vector"``, ``"vector_or_number"``, ``"number"``, ``"positive"``,
``"names"``, ``"params"`` (a table name = number) or ``"str"``.  Two laws that share a parameter name share its
kind (the ``[controller]`` table is one table).  ``shape`` and ``range`` are what the builder checks (in the
symbols of the model: ``n`` coordinates, ``m`` inputs); they are stated in the law's messages.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from idapbc.errors import DesignError
from idapbc.numeric import CompiledDesign, ControllerProgram

__all__ = ["DESIGN_KV", "KINDS", "LAWS", "REQUIRED", "LawBasis", "LawSpec", "Param", "law", "law_names", "law_spec",
           "make_program"]

KINDS = ("matrix", "vector", "vector_or_number", "number", "positive", "names", "params", "str")
REQUIRED = "required"  # the default of a parameter the law needs
DESIGN_KV = "the design's Kv"  # the default of a damping gain Kv


@dataclass(frozen=True)
class Param:
    """One parameter of a law: ``[controller] name = value`` in a scenario, ``params={name: value}`` in Python.

    ``default`` is a value, :data:`REQUIRED`, or a phrase saying where the value comes from (e.g.
    :data:`DESIGN_KV`, ``"the first m coordinates"``)."""

    name: str
    kind: str
    shape: str = ""
    default: Any = REQUIRED
    range: str = ""
    doc: str = ""

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"Param {self.name!r}: kind {self.kind!r} is not one of {KINDS}")

    @property
    def required(self) -> bool:
        return isinstance(self.default, str) and self.default == REQUIRED

    def describe(self) -> str:
        """``name (shape, range, default ...)`` for messages."""
        bits = [b for b in (self.shape, self.range) if b]
        bits.append("required" if self.required else f"default {self.default}")
        return f"{self.name} ({', '.join(bits)})"


@dataclass(frozen=True)
class LawBasis:
    """What a law that needs no design is built on: the controller's model and the target q*."""

    model: Any
    target: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "target", np.asarray(self.target, dtype=float).reshape(-1))
        if self.target.shape != (self.model.n,):
            raise DesignError(f"the target has {self.target.size} entries, model {self.model.name!r} has "
                              f"{self.model.n} coordinates {list(self.model.coordinate_names)}")


@dataclass(frozen=True)
class LawSpec:
    """A law's declaration (see the module docstring); :meth:`make` builds its program."""

    name: str
    build: Callable[[Any, Mapping[str, Any]], ControllerProgram]
    params: tuple[Param, ...] = ()
    needs_design: bool = True
    storage: Callable[[Any], Any] | None = None
    summary: str = ""
    rejected: Mapping[str, str] = field(default_factory=dict)  # names that are not parameters, with the reason

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)

    def takes(self) -> str:
        """The parameters as one phrase: ``"Kv (m x m, default the design's Kv), A (n x n, ..., required)"``."""
        return ", ".join(p.describe() for p in self.params) if self.params else "no parameters"

    def check(self, params: Mapping[str, Any]) -> None:
        """Reject names the law does not declare, in one line naming its parameters."""
        for name, why in self.rejected.items():
            if name in params:
                raise DesignError(f"law {self.name!r}: {name} is not a law parameter: {why}")
        unknown = sorted(set(params) - set(self.param_names))
        if unknown:
            raise DesignError(f"law {self.name!r} has no parameter(s) {unknown}; it takes {self.takes()}")

    def make(self, basis: Any, params: Mapping[str, Any] | None = None) -> ControllerProgram:
        """The law's program on ``basis`` (a :class:`~idapbc.numeric.CompiledDesign`, or for a law that needs no
        design a :class:`LawBasis`) with ``params`` (checked against the declaration)."""
        params = dict(params or {})
        self.check(params)
        if isinstance(basis, CompiledDesign):
            if not self.needs_design:
                basis = LawBasis(basis.design.model, basis.target)
        elif self.needs_design:
            raise DesignError(f"law {self.name!r} is built on an IDA-PBC design (Md, Vd, Kv): give a compiled design, "
                              f"got {type(basis).__name__}")
        program = self.build(basis, params)
        if program.law != self.name:
            raise DesignError(f"the builder of law {self.name!r} returned a program of law {program.law!r}")
        return replace(program, storage=self.storage) if self.storage is not None else program


LAWS: dict[str, LawSpec] = {}


def law(name: str, *params: Param, needs_design: bool = True, storage: Callable[[Any], Any] | None = None,
        summary: str = "", rejected: Mapping[str, str] | None = None) -> Callable[[Callable[..., ControllerProgram]],
                                                                               Callable[..., ControllerProgram]]:
    """Declare the law ``name`` and register its builder ``build(basis, params) -> ControllerProgram`` in :data:`LAWS`
    (a decorator; the builder is returned unchanged).  A parameter name shared with another law must have the
    same kind."""
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"law {name!r} declares a parameter twice: {names}")
    for other in LAWS.values():
        if other.name == name:
            continue
        for p in other.params:
            for q in params:
                if p.name == q.name and p.kind != q.kind:
                    raise ValueError(f"law {name!r} declares {q.name} as {q.kind!r}; law {other.name!r} as {p.kind!r}: "
                                     "a [controller] key has one kind")

    def register(build: Callable[..., ControllerProgram]) -> Callable[..., ControllerProgram]:
        LAWS[name] = LawSpec(name, build, tuple(params), needs_design, storage, summary, dict(rejected or {}))
        return build

    return register


def law_names() -> tuple[str, ...]:
    """The declared laws' names, in declaration order (``controller.law``'s choices)."""
    return tuple(LAWS)


def law_spec(name: str) -> LawSpec:
    """The declaration of the law ``name`` (a one-line error naming the laws otherwise)."""
    if name not in LAWS:
        raise DesignError(f"unknown controller law {name!r}; the laws are {list(LAWS)}")
    return LAWS[name]


def make_program(law: str, compiled: Any, params: Mapping[str, Any] | None = None) -> ControllerProgram:
    """The program of ``law`` for a compiled design (its model, target, Kv), or a :class:`LawBasis` for a law that
    needs no design, and the law's parameters."""
    return law_spec(law).make(compiled, params)
