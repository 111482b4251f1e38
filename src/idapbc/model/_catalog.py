"""Named models: thesis robots as presets of the one cable-robot builder."""

from __future__ import annotations

from collections.abc import Callable, Mapping

import sympy as sp

from idapbc.errors import ModelError
from idapbc.model._cable import CableRobot
from idapbc.model._mechanical import MechanicalModel

__all__ = ["get_model", "list_models", "planar_ucdr_robot", "register_model", "spatial_ucdr_robot"]

_REGISTRY: dict[str, tuple[Callable[[], MechanicalModel], str]] = {}


def register_model(name: str, description: str) -> Callable[[Callable[[], MechanicalModel]], Callable[[], MechanicalModel]]:
    """Decorator adding a model factory to the catalog."""

    def deco(factory: Callable[[], MechanicalModel]) -> Callable[[], MechanicalModel]:
        _REGISTRY[name] = (factory, description)
        return factory

    return deco


def list_models() -> dict[str, str]:
    """Catalog names and one-line descriptions."""
    return {k: v[1] for k, v in sorted(_REGISTRY.items())}


def get_model(name: str, params: Mapping[str, float] | None = None) -> MechanicalModel:
    """The catalog model ``name``.

    Parameters
    ----------
    name : str
        See :func:`list_models`.
    params : mapping, optional
        Parameter overrides, e.g. ``{"m": 2.2}``.
    """
    if name not in _REGISTRY:
        raise ModelError(f"no model named {name!r} in the catalog; known models: {sorted(_REGISTRY)}")
    model = _REGISTRY[name][0]()
    return model.with_params(params) if params else model


def planar_ucdr_robot() -> CableRobot:
    """The planar UCDR of Sec. 3.1: a bar of length 2a hanging on two cables.

    Anchors (0, 0) and (b, 0); attachments (-a, 0), (a, 0) in the body frame;
    gravity along -y.  Defaults a = 0.5, b = 8, m = 2 (Sec. 7.1.1) and
    I = m (2a)^2 / 12 = 1/6 (a uniform bar).
    """
    a, b, m, inertia, g = sp.symbols("a b m I g", real=True, positive=True)
    x, y, th = sp.symbols("x y theta", real=True)
    chi = (2 * a * sp.cos(th) - b) * x + 2 * a * sp.sin(th) * y - a * b * sp.cos(th)
    psi = x**2 + y**2 - b * x - a * b * sp.cos(th)
    return CableRobot(
        kind="planar-rigid",
        anchors=[(0, 0), (b, 0)],
        attachments=[(-a, 0), (a, 0)],
        mass=m,
        inertia=inertia,
        gravity=(0, -g),
        parameters={"a": 0.5, "b": 8.0, "m": 2.0, "I": 2.0 / 12.0, "g": 9.81},
        name="planar-ucdr",
        description="planar 3-DOF underactuated cable robot on two cables (Sec. 3.1)",
        extra_invariants={"chi_psi": [chi, psi]},
    )


@register_model("planar-ucdr", "planar 3-DOF underactuated cable robot, two cables (Sec. 3.1)")
def _planar_ucdr() -> MechanicalModel:
    return _planar_cached()


_CACHE: dict[str, MechanicalModel] = {}


def _planar_cached() -> MechanicalModel:
    if "planar-ucdr" not in _CACHE:
        _CACHE["planar-ucdr"] = planar_ucdr_robot().model()
    return _CACHE["planar-ucdr"]


def spatial_ucdr_robot() -> CableRobot:
    """The spatial UCDR of Sec. 3.2: a point mass on two cables from (0,0,0), (b,0,0).

    Gravity along -y (V = m g y, (3.22)); defaults m = 3, b = 3 (Sec. 7.1.2).
    """
    b, m, g = sp.symbols("b m g", real=True, positive=True)
    x, y, z = sp.symbols("x y z", real=True)
    return CableRobot(
        kind="spatial-point",
        anchors=[(0, 0, 0), (b, 0, 0)],
        attachments=None,
        mass=m,
        gravity=(0, -g, 0),
        parameters={"b": 3.0, "m": 3.0, "g": 9.81},
        name="spatial-ucdr",
        description="spatial 3-DOF underactuated cable robot: point mass on two cables (Sec. 3.2)",
        # x and y^2 + z^2 are functions of l1, l2 ((4.11), (4.24)): the invariants of (7.7).
        extra_invariants={"x_rho": [x, y**2 + z**2]},
        default_invariants="lengths",
    )


@register_model("spatial-ucdr", "spatial 3-DOF point mass on two cables, out-of-plane motion (Sec. 3.2)")
def _spatial_ucdr() -> MechanicalModel:
    if "spatial-ucdr" not in _CACHE:
        _CACHE["spatial-ucdr"] = spatial_ucdr_robot().model()
    return _CACHE["spatial-ucdr"]
