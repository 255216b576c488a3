"""Carrier toolpath (paper §2, docs/design.md §3): read or generate the points ``M_i`` with tool axes
``V_i``, smooth them with a quintic spline through every point, reparametrise by arc length.

Carrier points are contact points on the workpiece surface (part frame); robotpolish adds the
tool offset ``(r - d0) n`` itself. Imported carriers: a points CSV (rows ``x,y,z,i,j,k``; a blank
line, or a ``pass`` column, starts a new pass) or APT cutter-location data (``GOTO/x,y,z,i,j,k``
records; ``$`` continuation lines, headers and other records tolerated; a ``RAPID`` record or a
``PASS`` comment starts a new pass). Lengths are in the cell's unit.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline

from robotpolish.errors import CellError
from robotpolish.model.surfaces import CarrierPoints

_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
#: arc-length error [m] up to which the table's Hermite interpolation is ``w_of_s`` without a Newton step
HERMITE_TOLERANCE = 1e-12


@dataclass(frozen=True)
class Carrier:
    """A smoothed carrier pass, parametrised by arc length ``s`` [m] on ``[0, length]``.

    ``spline`` is the quintic through every ``M_i`` in its own parameter ``w`` (cumulative chord
    length); ``w_of_s`` inverts the arc length. Tool axes blend linearly between the ``V_i`` at
    the knots (eq. 4) and are renormalised.
    """

    points: np.ndarray  # (k, 3) M_i, part frame [m]
    axes: np.ndarray  # (k, 3) V_i
    normals: np.ndarray  # (k, 3) surface normals at M_i
    knots: np.ndarray  # (k,) spline parameter w at each M_i
    spline: BSpline  # w -> (3,)
    normal_spline: BSpline  # same degree through the normals (renormalised on evaluation)
    s_table: np.ndarray  # (N,) arc length at w_table
    w_table: np.ndarray  # (N,)
    length: float  # [m]
    speed_table: np.ndarray  # (N,) ds/dw at w_table
    hermite_error: float = np.inf  # [m] largest |arc_length(w_of_s(s)) - s| of the table guess, cell middles

    def arc_length(self, w: np.ndarray) -> np.ndarray:
        """Arc length [m] from the start to spline parameter ``w`` (8-point Gauss per table cell)."""
        w = np.asarray(w, dtype=float)
        i = np.clip(np.searchsorted(self.w_table, w) - 1, 0, len(self.w_table) - 2)
        a = self.w_table[i]
        half = 0.5 * (w - a)
        x = a[..., None] + half[..., None] * (_GL_X + 1)
        speed = np.linalg.norm(self.spline(x, 1), axis=-1)
        return self.s_table[i] + half * (speed @ _GL_W)

    def _hermite(self, s: np.ndarray) -> np.ndarray:
        """Cubic Hermite interpolation of ``w(s)`` on the table (``dw/ds = 1/speed`` at its nodes)."""
        st, wt = self.s_table, self.w_table
        i = np.clip(np.searchsorted(st, s, side="right") - 1, 0, len(st) - 2)
        hs = st[i + 1] - st[i]
        x = (s - st[i]) / np.where(hs > 0, hs, 1.0)
        d0, d1 = hs / self.speed_table[i], hs / self.speed_table[i + 1]
        x2, x3 = x * x, x * x * x
        w = ((2 * x3 - 3 * x2 + 1) * wt[i] + (x3 - 2 * x2 + x) * d0 + (3 * x2 - 2 * x3) * wt[i + 1]
             + (x3 - x2) * d1)
        return np.clip(w, self.knots[0], self.knots[-1])

    def w_of_s(self, s: np.ndarray) -> np.ndarray:
        """Spline parameter at arc length ``s`` [m].

        The cubic Hermite interpolation on the arc-length table; where its error, measured at the
        middle of every table cell when the carrier is smoothed (``hermite_error``), exceeds
        ``HERMITE_TOLERANCE``, one Newton step on the Gauss arc length follows, which squares it.
        """
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        w = self._hermite(s)
        if self.hermite_error <= HERMITE_TOLERANCE:
            return w
        speed = np.linalg.norm(self.spline(w, 1), axis=-1)
        return np.clip(w - (self.arc_length(w) - s) / speed, self.knots[0], self.knots[-1])

    def evaluate(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Point (n, 3) [m], unit tangent, blended unit tool axis and unit normal at arc length ``s``."""
        w = self.w_of_s(s)
        p = self.spline(w)
        t = self.spline(w, 1)
        t /= np.linalg.norm(t, axis=-1, keepdims=True)
        i = np.clip(np.searchsorted(self.knots, w, side="right") - 1, 0, len(self.knots) - 2)
        f = ((w - self.knots[i]) / (self.knots[i + 1] - self.knots[i]))[..., None]
        v = (1 - f) * self.axes[i] + f * self.axes[i + 1]
        v /= np.linalg.norm(v, axis=-1, keepdims=True)
        n = self.normal_spline(w)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        return p, t, v, n


def smooth(raw: CarrierPoints, normals: np.ndarray, table_per_knot: int = 4) -> Carrier:
    """Quintic spline through every ``M_i`` (C4 inside, so slope and curvature continuous at the
    knots), parametrised by cumulative chord length, with an arc-length table for inversion.

    Fewer than 6 points give the highest degree they allow (a line for 2 points).
    """
    P = np.asarray(raw.points, dtype=float)
    V = np.asarray(raw.axes, dtype=float)
    Nrm = np.asarray(normals, dtype=float)
    chord = np.linalg.norm(np.diff(P, axis=0), axis=1)
    keep = np.concatenate([[True], chord > 1e-9])  # drop repeated points
    P, V, Nrm = P[keep], V[keep], Nrm[keep]
    if len(P) < 2:
        raise CellError("a carrier pass needs at least two distinct points", key="carrier")
    w = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])
    k = min(5, len(P) - 1)
    spline = make_interp_spline(w, P, k=k)
    nspline = make_interp_spline(w, Nrm, k=k)
    wt = np.interp(np.linspace(0, len(w) - 1, (len(w) - 1) * table_per_knot + 1), np.arange(len(w)), w)
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    # cumulative arc length over the table, each cell by 8-point Gauss-Legendre
    a, b = wt[:-1], wt[1:]
    x = a[:, None] + 0.5 * (b - a)[:, None] * (_GL_X + 1)
    seg = 0.5 * (b - a) * (np.linalg.norm(spline(x, 1), axis=-1) @ _GL_W)
    st = np.concatenate([[0.0], np.cumsum(seg)])
    speed = np.linalg.norm(spline(wt, 1), axis=-1)
    c = Carrier(P, V, Nrm, w, spline, nspline, st, wt, float(st[-1]), speed)
    mid = 0.5 * (st[1:] + st[:-1])
    err = float(np.abs(c.arc_length(c._hermite(mid)) - mid).max())
    return replace(c, hermite_error=err)


# ------------------------------------------------------------------ imports


class _Passes:
    """The passes read so far: lists of ``(values, line number)`` rows."""

    def __init__(self) -> None:
        self.passes: list[list[tuple[list[float], int]]] = []
        self.rows: list[tuple[list[float], int]] = []

    def cut(self) -> None:
        """End the current pass (if it has rows)."""
        if self.rows:
            self.passes.append(self.rows)
            self.rows = []

    def done(self) -> list[list[tuple[list[float], int]]]:
        self.cut()
        return self.passes


def _read_text(path: Path, not_text: str, errors: str | None = None) -> str:
    """The text of ``path``; CellError when it cannot be read (``not_text``: when it is not text)."""
    try:
        return Path(path).read_text(errors=errors)
    except UnicodeDecodeError:
        raise CellError(not_text, path) from None
    except OSError as exc:
        raise CellError(f"cannot read: {exc.strerror or exc}", path) from None


def _numbers(cells: list[str]) -> list[float] | None:
    """The CSV cells as numbers (empty cells left out), or None when one is not a number."""
    try:
        return [float(c) for c in cells if c != ""]
    except ValueError:
        return None


def read_points_csv(path: Path, scale: float) -> list[CarrierPoints]:
    """Carrier passes from a CSV of ``x,y,z,i,j,k`` rows (optional header; blank line = new pass)."""
    acc = _Passes()
    has_pass = None
    last_pass = None
    text = _read_text(path, "not a text file (expected CSV rows x,y,z,i,j,k)")
    for no, row in enumerate(csv.reader(text.splitlines()), 1):
        cells = [c.strip() for c in row]
        if not any(cells):
            acc.cut()
            continue
        if cells[0].startswith("#"):
            continue
        vals = _numbers(cells)
        if vals is None:
            if no == 1 or not acc.passes and not acc.rows:
                has_pass = [c.lower() for c in cells][:1] == ["pass"]
                continue  # header
            raise CellError(f"expected numbers x,y,z,i,j,k, got {','.join(cells)!r}", path, line=no)
        if has_pass:
            p, vals = vals[0], vals[1:]
            if last_pass is not None and p != last_pass:
                acc.cut()
            last_pass = p
        if len(vals) != 6:
            raise CellError(f"expected 6 values x,y,z,i,j,k, got {len(vals)}", path, line=no)
        if not all(np.isfinite(vals)):
            raise CellError(f"expected finite numbers x,y,z,i,j,k, got {','.join(cells)!r}", path, line=no)
        acc.rows.append((vals, no))
    return _to_carriers(acc.done(), scale, path)


_GOTO = re.compile(r"^\s*GOTO\s*/\s*(.*)$", re.IGNORECASE)


def _cl_records(text: str) -> Iterator[tuple[str | None, int]]:
    """The records of CL data, continuation lines (``$`` at the end) joined, with their first
    line number; a ``$$ PASS`` comment as ``(None, line)``; other comments and empty records
    left out."""
    record, start = "", 0
    for no, line in enumerate(text.splitlines(), 1):
        stripped = line.strip()
        if not record and stripped.startswith("$$"):
            if stripped[2:].strip().upper().startswith("PASS"):
                yield None, no
            continue
        if not record:
            start = no
        if stripped.endswith("$") and not stripped.endswith("$$"):
            record += stripped[:-1]
            continue
        record += stripped
        rec, record = record, ""
        if rec:
            yield rec, start


def _goto_values(rec: str, body: str, path: Path, start: int) -> list[float]:
    """``x,y,z,i,j,k`` of a ``GOTO`` record (``body``: what follows ``GOTO/``)."""
    try:
        vals = [float(x) for x in body.split(",") if x.strip()]
    except ValueError:
        raise CellError(f"malformed GOTO record {rec!r}", path, line=start) from None
    if len(vals) < 6:
        raise CellError(f"GOTO record needs x,y,z,i,j,k (5-axis CL data), got {len(vals)} values",
                        path, line=start)
    if not all(np.isfinite(vals[:6])):
        raise CellError(f"GOTO record with a value that is not a finite number: {rec!r}", path, line=start)
    return vals[:6]


def read_cldata(path: Path, scale: float) -> list[CarrierPoints]:
    """Carrier passes from APT cutter-location data: ``GOTO/x,y,z,i,j,k`` records.

    ``$`` at the end of a line continues the record on the next line. Other records (``PARTNO``,
    ``UNITS``, ``CUTTER``, ``FEDRAT``, ``MULTAX``, ``FINI`` ...) and ``$$`` comments are ignored; a
    ``RAPID`` record or a ``$$ PASS`` comment ends the current pass.
    """
    text = _read_text(path, "not a text file (expected CL data)", errors="replace")
    acc = _Passes()
    for rec, start in _cl_records(text):
        if rec is None or re.split(r"[/\s]", rec, maxsplit=1)[0].upper() == "RAPID":
            acc.cut()
            continue
        m = _GOTO.match(rec)
        if m:
            acc.rows.append((_goto_values(rec, m.group(1), path, start), start))
    return _to_carriers(acc.done(), scale, path)


def _to_carriers(passes, scale, path) -> list[CarrierPoints]:
    if not passes:
        raise CellError("no carrier points found", path)
    out = []
    for k, rows in enumerate(passes):
        a = np.array([r for r, _ in rows], dtype=float)
        lines = [no for _, no in rows]
        keep = np.r_[True, np.any(np.abs(np.diff(a[:, :3], axis=0)) > 0, axis=1)]  # repeated points: once
        if keep.sum() < 2:
            raise CellError(f"pass {k} (lines {lines[0]}-{lines[-1]}) has a single distinct point; a pass needs at "
                            "least two", path, line=lines[0])
        a, lines = a[keep], [n for n, kept in zip(lines, keep) if kept]
        ax = a[:, 3:6]
        norm = np.linalg.norm(ax, axis=1)
        if np.any(norm < 1e-9):
            i = int(np.argmax(norm < 1e-9))
            raise CellError(f"pass {k} has a zero tool axis (i,j,k)", path, line=lines[i])
        out.append(CarrierPoints(a[:, :3] * scale, ax / norm[:, None]))
    return out
