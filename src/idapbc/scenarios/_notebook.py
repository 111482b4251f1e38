"""Notebook display of scenarios: a one-line ``repr`` and an HTML table, both from the configuration alone
(nothing is built: no design, certificate or compilation runs to display a scenario)."""

from __future__ import annotations

from typing import Any

from idapbc._display import html_table, latex_cell, short, short_numbers

__all__ = ["scenario_html", "scenario_repr"]


def _facts(sc: Any) -> dict[str, str]:
    cfg = sc.config
    model = cfg.get("model", {})
    design = cfg.get("design", {})
    sim = cfg.get("simulation", {})
    out = {"model": str(model.get("name") or model.get("file") or "?"), "method": str(design.get("method", "potential"))}
    if "target" in design:
        out["target"] = short_numbers(design["target"])
    if "legs" in sim:
        out["legs"] = str(len(sim["legs"]))
    elif "t_final" in sim:
        out["t_final"] = f"{float(sim['t_final']):g} s"
    return out


def scenario_repr(sc: Any) -> str:
    """``Scenario('planar-ucdr', model='planar-ucdr', method='potential', target=[3, -3.5, -0.2618], ...)``."""
    facts = _facts(sc)
    built = sc.built("certificate")
    status = f", certificate={built.status!r}" if built is not None else ""
    body = ", ".join(f"{k}={v!r}" if k in ("model", "method") else f"{k}={v}" for k, v in facts.items())
    return f"{type(sc).__name__}({short(sc.name, 40)!r}, {body}{status})"


def scenario_html(sc: Any) -> str:
    """A table: name, description, source, model, design method and target, simulation horizon; and the design's
    Md, Vd (LaTeX) and the certificate's status once they have been built (``sc.design``, ``sc.certificate``)."""
    desc = sc.config.get("scenario", {}).get("description", "")
    rows = [("name", sc.name), ("source", sc.source)] + ([("description", desc)] if desc else [])
    rows += list(_facts(sc).items())
    raw: list[str] = []
    design = sc.built("design")
    if design is not None and hasattr(design, "Md") and hasattr(design, "Vd"):
        import sympy as sp

        rows += [("Md", latex_cell(sp.latex(design.Md))), ("Vd", latex_cell(sp.latex(design.Vd)))]
        raw += ["Md", "Vd"]
    cert = sc.built("certificate")
    if cert is not None:
        rows.append(("certificate", cert.status))
    return html_table(f"{type(sc).__name__} {sc.name}", rows, raw=raw)
