"""The comparison table of several analyses (``robotpolish compare``): one row per variant, the
uniformity, wear and cycle-time figures side by side.

Units: as the report's metrics (:mod:`robotpolish.analysis.summary`); the table prints them in
the units of its headers.
"""

from __future__ import annotations

import numpy as np

from robotpolish.analysis.summary import Analysis

__all__ = ["COMPARE_COLUMNS", "compare_table", "analysis_row"]

#: columns of :func:`compare_table`: (key, header, format, scale)
COMPARE_COLUMNS = (
    ("tool_form_cv", "tool form CV", "{:.3f}", 1.0),
    ("cycle_time_s", "cycle [s]", "{:.1f}", 1.0),
    ("time_proportionality_error", "u∝t err [%]", "{:.2f}", 100.0),
    ("wear_outer_share", "outer 10 %", "{:.3f}", 1.0),
    ("wear_cv", "wear CV (point)", "{:.3f}", 1.0),
    ("coverage_cv", "cover CV", "{:.3f}", 1.0),
    ("removal_cv", "removal CV", "{:.3f}", 1.0),
    ("corner_radius_mm", "corner [mm]", "{:.2f}", 1.0),
    ("min_loop_time_s", "min loop [s]", "{:.3f}", 1.0),
)


def compare_table(rows) -> str:
    """A fixed-width text table, one row per variant (e.g. pattern x ideal/timed).

    Args:
        rows: iterable of mappings with a ``name`` (or ``pattern``) and any of the keys
            ``tool_form_cv`` (the contact model's worn form, :mod:`.form`), ``cycle_time_s``,
            ``time_proportionality_error`` (a fraction; shown in %), ``wear_cv`` (the paper's
            point-contact density),
            ``coverage_cv``, ``removal_cv``, ``wear_outer_share`` (time in the outer 10 % of the stroke),
            ``corner_radius_mm`` (the widest axial rounding), ``min_loop_time_s`` (the minimum feasible
            loop time). With several loop times per pattern this is the rounding–uniformity–cycle-time
            table.
            Missing or non-finite values print as ``-``.
    """
    rows = list(rows)
    head = ["variant"] + [c[1] for c in COMPARE_COLUMNS]
    body = []
    for r in rows:
        name = str(r.get("name", r.get("pattern", "?")))
        cells = [name]
        for key, _, fmt, scale in COMPARE_COLUMNS:
            v = r.get(key)
            ok = isinstance(v, (int, float, np.floating)) and np.isfinite(v)
            cells.append(fmt.format(float(v) * scale) if ok else "-")
        body.append(cells)
    widths = [max(len(x[i]) for x in [head] + body) for i in range(len(head))]
    line = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, widths)))
    out = [line(head), "  ".join("-" * w for w in widths)] + [line(b) for b in body]
    return "\n".join(out)


def analysis_row(analysis: Analysis, name: str | None = None, timing: dict | None = None) -> dict:
    """A :func:`compare_table` row from an analysis and optional timing metrics
    (``cycle_time_s``, ``time_proportionality_error``, ``min_loop_time_s``)."""
    row: dict = {"name": name or (f"{analysis.pattern} {analysis.label}".strip())}
    row.update({k: analysis.metrics.get(k) for k in ("tool_form_cv", "wear_outer_share", "wear_cv", "coverage_cv",
                                                       "removal_cv")})
    row.update(timing or {})
    return row
