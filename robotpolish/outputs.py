"""Output folders that appear complete or not at all, and the plain-text outputs."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from .errors import RobotpolishError
from .toolpath import Toolpath


@contextlib.contextmanager
def output_dir(out: Path):
    """Yield a temporary folder beside ``out``; on success it replaces ``out`` whole.

    On any exception the temporary folder is removed and ``out`` is left as it was, so a
    folder that looks complete always is.
    """
    out = Path(out).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists() and not out.is_dir():
        raise RobotpolishError(f"{out}: exists and is not a folder")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    tmp.chmod(0o755)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():
        old = out.parent / f".{out.name}.old.{os.getpid()}"
        out.rename(old)
    tmp.rename(out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def write_toolpath_csv(path: Path, toolpath: Toolpath) -> None:
    """``toolpath.csv``: header ``pass,u,x,y,z,ax,ay,az``; TCP [m] and unit tool axis, world frame."""
    blocks = [np.column_stack([np.full(len(p), p.index), p.u, p.positions, p.axes]) for p in toolpath.passes]
    data = np.concatenate(blocks)
    from .exporters._common import format_rows

    path.write_text("pass,u,x,y,z,ax,ay,az\n" + format_rows("%d,%.6f" + ",%.9f" * 6 + "\n", data))


def read_toolpath_csv(path: Path) -> dict:
    """Read ``toolpath.csv`` back: arrays ``pass``, ``u``, ``positions`` (n, 3), ``axes`` (n, 3)."""
    a = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {"pass": a[:, 0].astype(int), "u": a[:, 1], "positions": a[:, 2:5], "axes": a[:, 5:8]}
