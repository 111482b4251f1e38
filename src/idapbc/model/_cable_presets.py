"""More thesis robots as presets of the cable-robot builder: spidercam, ARAS UCDR, ARAS cam.

* ``spidercam`` (Sec. 3.3 with the data of Sec. 7.1.3): a rigid body on four
  cables, q = (x, y, z, alpha, beta, gamma), R = Rz(gamma) Ry(beta) Rx(alpha),
  l_i = |P - A_i + R B_i| ((3.27) corrected), gravity along -z (V = m g z: the
  anchors' third coordinate is their height, REFERENCE.md), exact rotational
  kinetic energy (M depends on the Euler angles; (3.31) takes M constant).
* ``aras-ucdr`` (Sec. 3.4.1): the planar UCDR geometry with b = 1.49,
  2a = 0.48, m = 1.6 (I = 0.03, about m (2a)^2 / 12 of a uniform bar; the
  thesis gives no inertia).
* ``aras-cam`` (Sec. 3.4.2): a point mass m = 4.5 on three cables from
  A_1 = (b/2, a/2, h), A_2 = (b/2, -a/2, h), A_3 = (-b/2, -a/2, h), b = 3.56,
  a = 7.05, h = 4.26, V = m g z: fully actuated.
"""

from __future__ import annotations

import hashlib
import pickle
import sys
from pathlib import Path

import sympy as sp

from idapbc._io import atomic_write_bytes, cache_dir
from idapbc.model._cable import CableRobot
from idapbc.model._catalog import planar_ucdr_robot, register_model
from idapbc.model._mechanical import MechanicalModel

__all__ = ["aras_cam_robot", "aras_ucdr_robot", "spidercam_robot"]

_CACHE: dict[str, MechanicalModel] = {}

SPIDERCAM_ANCHORS = [(1.78, 3.525, 4.06), (-1.78, 3.525, 4.06), (1.78, -3.525, 4.06), (-1.78, -3.525, 4.06)]
SPIDERCAM_ATTACHMENTS = [(0.2, 0.4, 0.0), (-0.2, 0.4, 0.0), (0.2, -0.4, 0.0), (-0.2, -0.4, 0.0)]


def _exact(v: float) -> sp.Expr:
    return sp.Rational(str(v))


def spidercam_robot() -> CableRobot:
    """Spidercam of Sec. 3.3 / 7.1.3: m = 3, I = 0.2 I_3, anchors at height 4.06."""
    m, g = sp.symbols("m g", real=True, positive=True)
    return CableRobot(
        kind="spatial-rigid",
        anchors=[tuple(_exact(c) for c in a) for a in SPIDERCAM_ANCHORS],
        attachments=[tuple(_exact(c) for c in b) for b in SPIDERCAM_ATTACHMENTS],
        mass=m,
        inertia=[sp.Rational(1, 5)] * 3,
        gravity=(0, 0, -g),
        parameters={"m": 3.0, "g": 9.81},
        name="spidercam",
        description="spidercam: 6-DOF rigid body on four cables, underactuation degree two (Sec. 3.3, 7.1.3)",
    )


def aras_ucdr_robot() -> CableRobot:
    """ARAS planar UCDR (Sec. 3.4.1): the planar UCDR with b = 1.49, a = 0.24, m = 1.6, I = 0.03."""
    base = planar_ucdr_robot()
    return CableRobot(
        kind=base.kind, anchors=base.anchors, attachments=base.attachments, mass=base.mass, inertia=base.inertia,
        gravity=base.gravity, parameters={"a": 0.24, "b": 1.49, "m": 1.6, "I": 0.03, "g": 9.81},
        name="aras-ucdr", description="ARAS planar UCDR: bar 2a = 0.48 on two cables, b = 1.49, m = 1.6 (Sec. 3.4.1)",
        extra_invariants=base.extra_invariants,
    )


def aras_cam_robot() -> CableRobot:
    """ARAS cam (Sec. 3.4.2): point mass on three cables, fully actuated."""
    a, b, h, m, g = sp.symbols("a b h m g", real=True, positive=True)
    return CableRobot(
        kind="spatial-point",
        anchors=[(b / 2, a / 2, h), (b / 2, -a / 2, h), (-b / 2, -a / 2, h)],
        attachments=None,
        mass=m,
        gravity=(0, 0, -g),
        parameters={"a": 7.05, "b": 3.56, "h": 4.26, "m": 4.5, "g": 9.81},
        name="aras-cam",
        description="ARAS cam: point mass on three cables, fully actuated (Sec. 3.4.2)",
    )


def _cached(name: str, build) -> MechanicalModel:  # noqa: ANN001
    if name not in _CACHE:
        _CACHE[name] = _disk_cached(name, lambda: build().model())
    return _CACHE[name]


def _source_key(name: str) -> str:
    """Everything a preset is built from: its name, the source of the model and expression packages, the versions."""
    root = Path(__file__).resolve().parents[1]
    h = hashlib.sha256(f"{name}\x00{sys.version}\x00{sp.__version__}".encode())
    for path in sorted([*root.joinpath("model").glob("*.py"), *root.joinpath("expr").glob("*.py"), root / "errors.py"]):
        h.update(path.name.encode() + b"\x00" + path.read_bytes())
    return h.hexdigest()[:20]


def _disk_cached(name: str, build) -> MechanicalModel:  # noqa: ANN001
    """A large preset from the cache directory (pickled: building its SymPy Jacobian and checks costs far more than
    loading them), built and stored when absent or unreadable."""
    path = cache_dir() / f"idapbc_model_{name}_{_source_key(name)}.pickle"
    try:
        model = pickle.loads(path.read_bytes())  # noqa: S301  (our own cache, beside the generated code it executes)
        if isinstance(model, MechanicalModel) and model.name == name:
            return model
    except Exception:  # noqa: BLE001  (absent, truncated, from another SymPy: build it again)
        pass
    model = build()
    try:
        blob = pickle.dumps(model, protocol=pickle.HIGHEST_PROTOCOL)
        atomic_write_bytes(path, lambda fh: fh.write(blob))
    except (OSError, pickle.PicklingError, TypeError, AttributeError):
        pass  # a read-only cache or an unpicklable model: built again next time
    return model


@register_model("spidercam", "spidercam: 6-DOF rigid body on four cables (Sec. 3.3, data of 7.1.3)")
def _spidercam() -> MechanicalModel:
    return _cached("spidercam", spidercam_robot)


@register_model("aras-ucdr", "ARAS planar UCDR: b = 1.49, 2a = 0.48, m = 1.6 (Sec. 3.4.1)")
def _aras_ucdr() -> MechanicalModel:
    return _cached("aras-ucdr", aras_ucdr_robot)


@register_model("aras-cam", "ARAS cam: point mass on three cables, fully actuated (Sec. 3.4.2)")
def _aras_cam() -> MechanicalModel:
    return _cached("aras-cam", aras_cam_robot)
