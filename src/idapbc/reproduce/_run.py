"""Run the registry's studies: measure, compare with the thesis, give a verdict per study.

``idapbc.scenarios`` is imported where it is used: reproduce and scenarios share a tier of the layering
(tests/test_layers.py), and reproduce is the one that runs scenarios.

Verdicts:

* ``reproduced``: every check was measured and holds (a study with no evaluated check never is);
* ``differs``: a check fails; the reason (thesis vs measured, and why, with the erratum) is always given;
* ``inconclusive``: no check fails but one could not be measured (or decided, e.g. a censored settling time, a
  reference study not run), or the study has no evaluated check: the reason says which and why;
* ``not applicable``: a schematic (a drawing, no numeric claim);
* ``not reproduced``: the law or design is not built (the reason);
* ``failed``: the run raised, the study's design is not certified (a failed or unproved check: its certificate
  says which, and why), or an unmodified scenario missed an ``[expected]`` value that does not come from the thesis
  (a physics check of the run itself); the other studies still run, the exit status is 1.

A missed ``[expected]`` value whose source is the thesis is a differing check of the study, not a failure.
A study run with a modified or substituted law or design (``modified`` in the registry) says so in its reason.
"""

from __future__ import annotations

import json
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from idapbc import errata
from idapbc._io import atomic_write_bytes, json_safe
from idapbc.errors import CertificateError, IdapbcError, ModelError
from idapbc.reproduce._metrics import Measurement, measurement
from idapbc.reproduce._registry import PLAIN_LAW, Check, Study, law_available

__all__ = ["SUMMARY_VERDICTS", "VERDICTS", "StudyResult", "run_studies"]

VERDICTS = ("reproduced", "differs", "inconclusive", "not applicable", "not reproduced", "failed")
SUMMARY_VERDICTS = VERDICTS[:4]  # the four a study with a built law ends in; the summary always counts them


@dataclass
class StudyResult:
    """What one study measured and concluded."""

    study: Study
    verdict: str
    reason: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    checks: list[dict[str, Any]] = field(default_factory=list)
    images: dict[str, Path] = field(default_factory=dict)
    parameters: list[dict[str, Any]] = field(default_factory=list)
    certificate: str = ""
    expectations: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """The JSON form (``figure``, ``scenario``, ``verdict``, ``metrics``, ...)."""
        s = self.study
        return json_safe({"figure": s.figure, "section": s.section, "caption": s.caption, "scenario": s.scenario or None,
                          "set": list(s.overrides()), "law": s.law, "modified": s.modified or None, "verdict": self.verdict,
                          "reason": self.reason, "parameters": self.parameters,
                          "metrics": self.metrics, "checks": self.checks, "expectations": self.expectations,
                          "errata": [e.id for e in _errata_of(s)], "seconds": round(self.seconds, 3),
                          "files": {k: str(v) for k, v in self.images.items()}})


def _errata_of(study: Study) -> list[errata.Erratum]:
    ids = list(dict.fromkeys([*study.errata, *(c.erratum for c in study.checks if c.erratum)]))
    return [errata.get(i) for i in ids]


def _thesis_text(c: Check) -> str:
    if c.ref:
        return f"{c.metric} {c.op} that of Fig. {c.ref}"
    if c.op == "between":
        return f"{c.metric} in [{c.value[0]:g}, {c.value[1]:g}]"
    return f"{c.metric} {c.op} {c.value:g}"


def _compare(op: str, x: float, value: Any) -> bool:
    if op == "between":
        return bool(value[0] <= x <= value[1])
    return bool({"<=": x <= value, ">=": x >= value, "<": x < value, ">": x > value}[op])


def _compare_censored(op: str, at_least: float, value: Any) -> bool | None:
    """The check on a value known only to exceed ``at_least`` (strictly): True/False when that decides it, else None."""
    if op in ("<=", "<"):
        return False if at_least >= value else None
    if op in (">=", ">"):
        return True if at_least >= value else None
    return False if at_least >= value[1] else None  # between


def _evaluate(study: Study, values: Mapping[str, Measurement], done: Mapping[str, StudyResult]) -> list[dict[str, Any]]:
    rows = []
    for c in study.checks:
        mv = values.get(c.metric, Measurement(None, "not measured by this kind of study"))
        x = mv.value
        row: dict[str, Any] = {"text": c.text, "thesis": _thesis_text(c), "metric": c.metric, "measured": x,
                               "source": c.source or (f"Fig. {c.ref} as measured in this run" if c.ref else "")}
        if mv.at_least is not None:
            row["measured_at_least"] = mv.at_least
        target = c.value
        if c.ref:
            ref = done.get(c.ref)
            target = None if ref is None else ref.metrics.get(c.metric)
            row["reference"] = target
        if x is None and mv.at_least is None:
            row.update(ok=None, verdict="not measured", unmeasured=mv.why or "the metric is undefined on this run")
        elif target is None:
            why = (f"Fig. {c.ref} not run in this invocation" if c.ref and c.ref not in done
                   else f"Fig. {c.ref}'s {c.metric} was not measured")
            row.update(ok=None, verdict=f"not checked ({why})", unmeasured=why)
        elif x is None:  # censored: the value exceeds at_least
            ok = _compare_censored(c.op, float(mv.at_least), target)
            if ok is None:
                row.update(ok=None, verdict="undecided", unmeasured=f"{mv.why}: a value above {mv.at_least:.4g} does not "
                                                                     f"decide {_thesis_text(c)}")
            else:
                row.update(ok=ok, verdict=("holds" if ok else "differs") + f" ({mv.why})")
        else:
            ok = _compare(c.op, float(x), target)
            row.update(ok=ok, verdict="holds" if ok else "differs")
        if row["ok"] is False:
            row.update(why=c.why, erratum=c.erratum)
        rows.append(row)
    return rows


def _flatten(prefix: str, obj: Any, out: dict[str, Any]) -> None:
    if isinstance(obj, dict) and obj:
        for k, v in obj.items():
            _flatten(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif not isinstance(obj, dict):
        out[prefix] = obj


PARAMETER_SECTIONS = ("model", "design", "bounds", "plant", "controller", "disturbance", "simulation")


def _chosen(study: Study) -> list[str]:
    """The keys (prefixes) of ``not_given``: an entry names one key, or several separated by commas."""
    out = []
    for g in study.not_given:
        head = g.split(" (")[0]
        out.extend(k.strip() for k in head.split(",") if k.strip() and " " not in k.strip())
    return out


def _jsonish(value: Any) -> str:
    try:
        return json.dumps(json_safe(value))
    except (TypeError, ValueError):
        return str(value)


def _parameters(config: Mapping[str, Any], study: Study, controller: Any = None) -> list[dict[str, Any]]:
    """Every value the run used: the scenario's sections, and the law's parameters (the declared defaults of those the
    scenario leaves out, as the built program holds them); ``given`` False for keys of ``not_given``."""
    flat: dict[str, Any] = {}
    for sec in PARAMETER_SECTIONS:
        if sec in config:
            _flatten(sec, config[sec], flat)
    origin = {k: "scenario" for k in flat}
    law = config.get("controller", {}).get("law")
    if law and law != PLAIN_LAW:
        from idapbc.control import law_spec

        try:
            spec = law_spec(law)
        except IdapbcError:
            spec = None
        held = dict(getattr(getattr(controller, "program", None), "params", None) or {})
        for par in spec.params if spec is not None else ():
            key = f"controller.{par.name}"
            if key in flat:
                continue
            if par.name in held:
                flat[key], origin[key] = held[par.name], "the law's default"
            elif not par.required:
                flat[key], origin[key] = par.default, "the law's default"
    chosen = _chosen(study)
    rows = []
    for key, value in flat.items():
        if key.endswith((".rtol", ".atol", ".method", ".native_method", ".description")):
            continue
        given = not any(key == c or key.startswith(c + ".") or key.startswith(c + "[") for c in chosen)
        rows.append({"key": key, "value": _jsonish(value), "given": given, "origin": origin[key]})
    return rows


def _expectation_rows(config: Mapping[str, Any], expectations: Mapping[str, Any]) -> dict[str, Any]:
    """The scenario's ``[expected]`` results with each value's source (``[expected.source]``)."""
    sources = config.get("expected", {}).get("source", {})
    out = {}
    for key, e in expectations.items():
        row = dict(e)
        row["source"] = sources.get(key) or sources.get(key.split(".")[0], "")
        out[key] = row
    return out


class _Runs:
    """Scenario runs shared by studies with the same scenario and overrides (7.13/7.14, 7.22/7.23)."""

    def __init__(self, extra: Sequence[str] = ()) -> None:
        self.extra = list(extra)  # certificate options for every study (idapbc reproduce --budget ...)
        self.cache: dict[tuple[str, tuple[str, ...]], tuple[Any, Any]] = {}
        self.pictures: dict[tuple[str, tuple[str, ...]], dict[str, Path]] = {}  # geometry and animation, drawn once per run

    def get(self, study: Study) -> tuple[Any, Any]:
        from idapbc.scenarios import load_scenario

        key = (study.scenario, tuple(study.overrides()))
        if key not in self.cache:
            scenario = load_scenario(study.scenario, [*key[1], *self.extra] or None)
            self.cache[key] = (scenario, scenario.run())
        return self.cache[key]


def _run_simulation(study: Study, runs: _Runs, out: Path, animations: bool, res: StudyResult,
                    done: Mapping[str, StudyResult]) -> None:
    from idapbc.viz import animate, plot_geometry, plot_trajectory

    scenario, traj = runs.get(study)
    applied = traj.meta.get("law", PLAIN_LAW)
    if applied != study.law:  # never report one law's run as another's
        res.verdict = "not reproduced"
        res.reason = (f"law `{study.law}` ({study.law_ref}) is accepted by the scenario loader but this run applied "
                      f"`{applied}`" + (" (simulation.legs runs do not take [controller] law yet)"
                                        if "legs" in scenario.config.get("simulation", {}) else ""))
        return
    res.parameters = _parameters(scenario.config, study, getattr(scenario, "controller", None)
                                 if study.law != PLAIN_LAW else None)
    res.certificate = scenario.certificate.summary()
    compiled = scenario.compiled if hasattr(scenario, "compiled") else None
    values = {c.metric: measurement(c.metric, traj, scenario.config, compiled) for c in study.checks}
    for name in ("final_error", "settling_time", "min_input", "max_input", "min_requested_input", "max_requested_input"):
        values.setdefault(name, measurement(name, traj, scenario.config))
    res.metrics = {k: v.value for k, v in values.items()}
    res.metrics["stop_reason"] = traj.metrics.get("stop_reason")
    res.expectations = _expectation_rows(scenario.config, traj.metrics.get("expectations", {}))
    d = out / study.anchor
    title = f"Fig. {study.figure} ({scenario.name})"
    bounds = study.show_bounds or None
    for name, path in plot_trajectory(traj, d, model=scenario.model, panels=list(study.panels), title=title,
                                      bounds=bounds).items():
        res.images[name] = path
    if scenario.model.input_kind == "tension":
        key = (study.scenario, tuple(study.overrides()))
        pics = runs.pictures.setdefault(key, {})
        if "geometry" not in pics:
            try:
                pics["geometry"] = plot_geometry(scenario.model, traj, d / "geometry.png", title=title)
            except ModelError:
                pass
        if animations and "animation" not in pics:
            pics["animation"] = animate(traj, d / "animation.gif", model=scenario.model, max_frames=48, dpi=64,
                                        title=f"Fig. {study.figure}")
        res.images.update(pics)
    res.checks = _evaluate(study, values, done)
    missed = {k: e for k, e in res.expectations.items() if not e.get("ok")}
    if missed and not study.set:  # an unmodified scenario: its [expected] values apply to this run
        physics = [k for k, e in missed.items() if not str(e.get("source", "")).startswith("thesis")]
        if physics:
            res.verdict = "failed"
            res.reason = (f"the scenario {scenario.name!r} missed its own expectations "
                          + ", ".join(f"{k} ({missed[k].get('source') or 'no source'})" for k in physics))
            return
        for k, e in missed.items():  # a thesis value the run does not meet: a differing check of the study
            res.checks.append({"text": f"the scenario's [expected] {k}", "thesis": f"{k} {_fmt(e.get('limit'))}",
                               "metric": f"expected.{k}", "measured": e.get("value"), "source": e.get("source", ""),
                               "ok": False, "verdict": "differs", "why": "", "erratum": None})
    _verdict(res)
    cert = scenario.certificate
    if cert.status == "accepted unproved":  # run and drawn (--accept-unproved), but its design is not proved
        res.verdict = "failed"
        res.reason = (f"the design is accepted unproved (--accept-unproved): {', '.join(c.name for c in cert.unproved)} "
                      f"not proved; the figures are drawn from its run" + (f"; {res.reason}" if res.reason else ""))


def _verdict(res: StudyResult) -> None:
    """``differs`` if a check fails, else ``inconclusive`` if one was not measured or none was evaluated, else
    ``reproduced``; the reason names the failing and the unmeasured checks (and a modified law)."""
    bad = [r for r in res.checks if r["ok"] is False]
    open_ = [r for r in res.checks if r["ok"] is None]
    parts = []
    if bad:
        res.verdict = "differs"
        parts.extend(f"{r['text']}: thesis {r['thesis']}, measured {_measured_text(r)}"
                     + (f" ({r['why']})" if r.get("why") else "") + (f" [erratum {r['erratum']}]" if r.get("erratum") else "")
                     for r in bad)
    elif open_ or not res.checks:
        res.verdict = "inconclusive"
        if not res.checks:
            parts.append("no check was evaluated")
    else:
        res.verdict = "reproduced"
    parts.extend(f"not measured: {r['text']} ({r.get('unmeasured', r['verdict'])})" for r in open_)
    if res.study.modified and res.verdict in ("reproduced", "differs", "inconclusive"):
        parts.append(f"run with a modified law/design: {res.study.modified}")
    res.reason = "; ".join(parts)


def _measured_text(row: Mapping[str, Any]) -> str:
    """The measured value of a check row, or ``> bound`` for a censored one."""
    if row.get("measured") is None and "measured_at_least" in row:
        return f"> {_fmt(row['measured_at_least'])}"
    return _fmt(row.get("measured"))


def _fmt(x: Any) -> str:
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    return "n/a" if x is None else f"{x:.4g}" if isinstance(x, float) else str(x)


def _run_workspace(study: Study, out: Path, res: StudyResult) -> None:
    from idapbc.model import statics
    from idapbc.scenarios import load_scenario
    from idapbc.viz import plot_equilibrium_manifold

    scenario = load_scenario(study.scenario, list(study.set) or None)
    model = scenario.model
    res.parameters = _parameters({"model": scenario.config.get("model", {})}, study)
    b = float(model.params.get("b", 8.0))
    wm = statics(model).workspace(["x", "y"], ranges=[(0.05, b - 0.05), (-6.0, -0.05)], resolution=41)
    theta = wm.solved[..., 0]
    ok = wm.feasible & np.isfinite(theta)
    xs = wm.grid[0]
    mid = int(np.argmin(np.abs(xs - b / 2)))
    col = np.abs(theta[mid][ok[mid]])
    near = np.abs(theta[[0, -1]][ok[[0, -1]]])
    none = "no feasible equilibrium on the grid"
    values = {"theta_abs_max": Measurement(float(np.max(np.abs(theta[ok]))) if ok.any() else None, none),
              "theta_abs_mid": Measurement(float(np.max(col)) if col.size else None, none + " at x = b/2"),
              "theta_abs_near_anchor": Measurement(float(np.max(near)) if near.size else None, none + " next to the anchors"),
              "feasible_points": Measurement(float(ok.sum()))}
    res.metrics = {k: v.value for k, v in values.items()}
    path = out / study.anchor / "manifold.png"
    plot_equilibrium_manifold(wm, path, title=f"Fig. {study.figure}: theta* on the manifold (3.14), a = {model.params['a']:g}, b = {b:g}")
    res.images["manifold"] = path
    res.checks = _evaluate(study, values, {})
    _verdict(res)


def _run_schematic(study: Study, out: Path, res: StudyResult) -> None:
    from idapbc.scenarios import load_scenario
    from idapbc.viz import plot_geometry

    scenario = load_scenario(study.scenario, list(study.set) or None)
    sim = scenario.config.get("simulation", {})
    target = [0.0 if v is None else v for v in scenario.config.get("design", {}).get("target", sim["q0"])]
    res.images["schematic"] = plot_geometry(scenario.model, q0=sim["q0"], target=target, path=out / study.anchor / "schematic.png",
                                            title=f"Fig. {study.figure}: {scenario.model.name} (start faded, target solid)")
    res.parameters = _parameters({"model": scenario.config.get("model", {})}, study)
    res.verdict = "not applicable"
    res.reason = "a drawing of the model (no numeric claim to check)"


def run_studies(studies: Sequence[Study], out: str | Path, *, animations: bool = True, progress: bool = True,
                on_result: Callable[[StudyResult], None] | None = None, overrides: Sequence[str] = ()) -> list[StudyResult]:
    """Run ``studies`` in order; each study's failure is recorded and the others still run.

    Parameters
    ----------
    studies : from :func:`idapbc.reproduce.select_studies`
    out : directory for the figures (``fig-7-N/*.png``, ``animation.gif``)
    animations : write (and embed) an animation for cable-robot studies
    progress : show a progress bar (tqdm, on stderr)
    on_result : called after each study
    overrides : ``certificate.*`` entries (e.g. ``certificate.budget=...``) for every study's scenario
    """
    from tqdm import tqdm

    out = Path(out)
    runs = _Runs(overrides)
    done: dict[str, StudyResult] = {}
    results = []
    bar = tqdm(list(studies), desc="reproduce", unit="study", disable=not progress, leave=False)
    for study in bar:
        bar.set_postfix_str(f"Fig. {study.figure}")
        start = time.perf_counter()
        res = StudyResult(study=study, verdict="failed")
        law_ok, why = law_available(study.law)
        try:
            if study.missing:
                res.verdict = "not reproduced"
                res.reason = f"not built yet: {study.missing}" + (
                    "" if law_ok else f"; law `{study.law}` ({study.law_ref}) not built yet")
            elif not law_ok:
                res.verdict = "not reproduced"
                res.reason = f"law `{study.law}` ({study.law_ref}) not built yet (the scenario loader: {why})"
            elif study.kind == "workspace":
                _run_workspace(study, out, res)
            elif study.kind == "schematic":
                _run_schematic(study, out, res)
            else:
                _run_simulation(study, runs, out, animations, res, done)
        except CertificateError as exc:  # the law is built, its design is not certified: a failure, never "not reproduced"
            res.verdict = "failed"
            res.reason = f"the design is not certified: {exc}"
        except (IdapbcError, ArithmeticError, ValueError, RuntimeError, OSError) as exc:
            if study.law != PLAIN_LAW and isinstance(exc, IdapbcError) and (study.law in str(exc) or "controller" in str(exc)):
                # the loader knows the law's name but not (yet) this use of it: not built for this study
                res.verdict = "not reproduced"
                res.reason = f"law `{study.law}` ({study.law_ref}) not usable here yet: {exc}"
            else:
                res.verdict = "failed"
                res.reason = f"{type(exc).__name__}: {exc}"
                res.metrics.setdefault("traceback", traceback.format_exc(limit=6))
        res.seconds = time.perf_counter() - start
        done[study.figure] = res
        results.append(res)
        if on_result is not None:
            on_result(res)
    bar.close()
    text = json.dumps([r.to_dict() for r in results], indent=2).encode()
    atomic_write_bytes(out / "report.json", lambda fh: fh.write(text))
    return results

