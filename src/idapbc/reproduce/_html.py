"""The self-contained HTML report of a reproduction: images inline (base64), no network, printable."""

from __future__ import annotations

import base64
import html
import platform
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from idapbc._io import atomic_write_bytes
from idapbc.reproduce._run import SUMMARY_VERDICTS, VERDICTS, StudyResult, _errata_of, _fmt, _measured_text

__all__ = ["write_report"]

_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; } h2 { font-size: 1.25em; border-bottom: 1px solid #ccc; padding-bottom: .2em; margin-top: 2em; }
table { border-collapse: collapse; margin: .6em 0; font-size: .9em; }
th, td { border: 1px solid #ccc; padding: .25em .5em; text-align: left; vertical-align: top; }
td { overflow-wrap: anywhere; } /* long test paths and code break inside the page width */
th { background: #f2f2f2; }
.v-reproduced { background: #e3f4e1; } .v-differs { background: #fff1cc; } .v-not-reproduced { background: #eee; }
.v-inconclusive { background: #e4ecf7; } .v-not-applicable { background: #f4f4f4; color: #555; }
.v-failed { background: #f8d3d3; } .ok { color: #1a7f37; } .bad { color: #b3261e; font-weight: bold; }
.chosen { color: #8a5a00; } figure { display: inline-block; margin: .4em; } figure img { max-width: 100%; }
figcaption { font-size: .8em; color: #555; } pre { background: #f7f7f7; padding: .5em; font-size: .8em; overflow-x: auto; }
.claim { background: #f7f7fb; border-left: 4px solid #88a; padding: .4em .8em; }
nav.toc { position: sticky; top: 0; z-index: 10; background: #fafafa; border-bottom: 1px solid #ccc; padding: .3em .5em;
          font-size: .8em; line-height: 1.7; }
nav.toc a { margin-right: .45em; white-space: nowrap; text-decoration: none; } nav.toc a:hover { text-decoration: underline; }
nav.toc .v-dot { display: inline-block; width: .65em; height: .65em; border-radius: 50%; margin-right: .15em; }
nav.toc .v-dot.v-reproduced { background: #2e9e44; } nav.toc .v-dot.v-differs { background: #e0a800; }
nav.toc .v-dot.v-inconclusive { background: #4a78c2; } nav.toc .v-dot.v-not-applicable { background: #aaa; }
nav.toc .v-dot.v-failed { background: #c62828; } nav.toc .v-dot.v-not-reproduced { background: #666; }
section { scroll-margin-top: 4.5em; } [id^=erratum-] { scroll-margin-top: 4.5em; }
a.top { font-size: .7em; font-weight: normal; margin-left: .8em; }
.unit { color: #555; font-size: .85em; } .side { border: 1px solid #bbc; background: #fbfbff; padding: .3em .8em; margin: .6em 0; }
figure.anim img { min-width: 640px; }
@media print { nav.toc { position: static; } a.top { display: none; } body { max-width: none; margin: 0; } section { page-break-inside: avoid; } a { color: inherit; }
               figure img { max-width: 48%; } }
"""


def _e(text: Any) -> str:
    return html.escape(str(text))


def _img(path: Path, alt: str) -> str:
    mime = "image/gif" if path.suffix == ".gif" else "image/png"
    data = base64.b64encode(path.read_bytes()).decode()
    cls = ' class="anim"' if path.suffix == ".gif" else ""
    return f'<figure{cls}><img src="data:{mime};base64,{data}" alt="{_e(alt)}"><figcaption>{_e(alt)}</figcaption></figure>'


def _vclass(verdict: str) -> str:
    return "v-" + verdict.replace(" ", "-")


def _verdict_text(r: StudyResult) -> str:
    return r.verdict + (f" ({r.reason})" if r.reason else "")


def _with_unit(value: str, unit: str) -> str:
    return _e(value) + (f' <span class="unit">{_e(unit)}</span>' if unit and value not in ("n/a", "") else "")


def _overlay_block(r: StudyResult) -> list[str]:
    """The printed form(s) beside the run (a table of both verdicts, the erratum, the overlay plots), and the compared
    runs drawn in the same axes."""
    s = r.study
    out: list[str] = []
    printed = [o for o in r.overlays if o["kind"] == "printed"]
    if printed:
        out.append('<div class="side"><h3>The printed law and the law as run, side by side</h3>'
                   "<table><tr><th>form</th><th>verdict</th><th>final error |q(T) - q*|</th><th>why they differ</th></tr>")
        out.append(f'<tr><td>as run: <code>{_e(s.law)}</code>' + (f"<br><small>{_e(s.modified)}</small>" if s.modified else "")
                   + f'</td><td class="{_vclass(r.verdict)}">{_e(r.verdict)}</td>'
                   f"<td>{_with_unit(_fmt(r.metrics.get('final_error')), r.units.get('final_error', ''))}</td><td>-</td></tr>")
        for o in printed:
            fe = (o.get("metrics") or {}).get("final_error")
            err = o.get("erratum")
            why = (f'<a href="#erratum-{_e(err)}">{_e(err)}</a>' if err else "")
            if o.get("note"):
                why += f"<br><small>{_e(o['note'])}</small>"
            verdict = o.get("verdict", "")
            reason = o.get("reason") or ""
            extra = f" (stopped: {_e(o['stop_reason'])} at t = {o['t_end']:.3g} s)" if o.get("stop_reason") not in (None, "completed") else ""
            out.append(f"<tr><td>printed: {_e(o['label'])}</td><td class=\"{_vclass(verdict) if verdict != 'cannot run' else ''}\">"
                       f"{_e(verdict)}{extra}" + (f"<br><small>{_e(reason)}</small>" if reason else "") + "</td>"
                       f"<td>{_with_unit(_fmt(fe), r.units.get('final_error', '')) if fe is not None else '-'}</td><td>{why}</td></tr>")
        out.append("</table>")
        imgs = {k: p for k, p in r.images.items() if k.startswith("printed overlay")}
        if imgs:
            out.append("<div>" + "".join(_img(p, f"Fig. {s.figure}: {k} (same axes)") for k, p in imgs.items()) + "</div>")
        out.append("</div>")
    compared = [o for o in r.overlays if o["kind"] == "compared"]
    if compared:
        out.append('<div class="side"><h3>Compared runs in the same axes</h3><ul>')
        for o in compared:
            err = o.get("erratum")
            out.append(f'<li><a href="#fig-{_e(o["figure"].replace(".", "-"))}">Fig. {_e(o["figure"])}</a>: {_e(o["label"])}'
                       + (f" ({_e(o['note'])})" if o.get("note") else "")
                       + (f'; erratum <a href="#erratum-{_e(err)}">{_e(err)}</a>' if err else "") + "</li>")
        out.append("</ul>")
        imgs = {k: p for k, p in r.images.items() if k.startswith("compared overlay")}
        out.append("<div>" + "".join(_img(p, f"Fig. {s.figure}: {k}") for k, p in imgs.items()) + "</div>" if imgs
                   else "<p><small>(the compared study was not run in this invocation)</small></p>")
        out.append("</div>")
    return out


def _section(r: StudyResult) -> str:
    s = r.study
    out = [f'<section id="{s.anchor}" class="{_vclass(r.verdict)}-border">',
           f'<h2>Fig. {_e(s.figure)} &mdash; {_e(s.caption)}<a class="top" href="#top">back to top</a></h2>',
           f"<p>Sec. {_e(s.section)}; scenario <code>{_e(s.scenario or '-')}</code>"
           + (f" with <code>{_e(' '.join('--set ' + o for o in s.overrides()))}</code>" if s.overrides() else "")
           + f"; law <code>{_e(s.law)}</code>{' (' + _e(s.law_ref) + ')' if s.law_ref else ''}; "
           f"{r.seconds:.2f} s.</p>",
           f'<p class="claim"><b>Thesis:</b> {_e(s.claim)}</p>',
           f'<p><b>Verdict:</b> <span class="{_vclass(r.verdict)}">{_e(_verdict_text(r))}</span></p>']
    if s.notes:
        out.append(f"<p><b>Note:</b> {_e(s.notes)}</p>")
    if r.checks:
        out.append("<table><tr><th>thesis states</th><th>check</th><th>source of the expected value</th><th>measured [unit]</th>"
                   "<th>verdict</th></tr>")
        for c in r.checks:
            cls = "ok" if c["ok"] else "bad" if c["ok"] is False else ""
            extra = ""
            if c.get("unmeasured"):
                extra += f"<br><small>{_e(c['unmeasured'])}</small>"
            if c.get("why"):
                extra += f"<br><small>{_e(c['why'])}</small>"
            if c.get("erratum"):
                extra += f'<br><small>erratum <a href="#erratum-{_e(c["erratum"])}">{_e(c["erratum"])}</a></small>'
            unit = c.get("unit", "")
            ref = f" (Fig. reference: {_fmt(c.get('reference'))})" if "reference" in c else ""
            shown = _measured_text(c)
            out.append(f"<tr><td>{_e(c['text'])}</td><td><code>{_e(c['thesis'])}</code></td>"
                       f"<td><small>{_e(c.get('source') or '-')}</small></td>"
                       f"<td>{_with_unit(shown, unit)}{_e(ref)}</td><td class=\"{cls}\">{_e(c['verdict'])}{extra}</td></tr>")
        out.append("</table>")
    elif s.checks:
        out.append("<p>Checks (not run): " + "; ".join(_e(f"{c.text} [{c.metric} {c.op} {c.value if c.ref is None else 'Fig. ' + c.ref}]")
                                                       for c in s.checks) + "</p>")
    if r.expectations:
        out.append("<details><summary>The scenario's own <code>[expected]</code> values</summary><table><tr><th>key</th>"
                   "<th>limit</th><th>measured</th><th>source</th><th>result</th></tr>")
        for k, v in r.expectations.items():
            out.append(f"<tr><td><code>{_e(k)}</code></td><td>{_e(_fmt(v.get('limit')))}</td><td>{_e(_fmt(v.get('value')))}</td>"
                       f"<td><small>{_e(v.get('source') or 'no source recorded')}</small></td>"
                       f"<td class=\"{'ok' if v.get('ok') else 'bad'}\">{'ok' if v.get('ok') else 'NOT MET'}</td></tr>")
        out.append("</table></details>")
    if r.parameters:
        out.append("<details open><summary>Parameters used (<span class=\"chosen\">orange: not given by the thesis, "
                   "chosen here</span>)</summary><table><tr><th>key</th><th>value</th><th>source</th></tr>")
        for p in r.parameters:
            cls = "" if p["given"] else ' class="chosen"'
            src = "thesis / scenario" if p["given"] else "not in the thesis"
            if p.get("origin") and p["origin"] != "scenario":
                src += f" ({p['origin']})"
            out.append(f"<tr{cls}><td><code>{_e(p['key'])}</code></td><td><code>{_e(p['value'])}</code></td>"
                       f"<td>{_e(src)}</td></tr>")
        out.append("</table></details>")
    free = [g for g in s.not_given if " " in g or "(" in g]
    if free:
        out.append("<p><small>Also not given by the thesis: " + _e("; ".join(free)) + "</small></p>")
    out.extend(_overlay_block(r))
    own = {k: p for k, p in r.images.items() if " overlay" not in k}
    if own:
        out.append("<div>" + "".join(_img(p, f"Fig. {s.figure}: {name}") for name, p in own.items()) + "</div>")
    errs = _errata_of(s)
    if errs:
        out.append("<p><b>Errata bearing on this figure:</b></p><ul>")
        for e in errs:
            out.append(f'<li><a href="#erratum-{_e(e.id)}">{_e(e.id)}</a> ({_e(e.status)}): {_e(e.where)} &mdash; {_e(e.correct)}'
                       + (f"<br><small>evidence: {_e(e.evidence_text())}</small>" if e.evidence else "") + "</li>")
        out.append("</ul>")
    if r.certificate:
        out.append(f"<details><summary>Certificate of the design</summary><pre>{_e(r.certificate)}</pre></details>")
    if r.verdict == "failed" and r.metrics.get("traceback"):
        out.append(f"<details><summary>Traceback</summary><pre>{_e(r.metrics['traceback'])}</pre></details>")
    out.append("</section>")
    return "\n".join(out)


def _toc(results: Sequence[StudyResult]) -> str:
    """A sticky table of contents: every figure (coloured by its verdict), the summary, the closing note, the errata."""
    links = ['<a href="#top">top</a>', '<a href="#summary">summary</a>']
    links += [f'<a href="#{r.study.anchor}" title="{_e(r.verdict)}"><span class="v-dot {_vclass(r.verdict)}"></span>'
              f"{_e(r.study.figure)}</a>" for r in results]
    links += ['<a href="#closing">closing note</a>', '<a href="#errata">errata</a>']
    return '<nav class="toc" aria-label="contents"><b>Figures:</b> ' + " ".join(links) + "</nav>"


def write_report(results: Sequence[StudyResult], path: str | Path, *, total_seconds: float | None = None) -> Path:
    """Write the report (summary table, one section per figure with id ``fig-7-N``, closing note, errata)."""
    from idapbc import errata

    counts = Counter(r.verdict for r in results)
    shown = [v for v in VERDICTS if v in SUMMARY_VERDICTS or counts.get(v)]  # the four always, the others when present
    tally = ", ".join(f"{counts.get(v, 0)} {v}" for v in shown)
    head = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
            '<meta name="viewport" content="width=device-width, initial-scale=1">',
            "<title>idapbc: reproduction of Chapter 7</title>", f"<style>{_CSS}</style></head><body>",
            _toc(results),
            "<h1 id=\"top\">Reproduction of Chapter 7 (and Fig. 3.2) of Harandi's thesis with idapbc</h1>",
            f"<p>Generated {_e(time.strftime('%Y-%m-%d %H:%M:%S %Z'))} on {_e(platform.node() or 'this machine')}, "
            f"Python {_e(platform.python_version())}; {len(results)} studies"
            + (f", {total_seconds:.1f} s in total" if total_seconds is not None else "") + ". "
            + f'<span id="verdict-counts">{_e(tally)}</span>.</p>',
            "<p>Every number below was measured by this run; the thesis's statements are quoted from its text, with the "
            "corrections of the errata applied where they change a number.</p>",
            "<h2 id=\"summary\">Summary</h2><table><tr><th>figure</th><th>caption</th><th>scenario</th><th>verdict</th>"
            "<th>time [s]</th></tr>"]
    for r in results:
        s = r.study
        head.append(f'<tr class="{_vclass(r.verdict)}"><td><a href="#{s.anchor}">Fig. {_e(s.figure)}</a></td>'
                    f"<td>{_e(s.caption)}</td><td><code>{_e(s.scenario or '-')}</code></td><td>{_e(_verdict_text(r))}</td>"
                    f"<td>{r.seconds:.2f}</td></tr>")
    head.append("</table>")
    body = [_section(r) for r in results]
    close = ['<h2 id="closing">Closing note</h2><p>Verdicts: ' + _e(tally) + ".</p>"]
    for verdict, title in (("differs", "Figures that differ from the thesis, and why"),
                           ("inconclusive", "Figures whose checks could not all be measured, and why"),
                           ("failed", "Studies that failed"), ("not reproduced", "Figures not reproduced, and why")):
        group = [r for r in results if r.verdict == verdict]
        if group:
            close.append(f"<p><b>{_e(title)}:</b></p><ul>")
            close.extend(f'<li><a href="#{r.study.anchor}">Fig. {_e(r.study.figure)}</a>: {_e(r.reason)}</li>' for r in group)
            close.append("</ul>")
    cited = {e.id for r in results for e in _errata_of(r.study)}
    close.append('<h2 id="errata">Errata cited</h2><table><tr><th>id</th><th>where</th><th>printed</th><th>correct</th>'
                 "<th>status</th><th>evidence</th></tr>")
    for e in errata.ERRATA:
        if e.id in cited:
            close.append(f'<tr id="erratum-{_e(e.id)}"><td>{_e(e.id)}</td><td>{_e(e.where)}</td><td>{_e(e.printed)}</td>'
                         f"<td>{_e(e.correct)}</td><td>{_e(e.status)}{', ' + _e(e.confidence) if e.confidence else ''}</td>"
                         f"<td><small>{_e(e.evidence_text() or 'none yet')}</small></td></tr>")
    close.append("</table><p><small>All errata: <code>idapbc errata</code>.</small></p></body></html>")
    text = "\n".join(head + body + close).encode()
    return atomic_write_bytes(path, lambda fh: fh.write(text))
