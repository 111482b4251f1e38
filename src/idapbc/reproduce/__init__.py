"""Reproduce the thesis's Chapter 7 (Figs. 7.1-7.30) and Fig. 3.2: a registry of studies, a runner, an HTML report.

The registry (``studies.toml``) is data: figure, caption, the thesis's claim, the scenario and
overrides, the law, the parameters the thesis does not give, the checks. ``idapbc reproduce``
runs it and writes ``report.html`` (self-contained) and ``report.json``.
"""

from idapbc.reproduce._html import write_report
from idapbc.reproduce._registry import Check, Study, law_available, load_studies, select_studies
from idapbc.reproduce._run import VERDICTS, StudyResult, run_studies

__all__ = ["VERDICTS", "Check", "Study", "StudyResult", "law_available", "load_studies", "run_studies", "select_studies",
           "write_report"]
