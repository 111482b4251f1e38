"""Models from user files: dispatch on the file's top-level table.

Loaders are registered per table name (``[robot]`` for cable robots,
``[system]`` for mechanical systems from expressions, ...) with
:func:`register_model_file`; each takes ``(data, path)`` and returns a model.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from idapbc._io import read_toml
from idapbc.errors import ModelError
from idapbc.model._mechanical import MechanicalModel

__all__ = ["MODEL_FILE_LOADERS", "load_model_file", "register_model_file"]

Loader = Callable[[Mapping[str, Any], Path], Any]
MODEL_FILE_LOADERS: dict[str, Loader] = {}


def register_model_file(table: str) -> Callable[[Loader], Loader]:
    def deco(fn: Loader) -> Loader:
        MODEL_FILE_LOADERS[table] = fn
        return fn

    return deco


def load_model_file(path: str | Path) -> MechanicalModel:
    """Load a model file (TOML); the top-level table selects the loader."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} does not exist")
    data = read_toml(path, str(path), ModelError)
    kinds = [k for k in data if k in MODEL_FILE_LOADERS]
    if len(kinds) != 1:
        raise ModelError(f"{path}: expected exactly one of the tables {sorted(f'[{k}]' for k in MODEL_FILE_LOADERS)}, "
                         f"found {sorted(data)}")
    return MODEL_FILE_LOADERS[kinds[0]](data, path)
