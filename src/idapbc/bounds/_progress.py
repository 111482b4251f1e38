"""Progress over the branch and bound of :func:`~idapbc.bounds.guaranteed_inputs`: boxes done and the current gap.

On a terminal a tqdm bar over the work done (box evaluations), its postfix the search under way and its gap;
elsewhere (a file, a pipe, a CI log) one plain line per finished search, never a carriage return (as
``sim/_warmup.py`` does for the kernel's compile).  Progress never changes a result: the budgets count work.
"""

from __future__ import annotations

import sys
from typing import Any, TextIO

__all__ = ["BoundsProgress"]


class BoundsProgress:
    """A :data:`idapbc.expr.Progress` callback that prints (``out``: default stderr, so ``--json`` stdout stays JSON)."""

    def __init__(self, out: TextIO | None = None, desc: str = "idapbc bounds", total: int | None = None) -> None:
        self.out = out if out is not None else sys.stderr
        self.tty = bool(getattr(self.out, "isatty", lambda: False)())
        self.desc, self.total = desc, total
        self.base = 0  # work of the searches already finished
        self.searches = 0
        self.bar: Any = None
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=total, file=self.out, desc=desc, unit="box", mininterval=0.2, leave=False,
                            bar_format="{desc} {n_fmt} boxes [{elapsed}]{postfix}")

    def __call__(self, info: dict[str, Any]) -> None:
        done = self.base + int(info["evaluations"])
        gap = abs(float(info["bound"]) - float(info["estimate"]))
        if self.bar is not None:
            self.bar.n = done
            self.bar.set_postfix_str(f"{info['sense']} {info['label']}: gap {gap:.3g}, {info['boxes']} boxes open", refresh=False)
            self.bar.refresh()
        if info["done"]:
            self.base = done
            self.searches += 1
            if self.bar is None:
                print(f"{self.desc}: {info['sense']} {info['label']}: bound {float(info['bound']):.6g}, attained "
                      f"{float(info['estimate']):.6g} (gap {gap:.3g}), {int(info['evaluations'])} box evaluations "
                      f"({done} in all)", file=self.out, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None
