"""The kernel's sources, their digest, and numba's on-disk cache of the kernel kept in step with them.

numba keys a cached function on its own source file only: a caller (``run_one`` in ``_kernel/_scalar.py``)
cached with its callees' machine code inside is loaded again after a callee's module (``_kernel/_dop853.py``)
changed, so an edited or pulled kernel would run the old code.  :func:`drop_stale` keeps a digest of every source
the kernel's machine code is built from (:func:`kernel_digest`) beside numba's cache files; when the sources
differ from the digest's, it removes the kernel's cache files first (numba then compiles afresh and writes them
again).  It runs once per process, before the kernel's first compile or load (:func:`idapbc.sim._kernel.ready`).

The sources (:func:`kernel_sources`) are the modules of ``sim/_kernel`` and every idapbc module they import names
from (a package's re-export followed to the module that defines the name): numba freezes the values of the
globals a kernel function reads (``W_HELD``, the Butcher tableaux) into its machine code.
"""

from __future__ import annotations

import hashlib
import re
import sys
from collections.abc import Iterable
from functools import cache
from importlib import metadata
from pathlib import Path
from typing import Any

from idapbc._io import atomic_write_bytes

__all__ = ["DIGEST_FILE", "drop_stale", "fresh", "kernel_digest", "kernel_sources", "kernel_stems"]

_ROOT = Path(__file__).resolve().parents[2]  # the directory holding the idapbc package
_KERNEL = Path(__file__).resolve().parent / "_kernel"
DIGEST_FILE = "idapbc_kernel.digest"  # beside numba's index (.nbi) and data (.nbc) files of the kernel


def _module_file(module: str, root: Path) -> Path | None:
    base = root.joinpath(*module.split("."))
    if base.with_suffix(".py").is_file():
        return base.with_suffix(".py")
    if (base / "__init__.py").is_file():
        return base / "__init__.py"
    return None


_FROM = re.compile(rb"^[ \t]*from[ \t]+(idapbc(?:\.\w+)*)[ \t]+import[ \t]+(\([^)]*\)|[^\n]*)", re.M)
_IMPORT = re.compile(rb"^[ \t]*import[ \t]+(idapbc(?:\.\w+)+)", re.M)


def _imported(path: Path) -> list[tuple[str, tuple[str, ...]]]:
    """``(module, names)`` of each absolute ``idapbc`` import in ``path`` (indented ones inside functions too; a
    scan of the import statements, not a parse of the whole file)."""
    text = path.read_bytes()
    out: list[tuple[str, tuple[str, ...]]] = []
    for match in _FROM.finditer(text):
        body = re.sub(rb"#[^\n]*", b"", match.group(2)).strip(b"() \t\r\n\\")
        names = [part.split()[0] for part in body.replace(b"\\\n", b" ").split(b",") if part.strip()]
        out.append((match.group(1).decode(), tuple(n.decode() for n in names)))
    out += [(match.group(1).decode(), ()) for match in _IMPORT.finditer(text)]
    return out


def _defining(module: str, name: str, root: Path, seen: set[tuple[str, str]]) -> list[Path]:
    """The files that ``from module import name`` reads: the module's, and the one a re-export leads to."""
    if (module, name) in seen:
        return []
    seen.add((module, name))
    sub = _module_file(f"{module}.{name}", root)  # from a package import a module
    if sub is not None:
        return [sub]
    path = _module_file(module, root)
    if path is None:
        return []
    files = [path]
    if path.name == "__init__.py":
        for source, names in _imported(path):
            if name in names:
                files += _defining(source, name, root, seen)
    return files


def kernel_sources(root: Path | None = None) -> list[Path]:
    """Every source the kernel's machine code is built from (sorted): ``sim/_kernel/*.py`` and the idapbc modules
    they import names from."""
    root = _ROOT if root is None else Path(root)
    kernel = root / "idapbc" / "sim" / "_kernel"
    own = sorted(kernel.glob("*.py"))
    files = set(own)
    seen: set[tuple[str, str]] = set()
    for path in own:
        for module, names in _imported(path):
            for name in names or ("",):
                found = _defining(module, name, root, seen) if name else [_module_file(module, root)]
                files.update(f for f in found if f is not None)
    files.discard(root / "idapbc" / "sim" / "_kernel_cache.py")  # this module: no kernel code
    return sorted(files)


@cache
def kernel_digest() -> str:
    """A digest of :func:`kernel_sources` (their paths and bytes) and the numba and Python versions."""
    try:
        numba = metadata.version("numba")
    except metadata.PackageNotFoundError:  # pragma: no cover - numba is a dependency
        numba = "?"
    parts = [numba.encode(), sys.version.encode()]
    for source in kernel_sources():
        parts += [str(source).encode(), source.read_bytes()]
    return hashlib.sha256(b"\x00".join(parts)).hexdigest()[:16]


def _locked(directory: Path) -> Any:
    """An exclusive lock on ``directory`` held while the returned file is open (POSIX ``flock``; none elsewhere):
    two processes never both remove and rewrite the cache."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    fh = open(directory / (DIGEST_FILE + ".lock"), "a+b")  # noqa: SIM115 - closed by the caller
    fcntl.flock(fh, fcntl.LOCK_EX)
    return fh


def drop_stale(dispatchers: Iterable[Any], digest: str, stems: Iterable[str]) -> list[Path]:
    """Remove numba's cache files of the modules ``stems`` (file names without ``.py``) from the cache directories
    of ``dispatchers`` (numba dispatchers with ``cache=True``) unless the digest beside them is ``digest``; then
    write ``digest`` there.  Returns the files removed.

    The check and the removal hold a lock on the directory and the digest is written atomically, so processes
    starting together (pytest-xdist's workers, ``idapbc warmup``'s) remove the files at most once; a process that
    finds a file gone compiles (numba treats a missing cache file as a miss)."""
    prefixes = tuple(f"{stem}." for stem in stems)
    paths = {getattr(getattr(d, "stats", None), "cache_path", None) for d in dispatchers}
    directories = sorted(Path(p) for p in paths if p)  # none without numba's cache (NUMBA_DISABLE_JIT, cache off)
    removed: list[Path] = []
    for directory in directories:
        target = directory / DIGEST_FILE
        try:
            if target.read_text().strip() == digest:
                continue
        except OSError:
            pass
        lock = None
        try:
            directory.mkdir(parents=True, exist_ok=True)
            lock = _locked(directory)
        except OSError:
            continue  # a cache numba cannot write either: nothing of ours is there
        try:
            try:
                if target.read_text().strip() == digest:  # another process has just done it
                    continue
            except OSError:
                pass
            for path in sorted(directory.iterdir()):
                if path.suffix in (".nbi", ".nbc") and path.name.startswith(prefixes):
                    try:
                        path.unlink()
                        removed.append(path)
                    except FileNotFoundError:
                        pass
            atomic_write_bytes(target, lambda fh: fh.write(f"{digest}\n".encode()))
        except OSError:
            pass  # read-only: numba's own staleness check is all there is
        finally:
            if lock is not None:
                lock.close()
    return removed


def kernel_stems() -> list[str]:
    """The kernel's module names (``_scalar``, ``_dop853``, ...): the prefixes of its cache files."""
    return sorted(p.stem for p in _KERNEL.glob("*.py") if p.stem != "__init__")


def fresh(dispatchers: Iterable[Any]) -> list[Path]:
    """:func:`drop_stale` of the kernel: its dispatchers, :func:`kernel_digest`, its modules."""
    return drop_stale(dispatchers, kernel_digest(), kernel_stems())
