"""numba's on-disk cache of the kernel kept in step with all of its sources (idapbc/sim/_kernel_cache.py): a caller
cached with a callee's machine code inside is compiled again when the callee's module changes, and an unchanged
tree loads every function from the cache."""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from types import SimpleNamespace

from idapbc.sim import _kernel_cache as KC
from idapbc.sim import _warmup

SRC = Path(KC.__file__).resolve().parents[2]


def _ast_imports(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """The reference reading of ``_imported``: Python's own parse of the file."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").split(".")[0] == "idapbc":
            out.append((node.module, tuple(a.name for a in node.names)))
    out += [
        (a.name, ())
        for node in ast.walk(ast.parse(path.read_text()))
        if isinstance(node, ast.Import)
        for a in node.names
        if a.name.split(".")[0] == "idapbc"
    ]
    return out


def test_the_import_scan_reads_what_python_parses_from_every_kernel_module():
    for path in sorted((SRC / "idapbc" / "sim" / "_kernel").glob("*.py")):
        assert sorted(KC._imported(path)) == sorted(_ast_imports(path)), path.name


def test_the_kernel_sources_are_its_modules_and_those_it_takes_names_from():
    rel = {str(p.relative_to(SRC)) for p in KC.kernel_sources()}
    kernel = {f"idapbc/sim/_kernel/{p.name}" for p in (SRC / "idapbc" / "sim" / "_kernel").glob("*.py")}
    assert kernel <= rel
    # the tableaux, SWITCH_PROBES, the work vector's W_* offsets and the model's tension distribution (re-exported
    # by their packages): numba freezes them into the machine code
    assert {"idapbc/sim/_tableaux.py", "idapbc/sim/_options.py", "idapbc/numeric/_codegen.py", "idapbc/model/_distribution.py"} <= rel
    assert (
        "idapbc/sim/_kernel_cache.py" not in rel and "idapbc/sim/_native.py" not in rel and "idapbc/sim/_warmup.py" not in rel
    )  # no kernel code there
    assert _warmup.kernel_stamp("run").name.startswith("idapbc_kernel_run_")
    assert _warmup.kernel_stamp("run") != _warmup.kernel_stamp("all")


def test_a_changed_digest_removes_the_kernel_files_once_and_keeps_the_others(tmp_path):
    fake = [SimpleNamespace(stats=SimpleNamespace(cache_path=str(tmp_path)))]
    names = [
        "_scalar.run_one-40.py311.nbi",
        "_scalar.run_one-40.py311.1.nbc",
        "_dop853.stages853-47.py311.nbi",
        "_scalarx.f-1.py311.nbi",
        "other.g-3.py311.nbi",
        "_scalar.notes.txt",
    ]
    for name in names:
        (tmp_path / name).write_bytes(b"x")
    stems = ["_scalar", "_dop853"]
    removed = KC.drop_stale(fake, "aaaa", stems)
    assert sorted(p.name for p in removed) == sorted(names[:3])
    assert sorted(p.name for p in tmp_path.iterdir() if p.suffix != ".lock") == sorted([KC.DIGEST_FILE, *names[3:]])
    assert (tmp_path / KC.DIGEST_FILE).read_text() == "aaaa\n"
    (tmp_path / names[0]).write_bytes(b"y")  # written again by numba under the same digest: kept
    assert KC.drop_stale(fake, "aaaa", stems) == [] and (tmp_path / names[0]).is_file()
    assert [p.name for p in KC.drop_stale(fake, "bbbb", stems)] == [names[0]]
    # functions without numba's cache (plain Python under NUMBA_DISABLE_JIT=1): nothing to check
    assert KC.drop_stale([lambda x: x, SimpleNamespace(stats=SimpleNamespace(cache_path=None))], "c", stems) == []


_CALLEE = "import numba\n\n\n@numba.njit(cache=True)\ndef f(x):\n    return x + {add}\n"
_CALLER = "import numba\nfrom callee import f\n\n\n@numba.njit(cache=True)\ndef g(x):\n    return 2.0 * f(x)\n"
_DRIVER = textwrap.dedent("""
    import hashlib, json, sys
    from pathlib import Path
    import callee, caller
    removed = []
    if sys.argv[1] == "checked":
        from idapbc.sim._kernel_cache import drop_stale
        digest = hashlib.sha256(Path("callee.py").read_bytes() + Path("caller.py").read_bytes()).hexdigest()
        removed = drop_stale([caller.g, callee.f], digest, ["callee", "caller"])
    value = caller.g(1.0)
    stats = caller.g.stats
    print(json.dumps({"value": value, "hits": sum(stats.cache_hits.values()),
                      "compiled": sum(stats.cache_misses.values()), "removed": len(removed)}))
""")


def test_a_caller_is_compiled_again_when_its_callees_module_changes(tmp_path):
    (tmp_path / "callee.py").write_text(_CALLEE.format(add="1.0"))
    (tmp_path / "caller.py").write_text(_CALLER)
    (tmp_path / "driver.py").write_text(_DRIVER)
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba"), "PYTHONPATH": os.pathsep.join([str(tmp_path), str(SRC)])}

    def run(mode: str) -> dict:
        done = subprocess.run(
            [sys.executable, "driver.py", mode], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120, check=False
        )
        assert done.returncode == 0, done.stderr
        return json.loads(done.stdout)

    first = run("checked")
    assert first == {"value": 4.0, "hits": 0, "compiled": 1, "removed": 0}
    (tmp_path / "callee.py").write_text(_CALLEE.format(add="2.0"))
    # numba alone: the caller's cache (keyed on caller.py, unchanged) still holds the old callee's code
    assert run("plain") == {"value": 4.0, "hits": 1, "compiled": 0, "removed": 0}
    fresh = run("checked")
    assert fresh["value"] == 6.0 and fresh["compiled"] == 1 and fresh["hits"] == 0 and fresh["removed"] >= 2
    assert run("checked") == {"value": 6.0, "hits": 1, "compiled": 0, "removed": 0}  # unchanged: loaded
