"""Statics: settled poses (forward kinematics), equilibrium manifold, static workspace, ARAS theta."""

import numpy as np
import pytest
import sympy as sp
from hypothesis import given
from hypothesis import strategies as st

from idapbc.errors import EquilibriumError, ModelError
from idapbc.model import aras_theta, get_model, statics


@pytest.fixture(scope="module")
def spidercam_statics():
    return statics(get_model("spidercam"))


def test_spidercam_settled_pose_matches_reference(spidercam_statics):
    """REFERENCE.md: l_d = (5, 4.5, 5.5, 5) -> (-0.5147, 0.3349, 0.5501, 0.1738, 0.6288, 0.0740)."""
    pose = spidercam_statics.forward_kinematics([5.0, 4.5, 5.5, 5.0])
    assert np.allclose(pose.q, [-0.5147, 0.3349, 0.5501, 0.1738, 0.6288, 0.0740], atol=6e-5)
    assert pose.positive and np.all(pose.tensions > 0)
    assert pose.stable and pose.reduced_hessian_min > 0
    assert np.allclose(pose.lengths, [5.0, 4.5, 5.5, 5.0], atol=1e-9)
    assert pose.residual < 1e-9


def test_unreachable_lengths_are_reported(spidercam_statics):
    with pytest.raises(EquilibriumError, match="no stable pose"):
        spidercam_statics.forward_kinematics([0.5, 0.5, 0.5, 0.5], starts=2)
    with pytest.raises(EquilibriumError, match="expected 4"):
        spidercam_statics.forward_kinematics([5.0, 4.5])


def _same_pose(a, b):
    return all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("q", "tensions", "lengths")) and (
        (a.residual, a.reduced_hessian_min, a.stable, a.positive) == (b.residual, b.reduced_hessian_min, b.stable, b.positive))


def test_cached_forward_kinematics_is_the_computed_pose(tmp_path, monkeypatch):
    """cache=True keeps the pose bit for bit, reads it back without solving, is keyed by the arguments, and a
    damaged file is solved again."""
    monkeypatch.setenv("IDAPBC_CACHE_DIR", str(tmp_path))
    st_ = statics(get_model("planar-ucdr"))
    plain = st_.forward_kinematics([4.0, 5.0])
    first = st_.forward_kinematics([4.0, 5.0], cache=True)
    files = list(tmp_path.glob("idapbc_fk_*.json"))
    assert len(files) == 1 and _same_pose(first, plain)
    solved = []
    monkeypatch.setattr(type(st_), "_forward_kinematics", lambda self, *a, **k: solved.append(a) or plain)
    again = st_.forward_kinematics([4.0, 5.0], cache=True)
    assert not solved and _same_pose(again, plain)
    st_.forward_kinematics([4.0, 5.1], cache=True)  # other lengths: another key, solved
    st_.forward_kinematics([4.0, 5.0], cache=True, starts=3)  # other options too
    assert len(solved) == 2 and len(list(tmp_path.glob("idapbc_fk_*.json"))) == 3
    files[0].write_text("{not json")
    assert _same_pose(st_.forward_kinematics([4.0, 5.0], cache=True), plain) and len(solved) == 3


def test_cached_forward_kinematics_leaves_errors_uncached(tmp_path, monkeypatch):
    monkeypatch.setenv("IDAPBC_CACHE_DIR", str(tmp_path))
    st_ = statics(get_model("planar-ucdr"))
    with pytest.raises(EquilibriumError, match="expected 2"):
        st_.forward_kinematics([4.0], cache=True)
    with pytest.raises(EquilibriumError, match="positive and finite"):
        st_.forward_kinematics([4.0, -1.0], cache=True)
    assert not list(tmp_path.glob("idapbc_fk_*.json"))


def test_planar_settled_pose_is_an_equilibrium():
    """Planar UCDR: the pose for given lengths lies on (3.14) with positive tensions."""
    model = get_model("planar-ucdr")
    st_ = statics(model)
    pose = st_.forward_kinematics([4.0, 5.0])
    x, y, th = pose.q
    a, b = 0.5, 8.0
    m314 = -2 * x * y * np.cos(th) + b * y * np.cos(th) + a * b * np.sin(th) * np.cos(th) + 2 * x**2 * np.sin(th) - 2 * b * x * np.sin(th)
    assert abs(m314) < 1e-8 and pose.positive and pose.stable and y < 0


def test_fig_3_2_equilibrium_manifold():
    """Fig. 3.2 (a = 0.25, b = 8): theta = 0 at x = b/2; theta -> -pi/2 near x = 0 and -> pi/2 near x = b."""
    model = get_model("planar-ucdr").with_params(a=0.25)
    wm = statics(model).workspace(["x", "y"], ranges=[(0.2, 7.8), (-6.0, -0.5)], resolution=21)
    theta = wm.solved[..., 0]
    assert np.all(np.isfinite(theta))
    mid = int(np.argmin(np.abs(wm.grid[0] - 4.0)))
    assert np.allclose(theta[mid], 0.0, atol=1e-8)
    assert np.all(theta[0] < -1.0) and np.all(theta[-1] > 1.0)
    assert np.all(np.diff(theta, axis=0) > 0)  # monotone in x for every y
    assert np.all(np.abs(theta) < np.pi / 2)
    assert wm.feasible.all() and np.all(wm.tensions > 0)
    rows = wm.rows()
    assert len(rows) == 21 * 21 and set(rows[0]) == {"x", "y", "theta", "T1", "T2", "feasible"}
    assert wm.to_csv().startswith("x,y,theta,T1,T2,feasible\n")


def test_workspace_tension_bounds_shrink_the_map():
    model = get_model("planar-ucdr")
    free = statics(model).workspace(["x", "y"], ranges=[(0.5, 7.5), (-5.0, -0.5)], resolution=11)
    tight = statics(model).workspace(["x", "y"], ranges=[(0.5, 7.5), (-5.0, -0.5)], resolution=11, lower=1.0, upper=15.0)
    assert tight.feasible.sum() < free.feasible.sum()
    T = tight.tensions[tight.feasible]
    assert np.all(T >= 1.0 - 1e-9) and np.all(T <= 15.0 + 1e-9)
    out = tight.tensions[~tight.feasible & ~np.isnan(tight.tensions[..., 0])]
    assert np.all(np.any((out < 1.0) | (out > 15.0), axis=1))


def test_workspace_rejects_bad_requests():
    model = get_model("planar-ucdr")
    with pytest.raises(ModelError) as exc:
        statics(model).workspace(["x", "w"], solve=["x"])
    text = str(exc.value)
    assert "unknown coordinate 'w'" in text and "overlap" in text


@given(st.floats(0.45, 1.05), st.floats(-1.4, -0.6), st.floats(-1.2, 1.2))
def test_aras_theta_3_32_recovers_theta(x, y, theta):
    """(3.32), with l1 and l2 as in (3.3) (the thesis swaps them in gamma_1, gamma_2)."""
    a, b = 0.24, 1.49
    l1 = np.hypot(x - a * np.cos(theta), y - a * np.sin(theta))
    l2 = np.hypot(x - b + a * np.cos(theta), y + a * np.sin(theta))
    assert aras_theta(x, y, l1, l2, a, b) == pytest.approx(theta, abs=1e-7)


def test_aras_theta_against_model_lengths():
    model = get_model("aras-ucdr")
    fl = sp.lambdify(list(model.coordinates) + list(model.parameters), model.outputs["cable_lengths"])
    q = (0.58, -0.914, -0.392)
    l1, l2 = np.asarray(fl(*q, *model.param_values()), dtype=float).ravel()
    assert aras_theta(0.58, -0.914, l1, l2, 0.24, 1.49) == pytest.approx(-0.392, abs=1e-9)


def test_fully_actuated_workspace_has_no_solved_coordinates():
    model = get_model("aras-cam")
    wm = statics(model).workspace(["x", "y"], ranges=[(-1.0, 1.0), (-2.0, 2.0)], resolution=5, fixed={"z": 1.0}, lower=1.0)
    assert wm.solved_names == ()
    # tensions are positive exactly above the triangle of the anchors: y < (3.525 / 1.78) x
    for i, x in enumerate(wm.grid[0]):
        for j, y in enumerate(wm.grid[1]):
            side = (3.525 / 1.78) * x - y
            if abs(side) > 0.1:
                assert wm.feasible[i, j] == (side > 0)
    u = wm.tensions[3, 1]
    assert np.all(u > 1.0) and wm.feasible[3, 1]
