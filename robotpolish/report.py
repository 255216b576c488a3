"""The HTML report a process engineer reads: ``report.html`` and its PNG figures beside it.

:func:`write_report` writes into ``out_dir``:

- ``report.html``: the cell summary, the check results (green / red), the metrics table and
  the figures, as relative ``<img src="...png">`` links (the folder is the unit you copy).
- ``joint_positions.png``: each joint over time [deg] against its limits; ``joint_velocities.png``,
  ``joint_accelerations.png``: every joint's ``|value| / limit`` [%] on one plot against 100 %
  (each joint's own plot [deg/s, deg/s^2] when no limits are given); link moves shaded grey.
- ``rate.png``: ``du/dt * loop_time`` over the polishing samples (1 = the paper's "u
  proportional to time"), with the ±1 % band.
- extra figures given as ``(title, png_path)`` pairs (wear, covering, removal from the analysis
  module) are copied beside the report when they live elsewhere and embedded after these.

matplotlib is imported lazily with the Agg backend (no display needed).
"""

from __future__ import annotations

import html
import logging
import math
import os
import shutil
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

log = logging.getLogger(__name__)

RATE_BAND = 0.01  # the ±1 % band of the time-proportionality figure
FIGURE_DPI = 100
#: points per plotted series at most: longer series are drawn as their min/max envelope (2 points
#: per bucket, in time order), which keeps every peak; a figure is ~1100 px wide
MAX_PLOT_POINTS = 4000
#: buckets of the upper envelopes in the "% of the limit" plots: ~2 px each, so a joint's line
#: follows its peaks, not each oscillation of the pattern
ENVELOPE_BUCKETS = 400
#: Pillow PNG options: fast zlib level (the figures are flat colours; files ~1.3x larger, encoded ~3x faster)
PNG_OPTIONS = {"compress_level": 1}
LINK_SHADE = "#d9d9d9"


# --------------------------------------------------------------------------- data


def _limit(limits, name: str) -> np.ndarray | None:
    """``limits.<name>`` or ``limits[name]`` as a float array, or None when absent."""
    if limits is None:
        return None
    v = limits.get(name) if isinstance(limits, Mapping) else getattr(limits, name, None)
    return None if v is None else np.asarray(v, dtype=float)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, stop)`` where ``mask`` is True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2].tolist(), d[1::2].tolist()))


def rate_ratio(trajectory, loop_time: float) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], du/dt * loop_time) on the polishing samples; NaN where a pass has one sample.

    Finite differences (``numpy.gradient``, second order inside) within each pass's run of
    samples, never across a link move.
    """
    t, u, pi = np.asarray(trajectory.t, float), np.asarray(trajectory.u, float), np.asarray(trajectory.pass_index)
    out = np.full(len(t), np.nan)
    for a, b in runs(pi >= 0):
        for c, d in _split_runs(pi, a, b):
            if d - c >= 2:
                out[c:d] = np.gradient(u[c:d], t[c:d]) * loop_time
    pol = pi >= 0
    return t[pol], out[pol]


def _split_runs(pass_index: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """Split ``[a, b)`` where the pass number changes (two passes back to back)."""
    cuts = a + 1 + np.flatnonzero(np.diff(pass_index[a:b]) != 0)
    edges = [a, *cuts.tolist(), b]
    return list(zip(edges[:-1], edges[1:]))


# --------------------------------------------------------------------------- figures


def envelope(x: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` reduced to at most about ``max_points`` points for a line plot.

    Each run of finite ``y`` is cut into buckets of consecutive samples; a bucket keeps the
    samples of its minimum and maximum, in their order, and each run keeps its first and last
    sample, so the drawn line reaches every extreme of the data. Runs are separated by one NaN
    (the line breaks where the data has NaN). Short series are returned as they are.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(y)
    if n <= max_points:
        return x, y
    finite = np.isfinite(y)
    rr = runs(finite)
    total = int(finite.sum())
    xs, ys = [], []
    for a, b in rr:
        m = b - a
        nb = max(1, int(max_points * m / max(total, 1)) // 2 - 1)
        if m <= 2 * nb + 2:
            keep = np.arange(a, b)
        else:
            size = -(-m // nb)
            yy = np.pad(y[a:b], (0, nb * size - m), mode="edge").reshape(nb, size)
            lo, hi = yy.argmin(axis=1), yy.argmax(axis=1)
            start = a + np.arange(nb) * size
            first, second = np.minimum(lo, hi), np.maximum(lo, hi)
            keep = np.minimum(np.column_stack([start + first, start + second]).ravel(), b - 1)
            keep = np.unique(np.concatenate([[a], keep, [b - 1]]))
        xs += [x[keep], [np.nan]]
        ys += [y[keep], [np.nan]]
    if not xs:
        return x[:0], y[:0]
    return np.concatenate(xs[:-1]), np.concatenate(ys[:-1])


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def fixed_layout(fig, left=0.75, right=0.2, top=0.5, bottom=0.5, hspace=0.45, wspace=0.75) -> None:
    """Subplot margins and gaps in inches (what ``tight_layout`` finds for these figures, at a
    fraction of its cost: it draws every figure twice)."""
    w, h = fig.get_size_inches()
    rows, cols = fig.axes[0].get_subplotspec().get_gridspec().get_geometry() if fig.axes else (1, 1)
    ah = (h - top - bottom - hspace * (rows - 1)) / rows
    aw = (w - left - right - wspace * (cols - 1)) / cols
    fig.subplots_adjust(left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h,
                        hspace=hspace / max(ah, 1e-3), wspace=wspace / max(aw, 1e-3))


def _shade_links(ax, t: np.ndarray, pass_index: np.ndarray) -> None:
    """Grey bands over the link moves, full height: one artist for all of them."""
    from matplotlib.collections import PolyCollection

    spans = [(t[a], t[min(b, len(t) - 1)]) for a, b in runs(np.asarray(pass_index) < 0)]
    if spans:
        verts = [[(x0, 0.0), (x0, 1.0), (x1, 1.0), (x1, 0.0)] for x0, x1 in spans]
        ax.add_collection(PolyCollection(verts, facecolors=LINK_SHADE, edgecolors="none", lw=0, zorder=0,
                                         transform=ax.get_xaxis_transform()), autolim=False)
        ax.update_datalim([(spans[0][0], 0.0), (spans[-1][1], 0.0)], updatey=False)


def joint_figure(path: Path, trajectory, values: np.ndarray, unit: str, title: str,
                 lower: np.ndarray | None, upper: np.ndarray | None) -> Path:
    """One subplot per joint: ``values`` (m, dof) [deg-based ``unit``] over time, limits dashed red.

    A limit far outside the data (more than the data's span away) is not drawn to scale: the
    subplot states it and the margin to it in its title instead, so the motion stays readable.
    """
    plt = _pyplot()
    t = np.asarray(trajectory.t, float)
    names = trajectory.joint_names
    dof = values.shape[1]
    cols = 2 if dof > 3 else 1
    rows = math.ceil(dof / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(11, 2.1 * rows + 0.6), sharex=True, squeeze=False)
    for j in range(dof):
        ax = axes[j // cols][j % cols]
        v = values[:, j]
        _shade_links(ax, t, trajectory.pass_index)
        ax.plot(*envelope(t, v), lw=0.8, color="#1f5fa8")
        lo, hi = float(np.nanmin(v)), float(np.nanmax(v))
        span = max(hi - lo, 1e-9)
        notes = []
        for lim, side in ((None if lower is None else lower[j], "min"), (None if upper is None else upper[j], "max")):
            if lim is None or not np.isfinite(lim):
                continue
            margin = (lo - lim) if side == "min" else (lim - hi)
            if abs(lim - (lo if side == "min" else hi)) <= span:
                ax.axhline(lim, color="#c0392b", ls="--", lw=1)
            notes.append(f"{side} {lim:.0f} (margin {margin:.0f})")
        ax.set_title(f"{names[j]}" + (f"   limits: {', '.join(notes)}" if notes else ""), fontsize=8, loc="left")
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
    for k in range(dof, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(title + " (grey: link moves)", fontsize=10)
    fixed_layout(fig, left=0.75, top=0.55, bottom=0.45, hspace=0.4)
    fig.savefig(path, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)
    plt.close(fig)
    return path


def peak_envelope(x: np.ndarray, y: np.ndarray, max_points: int = MAX_PLOT_POINTS // 2) -> tuple[np.ndarray, np.ndarray]:
    """``(x, y)`` reduced to the largest ``y`` of each of about ``max_points`` buckets of
    consecutive samples (at its own ``x``): the upper envelope, every peak kept."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    n = len(y)
    if n <= max_points:
        return x, y
    size = -(-n // max_points)
    m = -(-n // size)
    yy = np.pad(y, (0, m * size - n), constant_values=-np.inf).reshape(m, size)
    k = np.minimum(np.arange(m) * size + yy.argmax(axis=1), n - 1)
    return x[k], y[k]


def ratio_figure(path: Path, trajectory, values: np.ndarray, limit: np.ndarray, title: str) -> Path:
    """Every joint on one plot: ``|values| / limit`` [%] over time (its upper envelope), against
    100 % (the limit); link moves shaded grey. One axes instead of one per joint: a look at how
    close each joint comes to its limit, and when."""
    plt = _pyplot()
    t = np.asarray(trajectory.t, float)
    fig, ax = plt.subplots(figsize=(11, 3.6))
    _shade_links(ax, t, trajectory.pass_index)
    ratio = 100.0 * np.abs(np.asarray(values, float)) / np.asarray(limit, float)
    colours = ["#1f5fa8", "#e07b00", "#2e8b57", "#b03a2e", "#7d3c98", "#5d6d7e", "#17a589", "#a04000"]
    for j, name in enumerate(trajectory.joint_names):
        ax.plot(*peak_envelope(t, ratio[:, j], ENVELOPE_BUCKETS), lw=0.8, color=colours[j % len(colours)],
                label=f"{name} (peak {ratio[:, j].max():.0f} %)")
    ax.axhline(100.0, color="#c0392b", ls="--", lw=1)
    ax.set_ylim(0, max(105.0, 1.05 * float(ratio.max())))
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("% of the limit")
    ax.set_title(title + " (red: the limit; grey: link moves)", fontsize=10)
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, frameon=False)
    fixed_layout(fig, left=0.75, right=2.3, top=0.4, bottom=0.55)
    fig.savefig(path, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)
    plt.close(fig)
    return path


def rate_figure(path: Path, trajectory, loop_time: float) -> Path:
    """``du/dt * loop_time`` over the polishing samples against 1 and the ±1 % band."""
    plt = _pyplot()
    t_all = np.asarray(trajectory.t, float)
    r = np.full(len(t_all), np.nan)  # NaN on link moves: no line drawn across them
    r[np.asarray(trajectory.pass_index) >= 0] = rate_ratio(trajectory, loop_time)[1]
    fig, ax = plt.subplots(figsize=(11, 3.2))
    _shade_links(ax, np.asarray(trajectory.t, float), trajectory.pass_index)
    ax.axhspan(1 - RATE_BAND, 1 + RATE_BAND, color="#b7e1b0", lw=0, zorder=0.5, label="±1 %")
    ax.axhline(1.0, color="#2e7d32", lw=0.8)
    ax.plot(*envelope(t_all, r), lw=0.6, color="#1f5fa8", label="du/dt · loop time")
    ax.set_xlim(float(trajectory.t[0]), float(trajectory.t[-1]))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("du/dt · loop time [-]")
    ax.set_title(f"Time proportionality (loop time {loop_time:g} s; 1 = u proportional to time; grey: link moves)",
                 fontsize=10)
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fixed_layout(fig, left=0.8, top=0.4, bottom=0.55)
    fig.savefig(path, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)
    plt.close(fig)
    return path


def standard_figures(out_dir: Path, trajectory, limits, loop_time: float) -> list[tuple[str, Path]]:
    """The joint and rate figures, written into ``out_dir``: [(title, path)]."""
    deg = np.degrees
    lower, upper = _limit(limits, "lower"), _limit(limits, "upper")
    vel, acc = _limit(limits, "velocity"), _limit(limits, "acceleration")
    q, qd, qdd = (np.asarray(a, float) for a in (trajectory.q, trajectory.qd, trajectory.qdd))
    return [
        ("Joint positions", joint_figure(out_dir / "joint_positions.png", trajectory, deg(q), "deg",
                                         "Joint positions", None if lower is None else deg(lower),
                                         None if upper is None else deg(upper))),
        ("Joint velocities", joint_figure(out_dir / "joint_velocities.png", trajectory, deg(qd), "deg/s",
                                          "Joint velocities", None if vel is None else -deg(vel),
                                          None if vel is None else deg(vel)) if vel is None else
         ratio_figure(out_dir / "joint_velocities.png", trajectory, qd, vel, "Joint speeds, |velocity| / limit")),
        ("Joint accelerations", joint_figure(out_dir / "joint_accelerations.png", trajectory, deg(qdd), "deg/s²",
                                             "Joint accelerations", None if acc is None else -deg(acc),
                                             None if acc is None else deg(acc)) if acc is None else
         ratio_figure(out_dir / "joint_accelerations.png", trajectory, qdd, acc,
                      "Joint accelerations, |acceleration| / limit")),
        ("Time proportionality", rate_figure(out_dir / "rate.png", trajectory, loop_time)),
    ]


# --------------------------------------------------------------------------- HTML


_CSS = """
body { font: 14px/1.45 system-ui, sans-serif; margin: 1.5em auto; max-width: 1150px; color: #222; padding: 0 1em; }
h1 { font-size: 22px; margin-bottom: 0.2em; } h2 { font-size: 17px; margin-top: 1.6em; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; margin: 0.5em 0; } td, th { padding: 3px 10px; border-bottom: 1px solid #eee;
text-align: left; vertical-align: top; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.ok { background: #e3f4e1; color: #1b5e20; } .fail { background: #fde3e1; color: #b71c1c; }
.badge { display: inline-block; padding: 2px 10px; border-radius: 3px; font-weight: 600; }
.banner { padding: 8px 14px; border-radius: 4px; font-weight: 600; margin: 0.8em 0; }
figure { margin: 1em 0; } figure img { max-width: 100%; border: 1px solid #eee; }
figcaption { font-size: 13px; color: #555; } pre { white-space: pre-wrap; margin: 0; font-size: 12px; }
"""


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return str(v)
        if v != 0 and (abs(v) < 1e-3 or abs(v) >= 1e6):
            return f"{v:.4g}"
        return f"{v:.6g}"
    return str(v)


def _details(d) -> str:
    """A check's ``details`` as HTML: a list, a dict as a small table, text as text."""
    esc = html.escape
    if d is None or d == "" or d == [] or d == {}:
        return ""
    if isinstance(d, Mapping):
        rows = "".join(f"<tr><td>{esc(str(k))}</td><td>{_details(v) if isinstance(v, (Mapping, list, tuple)) else esc(_fmt(v))}</td></tr>"
                       for k, v in d.items())
        return f"<table>{rows}</table>"
    if isinstance(d, (list, tuple)):
        items = list(d)
        more = f"<li>… and {len(items) - 30} more</li>" if len(items) > 30 else ""
        return "<ul>" + "".join(f"<li>{esc(_fmt(x)) if not isinstance(x, (Mapping, list, tuple)) else _details(x)}</li>"
                                for x in items[:30]) + more + "</ul>"
    return f"<pre>{esc(_fmt(d))}</pre>"


def _summary_rows(cell, trajectory, report: Mapping) -> list[tuple[str, str]]:
    p = cell.pattern
    passes = sorted({int(x) for x in np.asarray(trajectory.pass_index) if x >= 0})
    rows = [
        ("cell", cell.name),
        ("cell file", str(getattr(cell, "path", "") or "")),
        ("robot", f"{cell.robot.model}"),
        ("pattern", f"{p.type}: R = {p.R * 1e3:g} mm, a = {p.a * 1e3:g} mm, pitch = {p.pitch * 1e3:g} mm, "
                    f"{p.samples_per_loop} samples per loop"
                    + (f", corner radius {p.corner_radius * 1e3:g} mm" if getattr(p, "corner_radius", None) else "")),
        ("loop time", f"{cell.process.loop_time:g} s (du/dt = {1 / cell.process.loop_time:g} loops/s while polishing)"),
        ("tool", f"radius {cell.tool.radius * 1e3:g} mm, length {cell.tool.length * 1e3:g} mm, "
                 f"penetration {cell.tool.penetration * 1e3:g} mm, {cell.tool.spindle_rpm:g} rpm"),
        ("passes", str(len(passes))),
    ]
    poses = report.get("poses", report.get("toolpath", {}).get("poses") if isinstance(report.get("toolpath"), Mapping) else None)
    if poses is not None:
        rows.append(("poses", _fmt(poses)))
    rows.append(("trajectory", f"{len(trajectory.t)} samples every {trajectory.sample_time * 1e3:g} ms, "
                               f"{trajectory.duration:.2f} s"))
    return rows


def _find(d, key):
    """The first value stored under ``key`` anywhere in a nested mapping/list (depth first)."""
    if isinstance(d, Mapping):
        if key in d and d[key] is not None:
            return d[key]
        for v in d.values():
            r = _find(v, key)
            if r is not None:
                return r
    elif isinstance(d, (list, tuple)):
        for v in d:
            r = _find(v, key)
            if r is not None:
                return r
    return None


def _headline(name: str, ok: bool, details) -> str:
    """One line a process engineer reads first: the first failure, or the figure that matters."""
    first = _find(details, "first")
    if not ok and isinstance(first, Mapping) and first.get("message"):
        return str(first["message"])
    if not ok and name == "reach":
        r = (_find(details, "unreachable") or [None])[0]
        if isinstance(r, Mapping):
            return (f"pass {r.get('pass')} waypoints {r.get('first')}-{r.get('last')}: {r.get('reason')} "
                    f"(error up to {1e3 * float(r.get('max_position_error_m', 0)):.2f} mm)")
    if name == "reach":
        pe = _find(details, "max_position_error_m")
        return f"max TCP error {1e3 * float(pe):.4f} mm" if pe is not None else ""
    if name == "limits":
        rate = _find(details, "rate") or {}
        share = rate.get("time_share_off_rate") if isinstance(rate, Mapping) else None
        m = _find(details, "max_ratio") or {}
        v = (m.get("velocity") or {}) if isinstance(m, Mapping) else {}
        a = (m.get("acceleration") or {}) if isinstance(m, Mapping) else {}
        parts = []
        if v:
            parts.append(f"velocity up to {100 * max(v.values()):.1f} % of the limit")
        if a:
            parts.append(f"acceleration up to {100 * max(a.values()):.1f} %")
        if share is not None:
            parts.append(f"{100 * float(share):.2f} % of polishing time off the pattern rate")
        return "; ".join(parts)
    if name == "collision":
        d, pair = _find(details, "min_distance_m"), _find(details, "min_distance_pair")
        return f"min clearance {1e3 * float(d):.1f} mm ({pair})" if d is not None else ""
    return ""


def _checks_html(checks: Mapping) -> str:
    esc = html.escape
    if not checks:
        return "<p>No checks were run.</p>"
    rows = []
    for name, c in checks.items():
        ok = bool(c.get("ok")) if isinstance(c, Mapping) else bool(c)
        cls, word = ("ok", "PASS") if ok else ("fail", "FAIL")
        details = c.get("details") if isinstance(c, Mapping) else None
        det = _details(details) if details is not None else ""
        head = esc(_headline(str(name), ok, details))
        rows.append(f'<tr class="{cls}"><td><span class="badge {cls}">{word}</span></td><td>{esc(str(name))}</td>'
                    f"<td>{head}<details><summary>all figures</summary>{det}</details></td></tr>")
    return "<table><tr><th>result</th><th>check</th><th>details</th></tr>" + "".join(rows) + "</table>"


def _advice_html(report: Mapping) -> str:
    advice = report.get("advice") or []
    if not advice:
        return ""
    return "<h2>Advice</h2><ul>" + "".join(f"<li>{html.escape(str(a))}</li>" for a in advice) + "</ul>"


def _metrics_html(metrics: Mapping) -> str:
    esc = html.escape
    rows = "".join(f'<tr><td>{esc(str(k))}</td><td class="num">{esc(_fmt(v))}</td></tr>' for k, v in metrics.items()
                   if not isinstance(v, (Mapping, list, tuple)))
    return f'<table id="metrics"><tr><th>metric</th><th>value</th></tr>{rows}</table>'


def _place_figure(out_dir: Path, src: Path, used: set) -> str:
    """Copy ``src`` into ``out_dir`` unless it is already there; return its name there."""
    src = Path(src)
    if src.resolve().parent == out_dir.resolve():
        used.add(src.name)
        return src.name
    name = src.name
    stem, k = src.stem, 1
    while name in used or (out_dir / name).exists():
        name = f"{stem}_{k}{src.suffix}"
        k += 1
    shutil.copyfile(src, out_dir / name)
    used.add(name)
    return name


def write_report(out_dir, *, cell, report: Mapping, trajectory, limits, metrics: Mapping,
                 figures: Iterable[tuple[str, Path]] = (), standard=None) -> Path:
    """Write ``out_dir/report.html`` and its PNG figures (see the module docstring).

    Args:
        out_dir: folder to write into (created if missing).
        cell: the :class:`robotpolish.cell.Cell`.
        report: the plan report (``report.json`` content); ``report["checks"]`` maps check names
            to ``{ok, details}``; ``report["ok"]`` the overall verdict (default: all checks ok);
            ``report["poses"]`` (optional) the number of tool poses.
        trajectory: :class:`robotpolish.trajectory.Trajectory`.
        limits: object or mapping with ``lower``, ``upper`` [rad], ``velocity`` [rad/s],
            ``acceleration`` [rad/s^2] (one value per joint; a missing one is not drawn), e.g. a
            :class:`robotpolish.robots.RobotDefinition` or a dict of scaled limits.
        metrics: name -> number, shown as a table.
        figures: extra ``(title, png_path)`` pairs, embedded after the standard figures.
        standard: the standard figures already drawn into ``out_dir`` (:func:`standard_figures`),
            or None to draw them here.

    Returns:
        the path of ``report.html``.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    esc = html.escape
    loop_time = float(cell.process.loop_time)
    figs = standard_figures(out_dir, trajectory, limits, loop_time) if standard is None else list(standard)
    used = {p.name for _, p in figs}
    extra = [(str(title), _place_figure(out_dir, Path(p), used)) for title, p in figures]

    checks = report.get("checks", {}) or {}
    ok = bool(report.get("ok", all(bool(c.get("ok")) if isinstance(c, Mapping) else bool(c) for c in checks.values())))
    banner = ('<div class="banner ok">All checks passed.</div>' if ok else
              '<div class="banner fail">A check failed: robot programs are not exported unless forced.</div>')
    if report.get("forced"):
        banner += '<div class="banner fail">Programs were exported UNVERIFIED (--force).</div>'
    summary = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in _summary_rows(cell, trajectory, report))
    fig_html = "".join(f'<figure><img src="{esc(name)}" alt="{esc(title)}"><figcaption>{esc(title)}</figcaption></figure>'
                       for title, name in [(t, p.name) for t, p in figs] + extra)
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>robotpolish report — {esc(cell.name)}</title>
<style>{_CSS}</style></head><body>
<h1>robotpolish report — {esc(cell.name)}</h1>
{banner}
<h2>Cell</h2><table>{summary}</table>
<h2>Checks</h2>{_checks_html(checks)}
{_advice_html(report)}
<h2>Metrics</h2>{_metrics_html(metrics)}
<h2>Figures</h2>{fig_html}
</body></html>
"""
    path = out_dir / "report.html"
    tmp = out_dir / "report.html.part"
    tmp.write_text(page, encoding="utf-8")
    os.replace(tmp, path)
    log.info("report: %s (%d figures)", path, len(figs) + len(extra))
    return path
