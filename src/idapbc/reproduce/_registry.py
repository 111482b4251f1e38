"""The registry of the thesis's Chapter 7 studies (and Fig. 3.2), read from ``studies.toml``.

A study whose law is not plain IDA-PBC runs with ``--set controller.law=<law>`` as soon
as the scenario loader accepts that law; until then it is listed as not reproduced,
with the reason.  So a new law only needs its registry entry.
"""

from __future__ import annotations

import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from typing import Any

from idapbc import errata
from idapbc.errors import ScenarioError

__all__ = ["Check", "Overlay", "Study", "law_available", "load_studies", "select_studies"]

PLAIN_LAW = "ida-pbc"
_OPS = ("<=", ">=", "<", ">", "between")
_KINDS = ("simulation", "workspace", "schematic")
_OVERLAY_KINDS = ("printed", "compared")
SOURCES = ("thesis", "REFERENCE.md", "physics")  # where an expected value may come from


@dataclass(frozen=True)
class Check:
    """One row of the "thesis states / measured / verdict" table (see ``studies.toml``)."""

    text: str
    metric: str
    op: str
    value: Any = None
    ref: str | None = None
    why: str = ""
    erratum: str | None = None
    source: str = ""   # where the expected value comes from: "thesis ...", "REFERENCE.md ..." or "physics ..."


@dataclass(frozen=True)
class Overlay:
    """A run drawn in the same axes as the study's (see ``studies.toml``): its printed form or a compared run."""

    label: str
    kind: str                       # "printed": the law as printed (``set`` on the study's overrides); "compared"
    set: tuple[str, ...] = ()       # printed: overrides on top of the study's
    figure: str = ""                # compared: the study whose run is drawn
    erratum: str | None = None      # the erratum that explains the difference
    note: str = ""
    cannot_run: str = ""            # printed: why the printed form cannot run (then it is not run)


@dataclass(frozen=True)
class Study:
    """A thesis figure and how to reproduce it (see the header of ``studies.toml``)."""

    figure: str
    section: str
    caption: str
    claim: str
    kind: str = "simulation"
    law: str = PLAIN_LAW
    law_ref: str = ""
    missing: str = ""
    scenario: str = ""
    set: tuple[str, ...] = ()
    not_given: tuple[str, ...] = ()
    panels: tuple[str, ...] = ("q", "u")
    errata: tuple[str, ...] = ()
    notes: str = ""
    modified: str = ""   # the law or design differs from the printed one (corrected, substituted): said in the verdict
    show_bounds: tuple[tuple[float, ...], ...] = ()   # (lower, upper) drawn on the input plot (limits of the thesis)
    checks: tuple[Check, ...] = field(default_factory=tuple)
    overlay: tuple[Overlay, ...] = ()

    @property
    def anchor(self) -> str:
        """The HTML id of the study's section, ``fig-7-9``."""
        return "fig-" + self.figure.replace(".", "-")

    def overrides(self) -> list[str]:
        """The ``--set`` overrides of the run (the law's included)."""
        extra = [] if self.law == PLAIN_LAW else [f"controller.law={self.law}"]
        return [*self.set, *extra]


def _study(raw: dict[str, Any], where: str) -> Study:
    problems: list[str] = []
    known = set(Study.__dataclass_fields__) - {"checks"} | {"check"}
    overlays = []
    for j, o in enumerate(raw.get("overlay", [])):
        w = f"{where} overlay {j + 1}"
        bad = sorted(set(o) - set(Overlay.__dataclass_fields__))
        if bad:
            problems.append(f"{w}: unknown key(s) {bad}")
        if o.get("kind") not in _OVERLAY_KINDS:
            problems.append(f"{w}: kind {o.get('kind')!r} is not one of {list(_OVERLAY_KINDS)}")
        if not o.get("label"):
            problems.append(f"{w}: needs label = \"...\"")
        if o.get("kind") == "printed" and not (o.get("set") or o.get("cannot_run")):
            problems.append(f"{w}: a printed form needs set = [...] (its overrides) or cannot_run = \"why\"")
        if o.get("kind") == "compared" and not o.get("figure"):
            problems.append(f"{w}: a compared run needs figure = \"7.N\" (the study whose run is drawn)")
        if o.get("erratum"):
            try:
                errata.get(o["erratum"])
            except KeyError as exc:
                problems.append(f"{w}: {exc.args[0]}")
        if not bad:
            overlays.append(Overlay(**{k: (tuple(v) if isinstance(v, list) else v) for k, v in o.items()}))
    unknown = sorted(set(raw) - known)
    if unknown:
        problems.append(f"{where}: unknown key(s) {unknown}")
    for key in ("figure", "section", "caption", "claim"):
        if not isinstance(raw.get(key), str) or not raw.get(key):
            problems.append(f"{where}: needs {key} = \"...\"")
    kind = raw.get("kind", "simulation")
    if kind not in _KINDS:
        problems.append(f"{where}: kind {kind!r} is not one of {list(_KINDS)}")
    if not raw.get("missing") and not raw.get("scenario"):
        problems.append(f"{where}: needs scenario = \"<built-in scenario>\" (or missing = \"...\" saying what is not built)")
    checks = []
    for j, c in enumerate(raw.get("check", [])):
        w = f"{where} check {j + 1}"
        bad = sorted(set(c) - set(Check.__dataclass_fields__))
        if bad:
            problems.append(f"{w}: unknown key(s) {bad}")
        if c.get("op") not in _OPS:
            problems.append(f"{w}: op {c.get('op')!r} is not one of {list(_OPS)}")
        if ("value" in c) == ("ref" in c):
            problems.append(f"{w}: give exactly one of value or ref")
        if c.get("op") == "between" and not (isinstance(c.get("value"), list) and len(c["value"]) == 2):
            problems.append(f"{w}: op 'between' needs value = [low, high]")
        if "value" in c and not str(c.get("source", "")).startswith(SOURCES):
            problems.append(f"{w}: value {c.get('value')!r} needs source = \"thesis ...\", \"REFERENCE.md ...\" or "
                            f"\"physics ...\" (an expectation never comes from the run it checks)")
        if c.get("erratum"):
            try:
                errata.get(c["erratum"])
            except KeyError as exc:
                problems.append(f"{w}: {exc.args[0]}")
        if not problems:
            checks.append(Check(**c))
    for e in raw.get("errata", []):
        try:
            errata.get(e)
        except KeyError as exc:
            problems.append(f"{where}: {exc.args[0]}")
    if problems:
        raise ScenarioError(problems, header="the study registry (idapbc/reproduce/studies.toml) is invalid")
    body = {k: (tuple(v) if isinstance(v, list) else v) for k, v in raw.items() if k not in ("check", "overlay")}
    if "show_bounds" in body:
        body["show_bounds"] = tuple(tuple(float(x) for x in row) for row in body["show_bounds"])
    return Study(**body, checks=tuple(checks), overlay=tuple(overlays))


@lru_cache(maxsize=1)
def load_studies() -> tuple[Study, ...]:
    """Every study of the registry, in thesis order (Fig. 3.2, then 7.1 ... 7.30)."""
    text = (resources.files("idapbc.reproduce") / "studies.toml").read_text()
    raw = tomllib.loads(text)
    studies = tuple(_study(s, f"study {s.get('figure', i + 1)}") for i, s in enumerate(raw.get("study", [])))
    figs = [s.figure for s in studies]
    dup = sorted({f for f in figs if figs.count(f) > 1})
    if dup:
        raise ScenarioError(f"the study registry lists figure(s) {dup} twice")
    bad = [f"study {s.figure} overlay {o.label!r}: figure {o.figure!r} is not in the registry"
           for s in studies for o in s.overlay if o.figure and o.figure not in figs]
    if bad:
        raise ScenarioError(bad, header="the study registry (idapbc/reproduce/studies.toml) is invalid")
    return studies


def select_studies(only: Sequence[str] | None = None) -> list[Study]:
    """The studies of ``only`` (figure numbers such as ``"7.2"``; all when None), in registry order."""
    studies = list(load_studies())
    if not only:
        return studies
    known = {s.figure for s in studies}
    wanted = [f.strip().removeprefix("Fig.").strip() for f in only if f.strip()]
    unknown = [f for f in wanted if f not in known]
    if unknown:
        raise ScenarioError(f"--only {unknown}: not in the registry; figures are {[s.figure for s in studies]}")
    return [s for s in studies if s.figure in wanted]


def law_available(law: str) -> tuple[bool, str]:
    """Whether the scenario loader accepts ``[controller] law = law`` (plain IDA-PBC always), and why not."""
    if law == PLAIN_LAW:
        return True, ""
    from idapbc.scenarios import validate_config  # reproduce sits above scenarios (docs/layers.md)

    try:
        validate_config({"controller": {"law": law}}, "reproduce")
    except ScenarioError as exc:
        first = exc.problems[0].removeprefix("reproduce: ").split(";")[0]
        return False, first
    return True, ""
