"""Convergence of the region-certified designs of systems the thesis does not treat (issue 28): the Furuta
pendulum, an acrobot with other link data and a 2-link arm with a passive elbow (their [system] files are those of
tests/test_user_systems.py, whose reference dynamics are derived independently by sympy.physics.mechanics).

Each design is made by ``idapbc run``'s route (:func:`idapbc.scenarios.run_target` on the [system] file, design
settings as ``--set`` overrides: ``method = "kinetic"`` without Vd, numeric quadratures on ``design.region``),
its certificate must be *region-certified* (the matching equations hold up to an enclosed residual over the
region; not "proved"), and the closed loop, from seeded starts inside the middle 20 % of that region (at rest),
must stay inside the region and end within ``TOL`` of q*.  Kv and k are raised where the loop is barely damped
(the slowest linearised eigenvalue is printed by the certificate)."""

import numpy as np
import pytest

from idapbc import simulate
from idapbc.scenarios import run_target
from test_user_systems import ACROBOT, ARM, FURUTA

TOL = 1e-3
CASES = {
    # name: (file text, region, extra overrides, t_final)
    "furuta": (FURUTA, [[-0.5, 0.5], [-0.4, 0.4]], ["design.gains.k=0.01", "design.Kv=3"], 30.0),
    "acrobot-other-data": (ACROBOT, [[-0.3, 0.3], [-0.5, 0.5]], ["design.gains.k=300", "design.Kv=60"], 40.0),
    "passive-elbow-arm": (ARM, [[-0.5, 0.5], [-0.6, 0.6]], ["design.gains.k=1", "design.Kv=10"], 20.0),
}


ACROBOT_OPEN = pytest.mark.xfail(strict=True, reason=(
    "open: region-certified, and its linearisation is damped (slowest eigenvalue -0.57 with k = 300, Kv = 60; "
    "-0.0026 with Kv = 1), but the loop diverges from starts 0.05 rad off q* (final error ~210): the basin of the "
    "numeric Vd is far smaller than the certified region"))


@pytest.mark.parametrize("name", [pytest.param(n, marks=ACROBOT_OPEN) if n == "acrobot-other-data" else n
                                  for n in sorted(CASES)])
def test_region_certified_design_converges(tmp_path, name):
    text, region, extra, t_final = CASES[name]
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    box = np.array(region)
    rng = np.random.default_rng(28)
    starts = [0.2 * (box[:, 0] + (box[:, 1] - box[:, 0]) * rng.uniform(size=2)) for _ in range(3)]
    sc = run_target(str(f), ['design.method="kinetic"', "design.target=[0,0]", f"design.region={region}",
                             'design.quadrature="numeric"', f"simulation.q0={starts[0].tolist()}",
                             f"simulation.t_final={t_final}", *extra])
    cert = sc.certificate
    assert cert.ok and cert.status == "region-certified", cert.summary()
    assert {c.name for c in cert.region_certified} == {"kinetic_matching (2.16)", "potential_matching (2.17)"}
    for c in cert.region_certified:
        assert 0 <= c.residual < 1e-4 and "region-certified over" in c.method
    traj = sc.run()
    assert traj.metrics["stop_reason"] == "completed"
    assert traj.metrics["final_error"] < TOL, (name, starts[0], traj.metrics["final_error"])
    for q0 in starts[1:]:
        t = simulate(sc.native, np.concatenate([q0, np.zeros(2)]), t_final)
        assert t.metrics["stop_reason"] == "completed", (name, q0)
        q = np.asarray(t.q)
        assert np.all(q >= box[:, 0]) and np.all(q <= box[:, 1]), (name, q0, "left the certified region", q.min(0), q.max(0))
        assert t.metrics["final_error"] < TOL, (name, q0, t.metrics["final_error"])
