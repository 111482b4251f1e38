"""One certificate condition (:class:`Check`), shared by the certificate and the checks that produce it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["STATUSES", "Check"]

STATUSES = ("proved", "region-certified", "failed", "unproved")


@dataclass(frozen=True)
class Check:
    """One certificate condition: ``ok``, the worst ``residual``, how it was established and its ``status``.

    ``status`` is ``"proved"`` (then ``ok``), ``"region-certified"`` (then ``ok``: the condition holds up to an
    enclosed residual bound, ``residual``, over a stated region, named in ``method``; a design with numeric
    quadratures), ``"failed"`` or ``"unproved"`` (no proof within the work budget or the time guard, and no
    counterexample found; ``ok`` is false).  Left empty, it follows ``ok``.
    """

    name: str
    ok: bool
    residual: float
    method: str
    detail: str = ""
    status: str = ""

    def __post_init__(self) -> None:
        if not self.status:
            object.__setattr__(self, "status", "proved" if self.ok else "failed")
        if self.status not in STATUSES:
            raise ValueError(f"Check.status must be one of {STATUSES}, got {self.status!r}")
        if self.ok != (self.status in ("proved", "region-certified")):
            raise ValueError(f"Check {self.name!r}: ok = {self.ok} contradicts status {self.status!r}")

    def to_dict(self) -> dict[str, Any]:
        res = self.residual if np.isfinite(self.residual) else None
        return {"ok": bool(self.ok), "status": self.status, "residual": res, "method": self.method, "detail": self.detail}
