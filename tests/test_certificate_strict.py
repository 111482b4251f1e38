"""Issue 14: a certificate passes a design only when its matching residuals are proved zero.

The perturbations are the ones of the issue (narrow Gaussian bumps that random points miss) and small
polynomial ones (below the numeric tolerance everywhere).  Each must be rejected, with the largest value
found by the search; a proof cut by its time budget is "unproved", not ok unless accepted.
"""

import json
import math
import re

import pytest
import sympy as sp

from _helpers import SLIDER3
from idapbc.cli import main
from idapbc.design import Certificate, Check, Design, certify, potential_shaping
from idapbc.errors import CertificateError
from idapbc.expr import ZeroProof
from idapbc.model import get_model

SYSTEM = SLIDER3
GOOD_VD = "k/2*(1 - cos(q2)) + (q1**2 + q3**2)/2"
KINETIC = ["--set", "design.target=[0,0,0]", "--set", "design.a=[1,2]", "--set", "design.b=[0,0]",
           "--set", "design.a_const=0.5"]


@pytest.fixture(scope="module")
def planar():
    return get_model("planar-ucdr")


@pytest.fixture(scope="module")
def planar_good(planar):
    return potential_shaping(planar, [3.0, -3.5, None], gains=0.1, Kv=3.0)


def test_gaussian_bump_on_planar_ucdr_is_rejected_with_its_value(planar, planar_good):
    x, y, _ = planar.coordinates
    bump = 5 * sp.exp(-10**6 * ((x - sp.Rational(5, 2)) ** 2 + (y + 3) ** 2))
    cert = certify(Design(planar, planar_good.target, planar.M, planar_good.Vd + bump, Kv=3.0), raise_on_failure=False)
    check = cert["potential_matching (2.17)"]
    assert not cert.ok and cert.status == "failed" and check.status == "failed"
    # |G_perp grad(bump)| peaks at 1/sqrt(2e6) from the centre: about 5 * 2e6 * 7.07e-4 * e^-0.5 * |G_perp| ~ 1e4
    assert check.residual > 1e3
    assert "x = 2.50" in check.detail and "y = -2.99" in check.detail or "y = -3.00" in check.detail
    with pytest.raises(CertificateError, match="potential_matching"):
        cert.raise_for_failure()


@pytest.mark.parametrize("eps", [1e-12, 1e-15])
def test_small_polynomial_residual_is_rejected(planar, planar_good, eps):
    x, y, th = planar.coordinates
    wrong = Design(planar, planar_good.target, planar.M, planar_good.Vd + eps * th**2 * x, Kv=3.0)
    cert = certify(wrong, raise_on_failure=False)
    check = cert["potential_matching (2.17)"]
    assert check.status == "failed" and not cert.ok
    assert 0 < check.residual < 1e-9  # below the numeric tolerance, and still rejected
    assert "does not reduce to 0" in check.detail


def test_small_polynomial_kinetic_perturbation_is_rejected(planar, planar_good):
    x = planar.coordinates[0]
    Md = sp.Matrix(planar.M) + sp.diag(1e-13 * x**2, 0, 0)
    cert = certify(Design(planar, planar_good.target, Md, planar_good.Vd, Kv=3.0), raise_on_failure=False)
    assert cert["kinetic_matching (2.16)"].status == "failed"
    assert not cert.ok


def test_system_file_bump_is_rejected_by_the_cli(tmp_path, capsys):
    f = tmp_path / "slider3.toml"
    f.write_text(SYSTEM)
    assert main(["design", str(f), "--json", *KINETIC, "--set", f"design.Vd={GOOD_VD}"]) == 0
    assert json.loads(capsys.readouterr().out)["certificate"]["ok"]
    code = main(["design", str(f), "--json", *KINETIC, "--set", f"design.Vd={GOOD_VD} + 10*exp(-10**10*(q2-0.37)**2)"])
    rep = json.loads(capsys.readouterr().out)
    check = rep["certificate"]["checks"]["potential_matching (2.17)"]
    assert code == 2 and not rep["certificate"]["ok"] and check["status"] == "failed"
    # residual = Md22 * d/dq2 (bump) = -2 * 10 * 2e10 d exp(-1e10 d^2), d = q2 - 0.37: its largest magnitude is
    # 20 sqrt(2e10) exp(-1/2) = 1.7155e6 at |d| = 1/sqrt(2e10) = 7.07e-6; the search must find it
    assert check["residual"] == pytest.approx(20 * math.sqrt(2e10) * math.exp(-0.5), rel=1e-3)
    assert re.search(r"q2 = 0\.3699[89]|q2 = 0\.3700[01]", check["detail"])


def _always_out_of_time(monkeypatch):
    import idapbc.design._certificate as cert_mod

    monkeypatch.setattr(cert_mod, "prove_zero",
                        lambda expr, budget=10.0: ZeroProof("unknown", "time budget exhausted", budget_exceeded=True))


def test_out_of_time_is_unproved_and_needs_accept_unproved(planar, planar_good, monkeypatch):
    plain = Design(planar, planar_good.target, planar.M, planar_good.Vd, Kv=3.0)  # no structural route
    _always_out_of_time(monkeypatch)
    cert = certify(plain, budget=0.5, raise_on_failure=False)
    check = cert["potential_matching (2.17)"]
    assert check.status == "unproved" and not check.ok and not cert.ok and cert.status == "unproved"
    assert "not proved within 0.5 s" in check.detail and "--accept-unproved" in check.detail
    with pytest.raises(CertificateError, match="unproved"):
        cert.raise_for_failure()
    accepted = certify(plain, budget=0.5, accept_unproved=True)
    assert accepted.ok and accepted.status == "accepted unproved"
    assert "ACCEPTED UNPROVED" in accepted.summary() and "potential_matching (2.17)" in accepted.summary()
    # a wrong design is still a failure when unproved designs are accepted: the search finds its value
    x, _, th = planar.coordinates
    wrong = Design(planar, planar_good.target, planar.M, planar_good.Vd + 0.01 * th**2 * x, Kv=3.0)
    bad = certify(wrong, budget=0.5, accept_unproved=True, raise_on_failure=False)
    assert bad["potential_matching (2.17)"].status == "failed" and not bad.ok


def test_check_status_must_agree_with_ok():
    assert Check("a", True, 0.0, "m").status == "proved"
    assert Check("a", False, 1.0, "m").status == "failed"
    with pytest.raises(ValueError, match="contradicts"):
        Check("a", True, 0.0, "m", status="unproved")
    cert = Certificate("x", (Check("a", False, 0.0, "m", status="unproved"),), 0, 1, 0.0, accept_unproved=True)
    assert cert.ok and cert.to_dict()["a"]["status"] == "unproved"


def test_cli_unproved_needs_accept_unproved_and_says_so(tmp_path, capsys, monkeypatch):
    f = tmp_path / "slider3.toml"
    f.write_text(SYSTEM)
    _always_out_of_time(monkeypatch)
    args = ["design", str(f), *KINETIC, "--set", f"design.Vd={GOOD_VD}", "--budget", "0.5"]
    assert main([*args, "--json"]) == 2
    rep = json.loads(capsys.readouterr().out)
    assert rep["certificate"]["status"] == "unproved" and rep["kind"] == "CertificateError"
    assert "not proved within 0.5 s" in rep["error"]
    assert main([*args, "--accept-unproved"]) == 0
    out = capsys.readouterr().out
    assert "certificate: ACCEPTED UNPROVED (--accept-unproved)" in out and "[UNPROVED]" in out
    assert main([*args, "--accept-unproved", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["certificate"]["ok"] and rep["certificate"]["status"] == "accepted unproved"


def test_a_cached_certificate_is_read_back_without_running_the_checks(tmp_path, monkeypatch):
    """certify(cache=True): proved once (on_start called: the progress line), read back the second time (not
    called, ``cached``), the same checks; another design is proved again."""
    monkeypatch.setenv("IDAPBC_CACHE_DIR", str(tmp_path))
    d = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.1, Kv=3.0)
    starts = []
    first = certify(d, cache=True, on_start=lambda: starts.append(1))
    again = certify(d, cache=True, on_start=lambda: starts.append(2))
    assert starts == [1] and first.ok and again.ok and again.cached and not first.cached
    assert [(c.name, c.ok) for c in again.checks] == [(c.name, c.ok) for c in first.checks]
    other = potential_shaping(get_model("planar-ucdr"), [4.0, -2.0, 0.0], gains=0.2, Kv=3.0)
    certify(other, cache=True, on_start=lambda: starts.append(3))
    assert starts == [1, 3]
