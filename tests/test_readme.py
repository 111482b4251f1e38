"""The README stands alone (a clone has no ../shared) and its [system] example is a working file."""

import re
from pathlib import Path

from idapbc.model import load_model_file

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def test_readme_points_at_no_file_outside_the_repository():
    assert "../" not in README


def test_readme_system_example_loads(tmp_path):
    block = next(b for b in re.findall(r"```toml\n(.*?)```", README, flags=re.S) if b.startswith("[system]"))
    f = tmp_path / "slider3.toml"
    f.write_text(block)
    m = load_model_file(f)
    assert m.n == 3 and m.m == 2 and m.underactuation == 1
