"""``idapbc export --lang fmu``: a scenario's controller, or its closed loop, as an FMI 2.0 Co-Simulation FMU.

The FMU is a zip of ``modelDescription.xml``, ``sources/`` (the C export's files, the plant of the closed loop and
the FMI glue: :func:`idapbc.numeric.generate_fmu`) and ``binaries/linux64/<modelIdentifier>.so``, compiled from
those sources with the system C compiler (``$CC``, else ``cc``) when the FMU is written.  The zip is written
atomically.
"""

from __future__ import annotations

import importlib.metadata
import io
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

import numpy as np

from idapbc._io import atomic_write_bytes
from idapbc.errors import IdapbcError, ScenarioError
from idapbc.interop._c import _controller, check_writable_dir
from idapbc.numeric import FMU_GLUE, PlantSetup, generate_fmu, model_identifier

__all__ = ["FMU_CFLAGS", "c_compiler", "export_fmu"]

FMU_CFLAGS = ("-std=c99", "-O2", "-fPIC", "-shared")
# simulation features the closed-loop FMU's fixed-step loop does not have (the controller FMU is unaffected)
_UNSUPPORTED = ("control_rate", "noise", "box", "legs")


def c_compiler() -> str:
    """The system C compiler (``$CC``, else ``cc``, else ``gcc`` on PATH), or :class:`IdapbcError`."""
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc or not shutil.which(cc):
        raise IdapbcError(f"--lang fmu compiles the FMU's binary with the system C compiler and found none "
                          f"({'$CC = ' + repr(cc) if os.environ.get('CC') else 'no cc or gcc on PATH'}): install one "
                          "(e.g. apt-get install gcc) or set CC")
    return cc


def _platform() -> str:
    """The FMI 2.0 binaries folder of this host (``linux64``, ...)."""
    bits = "64" if sys.maxsize > 2**32 else "32"
    system = platform.system()
    if system == "Linux":
        return "linux" + bits
    if system == "Darwin":
        return "darwin" + bits
    raise IdapbcError(f"--lang fmu builds the binary for Linux or macOS hosts; this one is {system!r}")


def _setup(source: Any) -> PlantSetup:
    """The plant of a scenario's closed loop (its parameters, q0, p0, disturbances)."""
    from idapbc.scenarios import Scenario

    if not isinstance(source, Scenario):
        raise ScenarioError("--closed-loop needs a scenario (its plant, q0 and p0), not a controller alone")
    sim = dict(source.config.get("simulation", {}))
    unsupported = [k for k in _UNSUPPORTED if sim.get(k) is not None]
    if unsupported:
        raise ScenarioError(f"scenario {source.name!r} sets simulation.{', '.join(unsupported)}: the closed-loop FMU "
                            "has no counterpart (drop them with --set or in the file, or export the controller "
                            "alone without --closed-loop)")
    model = source.model
    plant_model, plant_params = source.plant
    theta = plant_model.model.param_values(plant_params)
    matched, unmatched = source.disturbance_exprs
    q0 = np.asarray(sim.get("q0", np.zeros(model.n)), dtype=float)
    p0 = np.asarray(sim.get("p0", np.zeros(model.n)), dtype=float)
    return PlantSetup(theta=np.asarray(theta, dtype=float), q0=q0, p0=p0, matched=matched, unmatched=unmatched)


def export_fmu(source: Any, out: str | os.PathLike[str], *, closed_loop: bool = False,
               h_max: float | None = None) -> dict[str, Any]:
    """Write the applied law of a scenario (or a controller), or with ``closed_loop`` the scenario's closed loop,
    as the FMI 2.0 Co-Simulation FMU ``out/<modelIdentifier>.fmu``.

    The controller FMU has the inputs q and p (the conjugate momenta, as the C law takes them), the outputs the
    applied inputs u (saturated, distributed, as ``controller.evaluate``), and as tunable parameters the law's
    parameter entries and the input bounds.  The closed-loop FMU has no inputs; its outputs are q, p (start values
    q0, p0) and u; fmi2DoStep integrates plant + law with fixed-step RK4 (substeps of at most ``rk4_h_max``).

    Parameters
    ----------
    source : Scenario or Controller
    out : directory (created if missing)
    closed_loop : bool
        The closed loop (plant + law) instead of the controller; needs a scenario.
    h_max : float, optional
        Default of the parameter ``rk4_h_max`` (default 1e-3 s).

    Returns
    -------
    dict
        ``file``, ``bytes``, ``model_identifier``, ``guid``, ``kind`` ("controller" or "closed-loop"),
        ``inputs``, ``outputs``, ``parameters`` (names), ``nq``, ``nu``, ``nz``, ``law``, ``compiler``.

    Example (the FMU checked and simulated with FMPy)::

        info = export_fmu(load_scenario("planar-ucdr"), "out", closed_loop=True)
        fmpy.validate_fmu(info["file"])                           # []
        res = fmpy.simulate_fmu(info["file"], stop_time=20.0, output_interval=0.01)
    """
    controller, saturate, title = _controller(source)
    setup = _setup(source) if closed_loop else None
    cc = c_compiler()
    binaries = _platform()
    directory = check_writable_dir(out)
    program = controller.program
    bounds = controller.bounds
    assert bounds is not None
    name = getattr(source, "name", "") or program.model.name
    identifier = model_identifier(name) + ("_closed_loop" if closed_loop else "")
    sim = getattr(source, "config", {}).get("simulation", {})
    t_final = float(sim.get("t_final", 20.0))
    count = sim.get("samples") or max(201, int(round(100 * t_final)) + 1)  # Scenario.run's output grid
    try:
        version = importlib.metadata.version("idapbc")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - run from a source tree not installed
        version = "unknown"
    kwargs = {} if h_max is None else {"h_max": float(h_max)}
    try:
        files, variables = generate_fmu(program, bounds.lower, bounds.upper, identifier=identifier,
                                        saturate=saturate, margin=controller.margin, title=title, setup=setup,
                                        t_final=t_final, step=t_final / (count - 1), version=version, **kwargs)
    except ValueError as exc:
        raise ScenarioError(f"cannot export {name!r} as an FMU: {exc}") from exc
    with tempfile.TemporaryDirectory(prefix="idapbc_fmu_") as tmp:
        src = Path(tmp) / "sources"
        src.mkdir()
        for path, text in files.items():
            (Path(tmp) / path).write_text(text)
        lib = Path(tmp) / f"{identifier}.so"
        cmd = [cc, *FMU_CFLAGS, str(src / FMU_GLUE), "-o", str(lib), "-lm"]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as exc:
            raise IdapbcError(f"--lang fmu: cannot run the C compiler {cc!r}: {exc.strerror or exc}") from exc
        if res.returncode != 0:
            raise IdapbcError(f"--lang fmu: the C compiler {cc!r} failed on the generated sources: "
                              + " ".join(res.stderr.split())[:400])
        binary = lib.read_bytes()
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in ["modelDescription.xml", *sorted(p for p in files if p.startswith("sources/"))]:
            info = zipfile.ZipInfo(path, date_time=(1980, 1, 1, 0, 0, 0))  # a fixed date: the same sources, the same zip
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, files[path])
        info = zipfile.ZipInfo(f"binaries/{binaries}/{identifier}.so", date_time=(1980, 1, 1, 0, 0, 0))
        info.compress_type = zipfile.ZIP_DEFLATED
        info.external_attr = 0o755 << 16
        zf.writestr(info, binary)
    data = buf.getvalue()
    path = atomic_write_bytes(directory / f"{identifier}.fmu", lambda fh: fh.write(data))
    return {"file": str(path), "bytes": path.stat().st_size, "model_identifier": identifier,
            "guid": ET.fromstring(files["modelDescription.xml"]).get("guid"),
            "kind": "closed-loop" if closed_loop else "controller",
            "inputs": [v.name for v in variables if v.causality == "input"],
            "outputs": [v.name for v in variables if v.causality == "output"],
            "parameters": [v.name for v in variables if v.causality == "parameter"],
            "nq": program.model.n, "nu": program.model.m, "nz": program.nz, "law": program.law, "compiler": cc}
