"""Cell variants: the base cell's YAML with some keys replaced, as cell files of their own.

A variant (:func:`variant_yaml`) is written as a cell file so that any variant replans alone
(``robotpolish plan OUT/cells/v003.yaml``); relative file paths of the base cell (meshes, carrier
files, a robot definition file) are made absolute (:func:`cell_data`). While a study plans its
variants they wait in a temporary folder (:func:`variant_folder`); the study's result writes them
into its output folder.
"""

from __future__ import annotations

import contextlib
import copy
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Iterator

import yaml

from robotpolish.cell.loader import read_yaml
from robotpolish.errors import CellError

#: key paths of a cell file that name files (relative to the cell file's folder)
FILE_KEYS = ("workpiece.surface.file", "carrier.file")


def set_key(data: dict, key: str, value) -> None:
    """Set the dotted ``key`` of ``data`` (``obstacles.0.pose``: list items by index; None removes it)."""
    d: Any = data
    *head, last = key.split(".")
    for h in head:
        d = d[int(h)] if isinstance(d, list) else d.setdefault(h, {})
    if isinstance(d, list):
        d[int(last)] = value
    elif value is None:
        d.pop(last, None)
    else:
        d[last] = value


def get_key(data: dict, key: str):
    """The value at the dotted ``key`` of ``data`` (None when unset)."""
    d: Any = data
    for h in key.split("."):
        if isinstance(d, list):
            d = d[int(h)] if h.isdigit() and int(h) < len(d) else None
        elif isinstance(d, dict):
            d = d.get(h)
        else:
            return None
    return d


def _absolute_files(data: dict, folder: Path) -> None:
    """Make the cell's relative file paths absolute (from ``folder``, the base cell's)."""
    def fix(value):
        if isinstance(value, str) and value and not Path(value).is_absolute():
            return str((folder / value).resolve())
        return value

    for key in FILE_KEYS:
        v = get_key(data, key)
        if isinstance(v, str):
            set_key(data, key, fix(v))
    model = get_key(data, "robot.model")
    if isinstance(model, str) and (model.endswith((".yaml", ".yml")) or "/" in model or "\\" in model):
        set_key(data, "robot.model", fix(model))
    for ob in data.get("obstacles") or []:
        if isinstance(ob, dict) and isinstance(ob.get("file"), str):
            ob["file"] = fix(ob["file"])


def cell_data(path) -> dict:
    """The base cell file's content (the safe loader's), with its file paths made absolute."""
    path = Path(path).resolve()
    data, _ = read_yaml(path)
    if not isinstance(data, dict):
        raise CellError("expected a mapping of cell keys", path)
    data = copy.deepcopy(data)
    _absolute_files(data, path.parent)
    return data


def variant_yaml(base: dict, overrides: dict, *, name: str | None = None, header: str = "") -> str:
    """The YAML text of a cell variant: ``base`` (:func:`cell_data`) with ``overrides``
    (dotted key -> value; None removes a key) replaced, and ``name`` as its name."""
    data = copy.deepcopy(base)
    for key, value in overrides.items():
        set_key(data, key, value)
    if name is not None:
        data["name"] = name
    text = yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=110)
    return "".join(f"# {line}\n" for line in header.splitlines()) + text


@contextlib.contextmanager
def variant_folder(workdir=None) -> Iterator[Path]:
    """A temporary folder for the variant files while they are planned, removed after.

    ``workdir``: the folder to make it in (default: the system's temporary folder); a Ray
    cluster of several machines needs one every node sees at the same path.
    """
    if workdir is not None:
        Path(workdir).mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=".robotpolish-variants-", dir=workdir) as d:
        yield Path(d).resolve()


def relative_error(row: dict, folder: Path) -> None:
    """A row's ``error`` text naming its file in ``folder`` (:func:`variant_folder`) by the path
    relative to the output folder (``cells/v002.yaml``, as the row's ``cell``)."""
    if isinstance(row.get("error"), str):
        row["error"] = row["error"].replace(f"{folder}{os.sep}", "")


def error_in(row: dict, out: Path) -> dict:
    """``row`` with its ``error`` naming its cell file in the output folder ``out``."""
    err, cell = row.get("error"), row.get("cell")
    if not isinstance(err, str) or not isinstance(cell, str):
        return row
    where = str(out / cell)
    return {**row, "error": re.sub(rf"(?<![\w./]){re.escape(cell)}", lambda m: where, err)}
