"""Sphinx configuration of the idapbc documentation (``make docs``: ``sphinx-build -W --keep-going``).

The API reference documents what the public packages export in their ``__all__``, never a private module
directly.  ``.. idapbc-api:: idapbc.model`` (defined below) writes a package's page: a table of every name in its
``__all__`` and then the documentation of each object whose home is that package.  An object exported by several
packages (``idapbc.bounds.Budget`` is ``idapbc.expr.Budget``) is documented once, in the lowest package of the layers
(``docs/layers.md``) that exports it under that name, and linked from the others' tables.

Importing for the documentation runs no numba compilation: the simulation kernel is compiled on a native loop's
first use (``idapbc warmup``), never at import, and nothing here builds a loop.
"""

from __future__ import annotations

import enum
import importlib
import inspect
import re
import sys
from collections.abc import Mapping
from pathlib import Path

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import idapbc  # noqa: E402

project = "idapbc"
author = "the idapbc developers"
copyright = "the idapbc developers, MIT licence"  # noqa: A001
release = version = idapbc.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.napoleon"]
exclude_patterns = ["_build", "layers.md"]  # layers.md is tests/test_layers.py's data, not a page
source_suffix = {".rst": "restructuredtext"}
root_doc = "index"
html_theme = "alabaster"
html_theme_options = {"description": "IDA-PBC for underactuated mechanical systems", "page_width": "1100px"}
html_static_path: list[str] = []
default_role = "code"  # `x` in a docstring is code, as in the README's Markdown

napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True  # defaults as written (DEFAULT_WORK), not their repr
autodoc_inherit_docstrings = False  # a subclass's undocumented override does not repeat the base's text
suppress_warnings: list[str] = []

# The packages of the API reference, lowest layer first (the order decides an object's home when several export it).
PACKAGES = ("idapbc.errors", "idapbc.expr", "idapbc.model", "idapbc.pde", "idapbc.design", "idapbc.numeric",
            "idapbc.bounds", "idapbc.control", "idapbc.sim", "idapbc.viz", "idapbc.scenarios", "idapbc.interop",
            "idapbc.reproduce", "idapbc.errata")

# Public objects of modules other developers are refactoring (their files are not edited for the docs) whose
# docstrings do not build cleanly.  DOCSTRING_FIXES: the documented name -> (text, replacement) applied to its
# docstring's lines for the build (the source is unchanged); SKIP_MEMBERS: "module.qualname" of members left out.
DOCSTRING_FIXES: dict[str, tuple[str, str]] = {
    # its displayed inequality |G^T Md^-1 p|^2 ... is an indented paragraph, read as |substitutions|: a literal block
    "idapbc.control.l2_gain_check": ("(Young, ``0 < k < lambda_min(Kv)``):", "(Young, ``0 < k < lambda_min(Kv)``)::"),
}
SKIP_MEMBERS: set[str] = set()


def _exports(package: str) -> dict[str, object]:
    mod = importlib.import_module(package)
    return {name: getattr(mod, name) for name in getattr(mod, "__all__", ())}


def home(package: str, name: str, obj: object) -> str:
    """The package whose page documents ``obj`` (exported by ``package`` as ``name``)."""
    defined = getattr(obj, "__module__", None) if (inspect.isclass(obj) or inspect.isroutine(obj)) else None
    if isinstance(defined, str) and defined.startswith("idapbc."):
        own = ".".join(defined.split(".")[:2])  # idapbc.expr._interval -> idapbc.expr
        if own in PACKAGES and _exports(own).get(name) is obj:
            return own
    for pkg in PACKAGES:
        if _exports(pkg).get(name, _MISSING) is obj:
            return pkg
    return package


_MISSING = object()


def _summary(obj: object) -> str:
    doc = inspect.getdoc(obj) if (inspect.isclass(obj) or inspect.isroutine(obj) or inspect.ismodule(obj)) else None
    if not doc:
        return _data_text(obj)
    first = doc.strip().split("\n\n")[0].replace("\n", " ")
    if len(first) <= 160:
        return first
    cut = first[:157].rsplit(" ", 1)[0]
    for mark in ("``", "`"):  # a cut inside inline markup would leave it open: cut before its start
        if cut.count(mark) % 2:
            cut = cut[: cut.rindex(mark)].rstrip()
    return cut + " ..."


def _data_text(obj: object) -> str:
    """A one-line description of a data export (a constant has no docstring of its own)."""
    if isinstance(obj, Mapping):
        keys = [repr(k) for k in list(obj)[:8]]
        more = ", ..." if len(obj) > 8 else ""
        return f"``{type(obj).__name__}`` of {len(obj)} entries, keys ``{', '.join(keys)}{more}``"
    if isinstance(obj, tuple | list | frozenset | set):
        text = repr(tuple(obj)) if not isinstance(obj, frozenset | set) else repr(sorted(obj, key=repr))
        if len(text) <= 120:
            return f"``{type(obj).__name__}``: ``{text}``"
        return f"``{type(obj).__name__}`` of {len(obj)} entries"
    if isinstance(obj, str | int | float | bool):
        return f"``{obj!r}``"
    return f"``{type(obj).__name__}``"


def _kind(obj: object) -> str:
    if inspect.ismodule(obj):
        return "module"
    if inspect.isclass(obj):
        return "exception" if issubclass(obj, BaseException) else "class"
    if inspect.isroutine(obj):
        return "function"
    return "data"


class ApiDirective(SphinxDirective):
    """``.. idapbc-api:: PACKAGE``: the package's docstring, a table of its ``__all__``, its own objects."""

    required_arguments = 1
    has_content = False

    def run(self) -> list[nodes.Node]:
        package = self.arguments[0]
        mod = importlib.import_module(package)
        names = list(getattr(mod, "__all__", ()))
        self.env.note_dependency(inspect.getsourcefile(mod) or "")
        lines = [f".. automodule:: {package}", "   :no-members:", ""]
        if names:
            lines += [".. list-table::", "   :header-rows: 1", "   :widths: 25 10 65", "",
                      "   * - name", "     - kind", "     - summary"]
            for name in names:
                obj = getattr(mod, name)
                where = package if package == "idapbc" and inspect.ismodule(obj) else home(package, name, obj)
                kind = _kind(obj)
                if kind == "module":
                    link = f":py:mod:`{name} <{obj.__name__}>`"
                else:
                    link = f":py:obj:`{name} <{where}.{name}>`"
                note = "" if where == package else f" (documented in :py:mod:`{where}`)"
                lines += [f"   * - {link}", f"     - {kind}", f"     - {_summary(obj)}{note}"]
            lines.append("")
        if package != "idapbc":
            for name in names:
                obj = getattr(mod, name)
                if home(package, name, obj) == package:
                    lines += self._entry(package, name, obj)
        content = StringList(lines, source=f"<idapbc-api {package}>")
        node = nodes.container()
        nested_parse_with_titles(self.state, content, node)
        return node.children

    @staticmethod
    def _entry(package: str, name: str, obj: object) -> list[str]:
        full = f"{package}.{name}"
        kind = _kind(obj)
        if kind == "exception":
            return [f".. autoexception:: {full}", "   :members:", "   :show-inheritance:", ""]
        if kind == "class":
            opts = ["   :members:", "   :show-inheritance:"]
            if issubclass(obj, enum.Enum):
                opts.append("   :undoc-members:")
            return [f".. autoclass:: {full}", *opts, ""]
        if kind == "function":
            return [f".. autofunction:: {full}", ""]
        return [f".. py:data:: {name}", f"   :module: {package}", "", f"   {_data_text(obj)}", ""]


def _skip(app, what, name, obj, skip, options):  # noqa: ARG001
    qual = getattr(obj, "__qualname__", None)
    if qual is not None and f"{getattr(obj, '__module__', '')}.{qual}" in SKIP_MEMBERS:
        return True
    return None


# Many docstrings write a parameter as ``name : what it is`` (a description where numpydoc puts a type).  Before
# napoleon reads them, such an entry becomes ``name`` with the description indented under it, so the page shows a
# description, not a "type" sentence.  An entry whose text reads as a type (``str``, ``Sequence[float], optional``,
# ``Trajectory``) is left alone.
_TYPE_WORDS = {"optional", "or", "of", "default", "str", "int", "float", "bool", "dict", "list", "tuple", "sequence",
               "callable", "array_like", "ndarray", "none", "mapping", "iterable", "number", "object", "any", "path",
               "keyword", "only", "set", "frozenset", "bytes", "complex", "real", "positive", "n", "m", "x"}
_ENTRY = re.compile(r"^([A-Za-z_*][\w*]*(?:\s*,\s*[A-Za-z_*][\w*]*)*) : (.+)$")


def _looks_like_type(text: str) -> bool:
    if "``" in text or text.endswith("."):
        return False
    return all(w in _TYPE_WORDS or not w.islower() for w in re.findall(r"[A-Za-z_]+", text))


def _describe_parameters(app, what, name, obj, options, lines):  # noqa: ARG001
    out, section, k = [], None, 0
    while k < len(lines):
        line = lines[k]
        if k + 1 < len(lines) and line.strip() and re.fullmatch(r"-{3,}", lines[k + 1].strip()) and not line.startswith(" "):
            section = line.strip()
            out += [line, lines[k + 1]]
            k += 2
            continue
        m = _ENTRY.match(line) if section in ("Parameters", "Other Parameters") else None
        if m and not _looks_like_type(m.group(2)):
            out += [m.group(1), "    " + m.group(2)]
            k += 1
            while k < len(lines) and lines[k].startswith(" ") and lines[k].strip():  # its continuation lines
                out.append("    " + lines[k].strip())
                k += 1
            continue
        out.append(line)
        k += 1
    lines[:] = out


def _fix_docstring(app, what, name, obj, options, lines):  # noqa: ARG001
    fix = DOCSTRING_FIXES.get(name)
    if fix is not None:
        old, new = fix
        hits = [i for i, line in enumerate(lines) if old in line]
        if len(hits) != 1:  # the docstring changed: the fix is stale, say so rather than build a wrong page
            raise RuntimeError(f"docs/conf.py DOCSTRING_FIXES[{name!r}]: {old!r} found {len(hits)} times; update or drop it")
        lines[hits[0]] = lines[hits[0]].replace(old, new)


def setup(app):
    app.add_directive("idapbc-api", ApiDirective)
    app.connect("autodoc-skip-member", _skip)
    app.connect("autodoc-process-docstring", _fix_docstring, priority=100)  # before napoleon (500)
    app.connect("autodoc-process-docstring", _describe_parameters, priority=200)
    return {"parallel_read_safe": True}
