"""Shared fixtures: the example cells, and small cells written to a temporary folder."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
CELLS = ROOT / "cells"


def write_cell(folder: Path, changes: dict | None = None, base: str = "plate.yaml", name: str = "cell.yaml") -> Path:
    """Copy an example cell into ``folder`` with ``changes`` applied ({"pattern.R": 5, ...};
    a value of ``None`` deletes the key). Relative files are made absolute."""
    data = yaml.safe_load((CELLS / base).read_text())
    surf = data["workpiece"]["surface"]
    if "file" in surf:
        surf["file"] = str((CELLS / surf["file"]).resolve())
    for key, value in (changes or {}).items():
        d = data
        *head, last = key.split(".")
        for h in head:
            d = d.setdefault(h, {})
        if value is None:
            d.pop(last, None)
        else:
            d[last] = value
    path = folder / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.fixture
def cell_file(tmp_path):
    def make(changes=None, base="plate.yaml", name="cell.yaml"):
        return write_cell(tmp_path, changes, base, name)
    return make


def perturbed(motion, seed: int = 0):
    """A :class:`~robotpolish.analysis.ToolMotion` with the robot's kind of error: the TCP off by up to
    0.05 mm, the axis by up to 0.3°."""
    rng = np.random.default_rng(seed)
    P = motion.positions + rng.uniform(-5e-5, 5e-5, motion.positions.shape)
    V = motion.axes + rng.uniform(-5e-3, 5e-3, motion.axes.shape)
    return replace(motion, positions=P, axes=V / np.linalg.norm(V, axis=1, keepdims=True))
