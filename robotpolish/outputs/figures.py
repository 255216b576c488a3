"""Every matplotlib figure of robotpolish, drawn as PNG bytes (:class:`Figure`); nothing here writes files.

- :func:`joint_figures`: ``joint_positions.png``: each joint over time [deg] against its limits;
  ``joint_velocities.png``, ``joint_accelerations.png``: every joint's ``|value| / limit`` [%] on
  one plot against 100 % (each joint's own plot [deg/s, deg/s^2] when no limit is given);
  ``rate.png``: ``du/dt * loop_time`` over the polishing samples (1 = the paper's "u proportional
  to time") with the ±1 % band. Link moves are shaded grey.
- :func:`analysis_figures`: ``<pattern>[-<label>]-<key>.png`` with key ``pattern``, ``wear``,
  ``covering``, ``covering2d`` and, with the contact model, ``removal``, ``dwell``, ``toolwear`` and
  on a mesh part ``removal-unwrapped`` (:mod:`robotpolish.outputs.figure_unwrapped`).
- :func:`compare_figure`: ``compare.png``, several analyses side by side.
- :mod:`robotpolish.outputs.figure_studies`: ``sweep.png`` and ``placements.png``.

:func:`robotpolish.outputs.report.write_report` writes them beside ``report.html``. matplotlib is
imported on first use (:func:`robotpolish.runtime.heavy.pyplot`, Agg backend).
"""

from __future__ import annotations

import io
import math
import sys
from dataclasses import dataclass

import numpy as np

from robotpolish.analysis.densities import reference_periodic
from robotpolish.outputs.figure_unwrapped import unwrapped_axes, unwrapped_map
from robotpolish.outputs.figure_wear import tool_wear_axes
from robotpolish.planning.patterns import covering_density, pattern_uv, wear_density
from robotpolish.runtime.heavy import pyplot

RATE_BAND = 0.01  # the ±1 % band of the time-proportionality figure
FIGURE_DPI = 100
#: resolution of the analysis figures [dpi]
ANALYSIS_DPI = 110
#: points per plotted series at most: longer series are drawn as their min/max envelope (2 points
#: per bucket, in time order), which keeps every peak; a figure is ~1100 px wide
MAX_PLOT_POINTS = 4000
#: buckets of the upper envelopes in the "% of the limit" plots: ~2 px each, so a joint's line
#: follows its peaks, not each oscillation of the pattern
ENVELOPE_BUCKETS = 400
#: Pillow PNG options: fast zlib level (the figures are flat colours; files ~1.3x larger, encoded ~3x faster)
PNG_OPTIONS = {"compress_level": 1}
LINK_SHADE = "#d9d9d9"
#: the most intervals between the labelled ticks of an axis (matplotlib's automatic choice goes to
#: 9 on wide axes; every tick is a few artists to make and draw: 5 makes the figures ~15 % quicker)
TICK_BINS = 5
#: axes titles at the top of their axes (where matplotlib's automatic placement puts them in these
#: figures, none having ticks on top), given so that drawing does not measure every tick label to
#: find it
TITLE_Y = 1.0
JOINT_COLOURS = ["#1f5fa8", "#e07b00", "#2e8b57", "#b03a2e", "#7d3c98", "#5d6d7e", "#17a589", "#a04000"]


@dataclass(frozen=True)
class Figure:
    """One drawn figure.

    Attributes:
        name: its PNG file name (e.g. ``rate.png``), unique among the figures of a report.
        title: the caption.
        png: the PNG file's bytes.
    """

    name: str
    title: str
    png: bytes


# --------------------------------------------------------------------------- data


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open index ranges ``[start, stop)`` where ``mask`` is True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.flatnonzero(np.diff(m.astype(np.int8)))
    return list(zip(d[::2].tolist(), d[1::2].tolist()))


def _split_runs(pass_index: np.ndarray, a: int, b: int) -> list[tuple[int, int]]:
    """Split ``[a, b)`` where the pass number changes (two passes back to back)."""
    cuts = a + 1 + np.flatnonzero(np.diff(pass_index[a:b]) != 0)
    edges = [a, *cuts.tolist(), b]
    return list(zip(edges[:-1], edges[1:]))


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
    total = int(finite.sum())
    xs, ys = [], []
    for a, b in runs(finite):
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


def peak_envelope(x: np.ndarray, y: np.ndarray,
                  max_points: int = MAX_PLOT_POINTS // 2) -> tuple[np.ndarray, np.ndarray]:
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


# --------------------------------------------------------------------------- drawing helpers


def _png(fig, **savefig) -> bytes:
    """The PNG bytes of ``fig`` (``savefig`` options as given, at most :data:`TICK_BINS` tick
    intervals on an automatic axis), then close it."""
    ticker = sys.modules["matplotlib.ticker"]  # loaded with pyplot
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if type(axis.get_major_locator()) is ticker.AutoLocator:  # not a colour bar's or a set one
                axis.set_major_locator(ticker.MaxNLocator(nbins=TICK_BINS, steps=[1, 2, 2.5, 5, 10]))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", **savefig)
    pyplot().close(fig)
    return buf.getvalue()


def _fixed_layout(fig, left=0.75, right=0.2, top=0.5, bottom=0.5, hspace=0.45, wspace=0.75) -> None:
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
    spans = [(t[a], t[min(b, len(t) - 1)]) for a, b in runs(np.asarray(pass_index) < 0)]
    if spans:
        pyplot()  # matplotlib.collections is loaded with pyplot
        poly = sys.modules["matplotlib.collections"].PolyCollection
        verts = [[(x0, 0.0), (x0, 1.0), (x1, 1.0), (x1, 0.0)] for x0, x1 in spans]
        ax.add_collection(poly(verts, facecolors=LINK_SHADE, edgecolors="none", lw=0, zorder=0,
                               transform=ax.get_xaxis_transform()), autolim=False)
        ax.update_datalim([(spans[0][0], 0.0), (spans[-1][1], 0.0)], updatey=False)


# --------------------------------------------------------------------------- joint and rate figures


def _joint_png(trajectory, values: np.ndarray, unit: str, title: str,
               lower: np.ndarray | None, upper: np.ndarray | None) -> bytes:
    """One subplot per joint: ``values`` (m, dof) [deg-based ``unit``] over time, limits dashed red.

    A limit far outside the data (more than the data's span away) is not drawn to scale: the
    subplot states it and the margin to it in its title instead, so the motion stays readable.
    """
    t = np.asarray(trajectory.t, float)
    names = trajectory.joint_names
    dof = values.shape[1]
    cols = 2 if dof > 3 else 1
    rows = math.ceil(dof / cols)
    fig, axes = pyplot().subplots(rows, cols, figsize=(11, 2.1 * rows + 0.6), sharex=True, squeeze=False)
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
        ax.set_title(f"{names[j]}" + (f"   limits: {', '.join(notes)}" if notes else ""), fontsize=8, loc="left",
                     y=TITLE_Y)
        ax.set_ylabel(unit, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3)
    for k in range(dof, rows * cols):
        axes[k // cols][k % cols].set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("time [s]", fontsize=8)
    fig.suptitle(title + " (grey: link moves)", fontsize=10)
    _fixed_layout(fig, left=0.75, top=0.55, bottom=0.45, hspace=0.4)
    return _png(fig, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)


def _ratio_png(trajectory, values: np.ndarray, limit: np.ndarray, title: str) -> bytes:
    """Every joint on one plot: ``|values| / limit`` [%] over time (its upper envelope), against
    100 % (the limit); link moves shaded grey. One axes instead of one per joint: a look at how
    close each joint comes to its limit, and when."""
    t = np.asarray(trajectory.t, float)
    fig, ax = pyplot().subplots(figsize=(11, 3.6))
    _shade_links(ax, t, trajectory.pass_index)
    ratio = 100.0 * np.abs(np.asarray(values, float)) / np.asarray(limit, float)
    for j, name in enumerate(trajectory.joint_names):
        ax.plot(*peak_envelope(t, ratio[:, j], ENVELOPE_BUCKETS), lw=0.8, color=JOINT_COLOURS[j % len(JOINT_COLOURS)],
                label=f"{name} (peak {ratio[:, j].max():.0f} %)")
    ax.axhline(100.0, color="#c0392b", ls="--", lw=1)
    ax.set_ylim(0, max(105.0, 1.05 * float(ratio.max())))
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("% of the limit")
    ax.set_title(title + " (red: the limit; grey: link moves)", fontsize=10, y=TITLE_Y)
    ax.grid(True, lw=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, frameon=False)
    _fixed_layout(fig, left=0.75, right=2.3, top=0.4, bottom=0.55)
    return _png(fig, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)


def _rate_png(trajectory, loop_time: float) -> bytes:
    """``du/dt * loop_time`` over the polishing samples against 1 and the ±1 % band."""
    t = np.asarray(trajectory.t, float)
    r = np.full(len(t), np.nan)  # NaN on link moves: no line drawn across them
    r[np.asarray(trajectory.pass_index) >= 0] = rate_ratio(trajectory, loop_time)[1]
    fig, ax = pyplot().subplots(figsize=(11, 3.2))
    _shade_links(ax, t, trajectory.pass_index)
    ax.axhspan(1 - RATE_BAND, 1 + RATE_BAND, color="#b7e1b0", lw=0, zorder=0.5, label="±1 %")
    ax.axhline(1.0, color="#2e7d32", lw=0.8)
    ax.plot(*envelope(t, r), lw=0.6, color="#1f5fa8", label="du/dt · loop time")
    ax.set_xlim(float(t[0]), float(t[-1]))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("du/dt · loop time [-]")
    ax.set_title(f"Time proportionality (loop time {loop_time:g} s; 1 = u proportional to time; grey: link moves)",
                 fontsize=10, y=TITLE_Y)
    ax.grid(True, lw=0.3)
    ax.legend(loc="lower right", fontsize=8)
    _fixed_layout(fig, left=0.8, top=0.4, bottom=0.55)
    return _png(fig, dpi=FIGURE_DPI, pil_kwargs=PNG_OPTIONS)


def _limited_png(trajectory, values: np.ndarray, limit: np.ndarray | None, unit: str, title: str,
                 ratio_title: str) -> bytes:
    """Joint velocities or accelerations [rad/s, rad/s^2]: ``|value| / limit`` of every joint on one
    plot (``ratio_title``), or each joint's own plot in degrees-based ``unit`` when there is no limit."""
    if limit is None:
        return _joint_png(trajectory, np.degrees(values), unit, title, None, None)
    return _ratio_png(trajectory, values, limit, ratio_title)


def joint_figures(trajectory, limits: dict, loop_time: float) -> list[Figure]:
    """The joint and rate figures of a timed trajectory.

    Args:
        trajectory: :class:`robotpolish.planning.trajectory.Trajectory` (``q`` [rad], ``qd`` [rad/s],
            ``qdd`` [rad/s^2], ``pass_index``, ``u``).
        limits: ``lower``, ``upper`` [rad], ``velocity`` [rad/s], ``acceleration`` [rad/s^2], one
            value per joint; a missing (or None) one is not drawn.
        loop_time: nominal time per loop [s] (the rate figure's 1).

    Returns:
        ``joint_positions.png``, ``joint_velocities.png``, ``joint_accelerations.png``, ``rate.png``.
    """
    lower, upper, vel, acc = (None if limits.get(k) is None else np.asarray(limits[k], float)
                              for k in ("lower", "upper", "velocity", "acceleration"))
    q, qd, qdd = (np.asarray(a, float) for a in (trajectory.q, trajectory.qd, trajectory.qdd))
    deg = np.degrees
    return [
        Figure("joint_positions.png", "Joint positions",
               _joint_png(trajectory, deg(q), "deg", "Joint positions", None if lower is None else deg(lower),
                          None if upper is None else deg(upper))),
        Figure("joint_velocities.png", "Joint velocities",
               _limited_png(trajectory, qd, vel, "deg/s", "Joint velocities", "Joint speeds, |velocity| / limit")),
        Figure("joint_accelerations.png", "Joint accelerations",
               _limited_png(trajectory, qdd, acc, "deg/s²", "Joint accelerations",
                            "Joint accelerations, |acceleration| / limit")),
        Figure("rate.png", "Time proportionality", _rate_png(trajectory, loop_time)),
    ]


# --------------------------------------------------------------------------- analysis figures


def _surface_map(cm, values, label: str, title: str):
    """A map over the contact model's surface grid (``values`` per node, NaN off the part), the
    steady region outlined in white; axes in mm, part frame (a grid in charts: chart after chart)."""
    G, mm = cm.grid, 1e3
    fig, ax = pyplot().subplots(figsize=(8, 5))
    im = ax.pcolormesh(G.a * mm, G.b * mm, values.T, shading="nearest")
    fig.colorbar(im, ax=ax, label=label)
    if cm.region.any():
        ax.contour(G.a * mm, G.b * mm, cm.region.T.astype(float), [0.5], colors="w", linewidths=0.8)
    ax.set_aspect("equal")
    if G.charts:  # a free-form mesh: its charts side by side, each as seen along its own direction
        ax.set(xlabel=f"along the carrier in each chart, {len(G.charts)} charts side by side [mm]",
               ylabel="across the carrier in each chart [mm]")
    else:
        ax.set(xlabel="along the carrier a, part frame [mm]", ylabel="across the carrier b, part frame [mm]")
    ax.set_title(title, y=TITLE_Y)
    return fig


def _fmt(v, spec=".3f") -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(v, spec)


def analysis_figures(analysis, toolpath=None) -> list[Figure]:
    """The figures of an :class:`robotpolish.analysis.Analysis`, named ``<pattern>[-<label>]-<key>.png``.

    Figures (key): the pattern in its plane, two steady loops, recovered vs ideal (``pattern``);
    the wear density along the tool axis (``wear``); the covering densities, first half loop and
    periodic (``covering``); the (U1, U2) density (``covering2d``); and, with the contact model,
    the removal map (``removal``, over the part frame's xy plane), the dwell map (``dwell``) and
    the tool wear profile (``toolwear``); on a mesh part, with ``toolpath`` (its pass geometries),
    the removal map on the unwrapped surface (``removal-unwrapped``). Axes in mm.
    """
    plt = pyplot()
    kin, co = analysis.kinematic, analysis.coords
    name = f"{analysis.pattern}{'-' + analysis.label if analysis.label else ''}"
    R, a, T = analysis.R, analysis.a, analysis.loop_time
    mm = 1e3
    figs = []

    def save(fig, key, title, **margins):
        _fixed_layout(fig, **{"left": 0.7, "right": 0.2, "top": 0.4, "bottom": 0.55, **margins})
        figs.append(Figure(f"{name}-{key}.png", title, _png(fig, dpi=ANALYSIS_DPI, pil_kwargs=PNG_OPTIONS)))

    # pattern in its plane: loops 1 and 2 of the first pass
    p0 = int(co.pass_index[0]) if len(co.t) else 0
    sel = co.pass_index == p0
    ts = co.t[sel] - co.t[sel][0]
    w = (ts >= T - 1e-9) & (ts <= 3 * T + 1e-9)
    U1i, U2i = pattern_uv(analysis.pattern, np.linspace(1, 3, 801), R, a)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(U1i * mm, U2i * mm, "-", color="0.7", lw=3, label="ideal pattern")
    ax.plot(co.U1[sel][w] * mm, co.U2[sel][w] * mm, ".-", ms=3, lw=0.8, label="measured")
    ax.set(xlabel="U1 along the carrier, pattern plane [mm]", ylabel="U2 along the tool axis [mm]")
    ax.set_title(f"{name}: pattern in its plane (loops 2–3 of pass {p0})", y=TITLE_Y)
    ax.set_aspect("equal")
    ax.legend(loc="upper right", fontsize=8)
    save(fig, "pattern", "pattern in its plane")

    # wear density
    e = kin.wear_edges
    v = np.linspace(-R * 0.999, R * 0.999, 600)
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.stairs(kin.wear / mm, e * mm, fill=True, alpha=0.5, label="measured (time-weighted U2)")
    ax.stairs(kin.wear_ref / mm, e * mm, color="k", lw=1, label="analytic, bin average")
    ax.plot(v * mm, wear_density(analysis.pattern, v, R) / mm, "k--", lw=0.8,
            label="the paper's ideal (sharp corners)")
    ax.set_ylim(0, 2.5 * np.nanmax(kin.wear_ref[np.abs(0.5 * (e[1:] + e[:-1])) < 0.9 * R]) / mm)
    ax.set(xlabel="position along the tool axis U2 [mm]", ylabel="density [1/mm]")
    ax.set_title(f"point-contact wear: CV {analysis.metrics['wear_cv']:.3f} "
                 f"(ideal {_fmt(analysis.metrics.get('wear_ideal_cv'))}),"
                 f" outer 10 % {_fmt(analysis.metrics.get('wear_outer_share'), '.2f')} "
                 f"(ideal {_fmt(analysis.metrics.get('wear_outer_share_ideal'), '.2f')})", y=TITLE_Y)
    ax.legend(fontsize=8)
    save(fig, "wear", "tool wear density")

    # covering densities
    fig, axs = plt.subplots(1, 2, figsize=(11, 4))
    he = kin.half_edges
    axs[0].stairs(kin.half / mm, he * mm, fill=True, alpha=0.5, label="measured")
    axs[0].stairs(kin.half_ref / mm, he * mm, color="k", label="analytic, bin average")
    vv = np.linspace(he[0], he[-1], 400)[1:-1]
    if analysis.pattern in ("trochoid", "spade", "triangular"):
        axs[0].plot(vv * mm, covering_density(analysis.pattern, vv, R, a) / mm, "k--", lw=0.8, label="eq. 13/14")
    axs[0].set(xlabel="U1 - a k over the first half loop [mm]", ylabel="density [1/mm]")
    axs[0].set_title("covering, first half of each loop", y=TITLE_Y)
    pe = kin.periodic_edges
    axs[1].stairs(kin.periodic / mm, pe * mm, fill=True, alpha=0.5, label="measured")
    axs[1].stairs(kin.periodic_ref / mm, pe * mm, color="k", label="analytic (periodic sum), this rounding")
    axs[1].stairs(reference_periodic(analysis.pattern, R, a, 0.0, pe) / mm, pe * mm, color="k", ls="--", lw=0.8,
                  label="the paper's ideal (sharp corners)")
    axs[1].set_ylim(0, None)
    axs[1].set(xlabel="U1 mod a [mm]", ylabel="density [1/mm]")
    axs[1].set_title(f"covering over many loops, CV {analysis.metrics['periodic_cv']:.3f} "
                     f"(ideal {_fmt(analysis.metrics.get('coverage_ideal_cv'))})", y=TITLE_Y)
    for x in axs:
        x.legend(fontsize=8)
    fig.suptitle(name)
    save(fig, "covering", "covering density", top=0.6, wspace=0.8)

    # (U1, U2) density
    fig, ax = plt.subplots(figsize=(9, 3.5))
    im = ax.pcolormesh(kin.map_U1_edges * mm, kin.map_U2_edges * mm, kin.map.T / mm ** 2, shading="flat")
    fig.colorbar(im, ax=ax, label="density [1/mm²]")
    ax.set(xlabel="U1 [mm]", ylabel="U2 [mm]")
    ax.set_title(f"{name}: time density in the pattern plane, pass {kin.cover_pass}, steady loops", y=TITLE_Y)
    save(fig, "covering2d", "covering in the pattern plane", right=0.1)

    cm = analysis.contact
    if cm is not None:
        rem = np.where(cm.grid.valid, cm.removal, np.nan)
        if cm.physical:
            values, label = rem * 1e6, "removal depth [µm]"
        else:  # no Preston coefficient or no pressure scale: relative to the steady mean
            seen = rem[cm.region] if cm.region.any() else rem
            seen = seen[np.isfinite(seen)]
            ref = (seen.mean() if cm.region.any() else seen.max()) if seen.size else 0.0
            if ref > 0:
                values, label = rem / ref, "removal, relative (steady mean = 1)"
            else:  # the abrasive never touched the surface: a map of zeros, said so
                values, label = np.where(np.isfinite(rem), 0.0, np.nan), "removal, relative (none: no contact)"
        fig = _surface_map(cm, values, label, f"{name}: removal map, CV {cm.metrics['removal_cv']:.3f}, "
                           f"stripes min/mean {cm.metrics['stripe_ratio']:.2f} (white: steady region)")
        save(fig, "removal", "removal map", right=0.1)
        um = unwrapped_map(cm.grid, values, toolpath) if toolpath is not None else None
        if um is not None:  # a mesh part: over the carrier's coordinates
            fig, ax = plt.subplots(figsize=(8, 5))
            what = (f"{len(um.passes)} passes, {um.side.max() + 1} sides (grey: not in the grid)" if um.side.max()
                    else f"{len(um.passes)} passes (grey: not in the analysis grid)")
            unwrapped_axes(fig, ax, um, label, f"{name}: removal on the unwrapped surface, {what}", TITLE_Y)
            save(fig, "removal-unwrapped", "removal map on the unwrapped surface (along: arc length of each pass; "
                 "across: surface distance between passes)", right=0.1)

        if cm.dwell is not None:  # the dwell (contact time density) map
            fig = _surface_map(cm, np.where(cm.grid.valid, cm.dwell, np.nan) * 1e-6, "dwell ∫ p/F dt [s/mm²]",
                               f"{name}: dwell map, max {cm.metrics['dwell_max_s_per_mm2']:.4f} s/mm², "
                               f"{cm.metrics['removal_share_90'] * 100:.0f} % of the band at >= 90 % of the mean "
                               "removal")
            save(fig, "dwell", "dwell (contact time density) map", right=0.1)

        fig, ax = plt.subplots(figsize=(7, 4))
        tool_wear_axes(ax, analysis, name, TITLE_Y)
        save(fig, "toolwear", "tool wear profile")
    return figs


def compare_figure(analyses) -> Figure:
    """``compare.png``: several analyses side by side (columns): wear density, periodic covering and,
    when any has the contact model, the removal map (rows). Axes in mm."""
    plt = pyplot()
    analyses = list(analyses)
    n = len(analyses)
    rows = 3 if any(x.contact is not None for x in analyses) else 2
    fig, axs = plt.subplots(rows, n, figsize=(4.2 * n, 3.2 * rows), squeeze=False)
    mm = 1e3
    for j, an in enumerate(analyses):
        k = an.kinematic
        title = f"{an.pattern} {an.label}".strip()
        axs[0, j].stairs(k.wear / mm, k.wear_edges * mm, fill=True, alpha=0.5)
        axs[0, j].stairs(k.wear_ref / mm, k.wear_edges * mm, color="k")
        axs[0, j].set_ylim(0, 3 / (2 * an.R) / mm)
        form_cv = an.metrics.get("tool_form_cv")
        head = f"tool form CV {form_cv:.3f}, " if form_cv is not None and np.isfinite(form_cv) else ""
        axs[0, j].set(title=f"{title}\n{head}wear CV (point) {an.metrics['wear_cv']:.3f}", xlabel="U2 [mm]",
                      ylabel="[1/mm]")
        axs[1, j].stairs(k.periodic / mm, k.periodic_edges * mm, fill=True, alpha=0.5)
        axs[1, j].stairs(k.periodic_ref / mm, k.periodic_edges * mm, color="k")
        axs[1, j].set_ylim(0, None)
        axs[1, j].set(title=f"covering CV {an.metrics['coverage_cv']:.3f}", xlabel="U1 mod a [mm]", ylabel="[1/mm]")
        if rows == 3:
            cm = an.contact
            if cm is None:
                axs[2, j].axis("off")
                continue
            G = cm.grid
            axs[2, j].pcolormesh(G.a * mm, G.b * mm, np.where(G.valid, cm.removal, np.nan).T * mm, shading="nearest")
            axs[2, j].set_aspect("equal")
            axs[2, j].set(title=f"removal CV {cm.metrics['removal_cv']:.3f}", xlabel="a [mm]", ylabel="b [mm]")
    fig.tight_layout()
    return Figure("compare.png", "wear, covering and removal side by side", _png(fig, dpi=100))
