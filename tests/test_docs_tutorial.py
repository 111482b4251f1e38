"""docs/tutorial.rst works as written: its files, commands and Python blocks run in order in one empty directory.

Each ``.. code-block::`` of the tutorial is taken in document order: a TOML or C block with a ``:caption:`` is
written to the file its caption names; a ``bash`` block's lines run (``idapbc ...`` through the CLI's entry point,
verbatim, with the exit status its comment gives, as tests/test_readme.py runs the README's; ``cc ...`` and
``./program`` as processes); a ``python`` block runs in a fresh namespace.  The C program the tutorial compiles
must print the torque its Python block computed with ``sc.controller.evaluate``.
"""

import json
import os
import re
import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from test_readme import _split_comment, expected_status

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = (ROOT / "docs" / "tutorial.rst").read_text()
BLOCK = re.compile(r"^\.\. code-block:: (\w+)\n((?:   :\w+:.*\n)*)\n((?:(?:   .*)?\n)+)", flags=re.M)


def tutorial_blocks():
    """``(line number, language, caption or None, body)`` of every code block of the tutorial, in order."""
    out = []
    for m in BLOCK.finditer(TUTORIAL):
        options = dict(re.findall(r"^   :(\w+):\s*(.*)$", m.group(2), flags=re.M))
        body = "\n".join(line[3:] for line in m.group(3).splitlines()).strip("\n") + "\n"
        out.append((TUTORIAL.count("\n", 0, m.start(3)) + 1, m.group(1), options.get("caption"), body))
    return out


BLOCKS = tutorial_blocks()


def bash_lines(body):
    """``(command, comment)`` of a bash block's lines (a ``\\`` continuation joined)."""
    out, pending = [], ""
    for line in body.splitlines():
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        command, comment = _split_comment(pending + line)
        pending = ""
        if command:
            out.append((command, comment))
    return out


def _c_compiler():
    return shutil.which("cc") or (os.environ.get("CC") and shutil.which(os.environ["CC"])) or shutil.which("gcc")


def test_the_tutorial_has_the_steps_from_toml_to_c():
    langs = [lang for _, lang, _, _ in BLOCKS]
    assert set(langs) == {"toml", "python", "bash", "c"}, langs  # a new kind of block needs a way to run it here
    files = {caption: lang for _, lang, caption, _ in BLOCKS if caption}
    assert all(caption for _, lang, caption, _ in BLOCKS if lang in ("toml", "c")), "every file block names its file"
    system = next(body for _, _, caption, body in BLOCKS if caption == "arm.toml")
    assert system.startswith("[system]") and files["arm-study.toml"] == "toml"
    commands = [c for _, lang, _, body in BLOCKS if lang == "bash" for c, _ in bash_lines(body)]
    verbs = [shlex.split(c)[1] for c in commands if c.startswith("idapbc ")]
    assert {"design", "run", "bounds", "export"} <= set(verbs)
    assert any(c.startswith("idapbc export") and "--lang c" in c for c in commands)
    assert all(c.startswith(("idapbc ", "cc ", "./")) for c in commands), commands  # the kinds run below


def test_the_tutorial_runs_in_order(tmp_path, monkeypatch, capsys):
    from idapbc.cli import main

    monkeypatch.chdir(tmp_path)
    compiler = _c_compiler()
    namespace_u = None  # the torque the Python block printed
    skipped, ran = [], []
    for lineno, lang, caption, body in BLOCKS:
        where = f"docs/tutorial.rst:{lineno}"
        if caption:
            path = tmp_path / caption
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(body)
        elif lang == "python":
            ns = {"__name__": "__tutorial__"}
            exec(compile(body, where, "exec"), ns)  # noqa: S102
            if "u" in ns:
                namespace_u = np.asarray(ns["u"], dtype=float)
        elif lang == "bash":
            for command, comment in bash_lines(body):
                argv = shlex.split(command)
                ran.append(command)
                if argv[0] == "idapbc":
                    code = main(argv[1:])
                    out, err = capsys.readouterr()
                    want = expected_status(comment)
                    assert code == want, f"{where}: `{command}` exited {code}, the tutorial implies {want}\n{err[-3000:]}"
                    assert "Traceback" not in err
                    if "--json" in argv:
                        json.loads(out)
                elif compiler is None:
                    skipped.append(command)
                elif argv[0] == "cc":
                    res = subprocess.run([compiler, *argv[1:]], capture_output=True, text=True, timeout=300)
                    assert res.returncode == 0, f"{where}: `{command}` failed:\n{res.stderr}"
                else:  # ./program: the compiled law prints the torque the Python block computed
                    res = subprocess.run(argv, capture_output=True, text=True, timeout=60)
                    assert res.returncode == 0, f"{where}: `{command}` failed:\n{res.stderr}"
                    got = np.array([float(v) for v in res.stdout.split()])
                    assert namespace_u is not None and got.shape == namespace_u.shape
                    assert np.allclose(got, namespace_u, rtol=1e-9, atol=1e-9), (got, namespace_u)
        else:
            pytest.fail(f"{where}: a {lang} block without a caption: the test does not know what to do with it")
    assert len(ran) == 8 and sum(lang == "python" for _, lang, _, _ in BLOCKS) == 2, ran
    # what the tutorial says the commands wrote
    assert json.loads((tmp_path / "results/arm/report.json").read_text())
    assert {"idapbc_law.h", "idapbc_law.c"} <= {p.name for p in (tmp_path / "build/arm").iterdir()}
    assert (tmp_path / "arm-run.npz").stat().st_size > 0
    if skipped:
        pytest.skip(f"no C compiler (cc, $CC or gcc) on PATH: not run: {skipped}")
