"""A controller is a value: a law (a :class:`~idapbc.numeric.ControllerProgram`) with its bounds.

Every law is evaluated through the code generated from its program (the same
source as the native loop's): :meth:`Controller.evaluate` gives the applied
input (saturated (5.48), tensions distributed for m > n) and ``z'``.
:class:`IDAPBCController` builds the program of a compiled design and a law of
:mod:`idapbc.control._laws` (``"ida-pbc"`` by default).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from idapbc._cache import Memo
from idapbc.control._bounds import InputBounds
from idapbc.control._law_spec import LawBasis, make_program
from idapbc.numeric import (
    CompiledDesign,
    CompiledModel,
    ControllerProgram,
    StateLayout,
    compile_model,
    controller_vector,
    load_program_module,
    py_distribute,
    work_vector,
)

__all__ = ["Controller", "IDAPBCController"]


@dataclass(frozen=True, eq=False)
class Controller:
    """A law with its own state and its input bounds.

    Examples
    --------
    >>> from idapbc.model import get_model
    >>> from idapbc.design import potential_shaping
    >>> from idapbc.numeric import compile_design
    >>> d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    >>> ctrl = IDAPBCController(compile_design(d))
    >>> ctrl(0.0, np.array([4.0, -2.0, 0.0]), np.zeros(3)).round(3).tolist()
    [19.773, 19.773]
    """

    program: ControllerProgram
    bounds: InputBounds | None = None
    margin: float = 1.0  # redundant robots (m > n): reference tension above a one-sided bound (control/_redundant.py)
    compiled: CompiledDesign | None = None  # the compiled design the law was built from, if any
    # built at first use: ("work", saturate) -> (module, work vector); "model" -> the compiled model (compiled_model)
    _derived: Memo = field(default_factory=Memo, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        m = self.program.model
        if self.bounds is None:
            object.__setattr__(self, "bounds", InputBounds.create(m.m, input_kind=m.input_kind, names=m.input_names))

    def __repr__(self) -> str:  # one line: the law, its model and target (not the program's expressions)
        from idapbc._display import short_numbers

        m, b = self.program.model, self.bounds
        nz = f", z={list(self.program.z_names)}" if self.program.nz else ""
        bounds = f", bounds=[{b.lower.min():g}, {b.upper.max():g}]" if b is not None and b.active else ""
        return (f"{type(self).__name__}(law={self.law!r}, model={m.name!r}, n={m.n}, m={m.m}, "
                f"target={short_numbers(self.target)}{nz}{bounds})")

    @property
    def law(self) -> str:
        return self.program.law

    @property
    def model(self) -> Any:
        return self.program.model

    @property
    def target(self) -> np.ndarray:
        return self.program.target

    @property
    def layout(self) -> StateLayout:
        return StateLayout(tuple(self.program.model.coordinate_names), self.program.z_names)

    @cached_property
    def _generated(self) -> tuple[Any, np.ndarray]:
        module, _, values = load_program_module(self.program)
        return module, controller_vector(self.program, values)

    def _work(self, saturate: bool = True) -> tuple[Any, np.ndarray]:
        """The generated module and a fresh work vector (the law writes its outputs into it)."""
        def build() -> tuple[Any, np.ndarray]:
            module, thc = self._generated
            assert self.bounds is not None
            return module, work_vector(module, self.program, thc, self.program.model.param_values(),
                                       np.asarray(self.bounds.lower), np.asarray(self.bounds.upper),
                                       saturate and self.bounds.active, self.margin)

        module, w = self._derived.get_or_compute(("work", bool(saturate)), build)
        return module, w.copy()

    def compiled_model(self) -> CompiledModel:
        """The law's model, compiled (built once): the compiled design's when the law was built from one of this
        model, else compiled here (a measurement ``p^ = M_controller(q) q'`` needs the controller's M)."""
        cd = self.compiled
        if cd is not None and cd.model.model is self.program.model:
            return cd.model
        return self._derived.get_or_compute("model", lambda: compile_model(self.program.model))

    def _state(self, q: Any, p: Any, z: Any) -> np.ndarray:
        n, nz = self.program.model.n, self.program.nz
        zz = self.program.z0 if z is None else np.asarray(z, dtype=float).reshape(-1)
        q, p = np.asarray(q, dtype=float).reshape(-1), np.asarray(p, dtype=float).reshape(-1)
        if q.shape != (n,) or p.shape != (n,) or zz.shape != (nz,):
            raise ValueError(f"the law {self.law!r} takes q, p of {n} entries and z of {nz} "
                             f"({list(self.program.z_names)}); got {q.size}, {p.size}, {zz.size}")
        return np.concatenate([q, p, zz])

    def evaluate(self, t: float, q: Any, p: Any, z: Any = None, *, saturate: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """``(u, z')``: the applied input (saturated, tensions distributed) and the controller state's rate."""
        module, w = self._work(saturate)
        x = self._state(q, p, z)
        dx = np.zeros(x.size)
        module._law(float(t), x, w, dx, py_distribute)
        off, m, n = module.LAYOUT, self.program.model.m, self.program.model.n
        return w[off["u"]:off["u"] + m].copy(), dx[2 * n:].copy()

    def unsaturated(self, q: Any, p: Any, z: Any = None, t: float = 0.0) -> np.ndarray:
        """The law before saturation (for m > n: the distributed tensions)."""
        return self.evaluate(t, q, p, z, saturate=False)[0]

    def __call__(self, t: float, q: Any, p: Any, z: Any = None) -> np.ndarray:
        return self.evaluate(t, q, p, z)[0]

    def storage(self, q: Any, p: Any, z: Any = None, plant: Any = None) -> float:
        """The law's storage function (Hd (2.10) for IDA-PBC, Hd_new (6.5) for the observer) at the plant's state.

        ``plant``: the plant's parameter values (the model's order, ``model.param_values(...)``), which storage
        functions of the analysis read (the adaptive laws' (6.17), (6.25)); default the controller's own."""
        module, w = self._work()
        if plant is not None:
            thp = np.asarray(plant, dtype=float).reshape(-1)
            off = module.LAYOUT
            w[off["thp"]:off["thp"] + thp.size] = thp
        return float(module._observe(self._state(q, p, z), w, py_distribute))

    def Hd(self, q: Any, p: Any, z: Any = None) -> float:
        return self.storage(q, p, z)

    def monitors(self, t: float, q: Any, p: Any, z: Any = None) -> dict[str, float]:
        """The law's named monitor signals at one point."""
        module, w = self._work()
        out = np.zeros(max(1, module.NMON))
        module._monitors(float(t), self._state(q, p, z), w, out, py_distribute)
        return {name: float(out[k]) for k, name in enumerate(self.program.monitors)}

    def switch_margins(self, t: float, x: np.ndarray) -> np.ndarray:
        """Margins of the law's mode switches at the closed-loop state ``x = (q, p, z)`` (a switch fires when its
        margin goes from >= 0 to < 0)."""
        module, w = self._work()
        out = np.zeros(max(1, module.NSW))
        module._switch(float(t), np.ascontiguousarray(x, dtype=float), w, out)
        return out[:module.NSW]

    def jump(self, t: float, x: np.ndarray, fired: np.ndarray) -> np.ndarray:
        """The state after the switches ``fired`` (flags, one per switch): z set by the law, q and p unchanged."""
        module, w = self._work()
        y = np.array(x, dtype=float)
        flags = np.zeros(max(1, module.NSW))
        flags[:module.NSW] = np.asarray(fired, dtype=float)
        module._jump(float(t), y, w, flags)
        return y

    def monitor_table(self, t: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Monitor signals (rows of ``x = (q, p, z)`` at times ``t``), shape (len(t), number of monitors)."""
        module, w = self._work()
        k = module.NMON
        out = np.zeros((len(t), k))
        row = np.zeros(max(1, k))
        for i in range(len(t)):
            module._monitors(float(t[i]), np.ascontiguousarray(x[i], dtype=float), w, row, py_distribute)
            out[i] = row[:k]
        return out


class IDAPBCController(Controller):
    """The controller of a compiled design: IDA-PBC (2.15) by default, or another law built on the design.

    ``IDAPBCController(compiled, bounds=None, margin=1.0, law="ida-pbc", params=None)``; ``params`` are the law's
    (e.g. ``{"A": 10.0}`` for ``law="observer"``; ``Kv`` defaults to the design's).  A law that needs no design
    (``idapbc.control.LAWS[law].needs_design`` false) may be built on a :class:`~idapbc.control.LawBasis` (a model
    and a target) instead; its controller then has no ``compiled`` design.
    """

    def __init__(self, compiled: CompiledDesign | LawBasis, bounds: InputBounds | None = None, margin: float = 1.0, *,
                 law: str = "ida-pbc", params: Mapping[str, Any] | None = None) -> None:
        super().__init__(make_program(law, compiled, params), bounds, margin,
                         compiled if isinstance(compiled, CompiledDesign) else None)
