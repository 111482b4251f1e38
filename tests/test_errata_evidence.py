"""Issue 26: each erratum's status is derived from its evidence, and the evidence exists.

A test named as evidence (``tests/<module>.py::<name>``) must exist in tests/ (found by parsing the files, so a
renamed or deleted test fails here).  The review's errata (CHAPTERS-5-7.md Sec. 4) are confirmed only by a test."""

import ast
from pathlib import Path

import pytest

from idapbc import errata

TESTS = Path(__file__).parent


def _test_ids() -> set[str]:
    """``tests/<module>.py::<name>`` (and ``::Class::name``) of every test function in tests/."""
    out = set()
    for path in TESTS.glob("test_*.py"):
        tree = ast.parse(path.read_text())
        mod = f"tests/{path.name}"
        for node in tree.body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test"):
                out.add(f"{mod}::{node.name}")
            elif isinstance(node, ast.ClassDef) and node.name.startswith("Test"):
                out.update(f"{mod}::{node.name}::{f.name}" for f in node.body
                           if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)) and f.name.startswith("test"))
    return out


def test_every_evidence_test_exists():
    ids = _test_ids()
    assert "tests/test_errata_evidence.py::test_every_evidence_test_exists" in ids  # the collector works
    missing = [(e.id, t) for e in errata.ERRATA for t in e.tests if t not in ids]
    assert not missing, f"errata cite tests that do not exist: {missing}"


def test_a_confirmed_review_erratum_has_a_confirming_test():
    for e in errata.ERRATA:
        if e.status == "confirmed" and e.source == errata.REVIEW:
            assert any(ev.verdict == "confirms" and ev.test in e.tests for ev in e.evidence), e.id


@pytest.mark.parametrize("eid", ["vtol-G-pinv", "eq-5.11", "eq-6.14-sign", "eq-6.21", "eq-7.12-nu", "eq-7.5-sign",
                                 "eq-7.5-kappa", "eq-7.5-s", "eq-6.23-kappa"])
def test_the_review_errata_verified_by_this_package_are_confirmed(eid):
    e = errata.get(eid)
    assert e.source == errata.REVIEW and e.status == "confirmed" and e.tests


def test_status_is_derived_from_the_evidence():
    base = dict(where="w", printed="p", correct="c", source=errata.REVIEW)
    assert errata.Erratum("x1", **base).status == "unverified"
    part = errata.Evidence("tests/test_a.py::test_b", "partial")
    assert errata.Erratum("x2", **base, evidence=(part,)).status == "unverified"
    conf = errata.Evidence("tests/test_a.py::test_b")
    assert errata.Erratum("x3", **base, evidence=(part, conf)).status == "confirmed"
    ref = errata.Evidence("tests/test_a.py::test_c", "refutes")
    assert errata.Erratum("x4", **base, evidence=(conf, ref)).status == "refuted"
    assert errata.Erratum("x5", where="w", printed="p", correct="c").status == "confirmed"  # REFERENCE.md's check
    with pytest.raises(ValueError, match="tests/<module>.py::<name>"):
        errata.Evidence("some_test")
    review = [e for e in errata.ERRATA if e.source == errata.REVIEW]
    assert len(review) == 17 and all(e.confidence for e in review)
