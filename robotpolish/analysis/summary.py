"""The whole analysis of one motion (:func:`analyse`), its advice and the comparison table.

Units: SI (m, s).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np

from robotpolish.analysis.contact import ContactMap, ContactModel, SurfaceGrid, contact_map, surface_grid
from robotpolish.analysis.densities import (
    COVER_BINS_PER_FEED,
    IDEAL_TOLERANCE,
    MARGIN,
    KinematicDensities,
    cv,
    kinematic_densities,
    periodic_cv,
    steady_range,
)
from robotpolish.analysis.form import ToolForm, covering_condition, point_contact_note, tool_form
from robotpolish.analysis.motion import PatternCoordinates, ToolMotion, pattern_coordinates
from robotpolish.analysis.region import stripe_ratio
from robotpolish.analysis.tracking import commanded_errors
from robotpolish.planning.patterns import pattern_uv
from robotpolish.planning.toolpath import pass_geometries

log = logging.getLogger(__name__)

#: advice thresholds
COVERING_CV_LIMIT = 0.05  # periodic covering CV of U1 mod a
STRIPE_LIMIT = 0.8  # across-carrier removal minimum / mean
PROPORTIONALITY_LIMIT = 0.01  # max |du/dt T - 1|
WEAR_CV_LIMIT = 0.1  # tool form CV over the used length (wear CV without the contact model)
OUTER_SHARE_GAP = 0.03  # wear_outer_share above the paper's ideal

# =============================================================================== whole analysis


@dataclass(frozen=True)
class Analysis:
    """Kinematic and contact analysis of one motion on one cell.

    Attributes:
        pattern: pattern kind; R, a, pitch [m]; loop_time [s].
        coords: recovered pattern coordinates.
        kinematic: densities and their figures.
        contact: contact-model results (None when skipped).
        metrics: union of the kinematic and contact metrics, with the paper's ideal beside each
            uniformity figure (``*_ideal*``: same R, a, sharp corners, ``u`` proportional to time)
            and the gap (``*_gap`` = realized - ideal).
        label: free text for tables and figures (e.g. ``ideal`` or ``timed``).
        ideal: the contact model of the ideal motion (sharp corners), None when skipped.
        corner: the corner blend half-width the passes were built with [loops].
        motion: the motion analysed (for the advice's what-ifs).
        form: the tool's worn form against the even-wear reference (:mod:`.form`), None without
            the contact model.
        notes: lines on what the figures mean for this cell (where the point-contact model holds).
        rounding: the rounding–uniformity–cycle-time rows (:func:`~.rounding.rounding_table`), made
            beside the checks by the plan's analysis stage; empty where not made.
    """

    pattern: str
    R: float
    a: float
    pitch: float
    loop_time: float
    coords: PatternCoordinates
    kinematic: KinematicDensities
    contact: ContactMap | None
    metrics: dict
    label: str = ""
    ideal: ContactMap | None = None
    corner: float = 0.0
    motion: ToolMotion | None = None
    form: ToolForm | None = None
    notes: tuple = ()
    rounding: tuple = ()


#: contact-model figures given twice, realized and ideal (``<key>_ideal``, ``<key>_gap``)
IDEAL_CONTACT_KEYS = ("removal_cv", "removal_along_cv", "removal_share_90", "stripe_ratio", "tool_wear_cv",
                      "tool_form_cv")


def ideal_motion(cell, geometries=None) -> ToolMotion:
    """The paper's ideal motion of ``cell``: its passes with sharp corners, ``u`` proportional to time
    at ``samples_per_loop`` samples per loop, one second between passes."""
    geoms = pass_geometries(cell, corner=0.0) if geometries is None else geometries
    n, T = cell.pattern.samples_per_loop, cell.process.loop_time
    m = ToolMotion.from_geometries(geoms, *(np.concatenate(x) for x in zip(*ideal_samples(geoms, n, T))))
    dt = np.full(len(m), T / n)  # each sample its own step (not half the gap between passes)
    ends = np.flatnonzero(np.diff(m.pass_index) != 0)
    dt[np.concatenate([[0], ends, ends + 1, [len(m) - 1]])] = T / (2 * n)
    return replace(m, dt=dt)


def ideal_samples(geometries, samples_per_loop: int, loop_time: float):
    """Per pass of :func:`ideal_motion`: ``(pass index, u [loops], t [s])``, one second between passes."""
    t0 = 0.0
    for g in geometries:
        u = np.linspace(0.0, g.loops, g.loops * samples_per_loop + 1)
        yield np.full(len(u), g.index), u, t0 + u * loop_time
        t0 += g.loops * loop_time + 1.0


def _steady_mask(motion, pass_index, U1, R, a, loops):
    """(m,) bool: polishing samples whose ``U1`` is in their pass's :func:`steady_range`."""
    steady = np.zeros(len(motion), bool)
    lo_hi = np.zeros((len(pass_index), 2))
    for i in np.unique(pass_index):
        lo_hi[pass_index == i] = steady_range(R, a, loops[int(i)])
    return steady, (U1 >= lo_hi[:, 0]) & (U1 <= lo_hi[:, 1])


def analyse(motion: ToolMotion, cell, geometries=None, contact: bool = True, grid: SurfaceGrid | None = None,
            model: ContactModel | None = None, margin: float = MARGIN, label: str = "",
            ideal: "bool | ContactMap" = True, reference: "ContactMap | None | Literal[False]" = None) -> Analysis:
    """Kinematic densities and (optionally) the contact model of ``motion`` on ``cell``.

    Args:
        geometries: the cell's pass geometries (default: :func:`~robotpolish.planning.toolpath.pass_geometries`;
            pass the ones the motion was made from if the corner rounding differs).
        grid: contact grid (default: :func:`surface_grid` of the cell).
        model: the contact model (default: :meth:`ContactModel.from_cell`, the cell's Preston
            coefficient, force, stiffness and G ratio).
        ideal: also run the contact model on the paper's ideal motion (:func:`ideal_contact_map`) and
            give its figures beside the realized ones; or that contact map, computed elsewhere.
        reference: the even-wear reference of the tool form (:func:`even_wear_map`; default: the
            ideal map of a Spade or Triangular cell, else computed here); False: no tool form, nor
            the ideal motion's figures beside the realized ones (the ideal map is kept), for
            :func:`with_form` to add once the reference is made elsewhere.
    """
    t0 = time.perf_counter()
    geoms = pass_geometries(cell) if geometries is None else geometries
    T = cell.process.loop_time
    coords = pattern_coordinates(motion, geoms)
    kin = kinematic_densities(coords, geoms, T, margin)
    metrics = dict(kin.metrics)
    cm = cm_ideal = form = None
    if contact:
        model = ContactModel.from_cell(cell) if model is None else model
        R, a = cell.pattern.R, cell.pattern.a
        loops = {g.index: g.loops for g in geoms}
        steady, inside = _steady_mask(motion, coords.pass_index, coords.U1, R, a, loops)
        steady[coords.sample] = inside
        if grid is None:
            grid = surface_grid(cell)
        cm = contact_map(motion, grid, cell.tool, model, steady=steady, R=R, margin=margin)
        metrics.update(cm.metrics)
        if ideal is True:
            cm_ideal = ideal_contact_map(cell, grid, model, margin)
        elif isinstance(ideal, ContactMap):
            cm_ideal = ideal
        if reference is None:
            reference = cm_ideal if cm_ideal is not None and geoms[0].kind != "trochoid" else even_wear_map(
                cell, grid, model, margin)
        if reference is not False:
            form = tool_form(cm, reference)
            metrics.update(form.metrics)
    # run-in and run-out of each pass: the carrier length before and after its steady range, where
    # fewer loops overlap than in steady state (the same for every pass of one loop count)
    runs = []
    for g in geoms:
        lo, hi = steady_range(g.R, g.a, g.loops)
        end = g.a * g.loops + 2 * g.R  # the last loop's reach in U1
        runs.append((lo * g.pitch / g.a, max(end - hi, 0.0) * g.pitch / g.a))
    if runs:
        metrics["run_in_mm"] = 1e3 * max(r[0] for r in runs)
        metrics["run_out_mm"] = 1e3 * max(r[1] for r in runs)
    metrics["analysis_time_s"] = time.perf_counter() - t0
    log.info("analysed %d samples in %.2f s", len(motion), metrics["analysis_time_s"])
    g = geoms[0]
    notes: tuple = (point_contact_note(metrics["footprint_length_mm"] * 1e-3, g.R),) if cm is not None else ()
    if g.kind == "triangular":
        cov_metrics, cov_note = covering_condition(g.R, g.a, lambda a_: periodic_cv("triangular", g.R, a_, 0.0))
        metrics.update(cov_metrics)
        notes += (cov_note,)
    out = Analysis(g.kind, g.R, g.a, g.pitch, T, coords, kin, cm, metrics, label, None, float(g.corner), motion,
                   form, notes)
    if reference is False:
        return replace(out, ideal=cm_ideal)
    return with_ideal(out, cm_ideal) if cm_ideal is not None else out


def with_form(analysis: Analysis, reference: ContactMap | None = None) -> Analysis:
    """``analysis`` (made by :func:`analyse` with ``reference=False``) with the tool's worn form
    against ``reference`` (:func:`even_wear_map`; None: the analysis's ideal map, a Spade or
    Triangular cell's reference) and the ideal motion's figures beside its own: what
    :func:`analyse` gives with that reference, its metrics in the same order."""
    if analysis.contact is None:
        return analysis
    reference = analysis.ideal if reference is None else reference
    if reference is None:
        raise ValueError("with_form needs a reference: the analysis has no ideal contact map")
    form = tool_form(analysis.contact, reference)
    items = list(analysis.metrics.items())
    cut = max(i for i, (k, _) in enumerate(items) if k in analysis.contact.metrics) + 1
    out = replace(analysis, form=form, metrics={**dict(items[:cut]), **form.metrics, **dict(items[cut:])}, ideal=None)
    return with_ideal(out, analysis.ideal) if analysis.ideal is not None else out


def ideal_contact_map(cell, grid: SurfaceGrid | None = None, model: ContactModel | None = None,
                      margin: float = MARGIN) -> ContactMap:
    """The contact model of the paper's ideal motion of ``cell`` (:func:`ideal_motion`: sharp
    corners, ``u`` proportional to time). It depends on the cell alone, not on the robot's
    trajectory, so it can be computed beside the realized one."""
    model = ContactModel.from_cell(cell) if model is None else model
    grid = surface_grid(cell) if grid is None else grid
    R, a = cell.pattern.R, cell.pattern.a
    ig = pass_geometries(cell, corner=0.0)
    loops = {g.index: g.loops for g in ig}
    im = ideal_motion(cell, ig)
    pol = np.flatnonzero(im.polishing)
    u = np.concatenate([np.linspace(0.0, g.loops, g.loops * cell.pattern.samples_per_loop + 1) for g in ig])
    U1 = pattern_uv(ig[0].kind, u, R, a, 0.0)[0]
    st_i, inside_i = _steady_mask(im, im.pass_index[pol], U1, R, a, loops)
    st_i[pol] = inside_i
    return contact_map(im, grid, cell.tool, model, steady=st_i, R=R, margin=margin)


def even_wear_map(cell, grid: SurfaceGrid | None = None, model: ContactModel | None = None,
                  margin: float = MARGIN) -> ContactMap:
    """The even-wear reference of the tool form: the contact model of the cell's ideal motion with
    a uniform stroke (the Spade's ``U2``, same ``U1`` as the trochoid; Spade and Triangular cells
    keep their own pattern), sharp corners, ``u`` proportional to time."""
    kind = cell.pattern.type
    return ideal_contact_map(cell if kind in ("spade", "triangular") else cell.with_pattern("spade"), grid, model,
                             margin)


def with_ideal(analysis: Analysis, cm_ideal: ContactMap) -> Analysis:
    """``analysis`` with the ideal motion's contact figures beside its own (``<key>_ideal``,
    ``<key>_gap`` = realized - ideal)."""
    metrics = dict(analysis.metrics)
    if analysis.contact is not None:
        ideal_metrics = dict(cm_ideal.metrics)
        if analysis.form is not None:  # the ideal motion's worn form against the same reference
            ideal_metrics["tool_form_cv"] = cv(cm_ideal.tool_wear[analysis.form.used]
                                               / analysis.form.reference[analysis.form.used])
        for k in IDEAL_CONTACT_KEYS:
            metrics[f"{k}_ideal"] = ideal_metrics[k]
            metrics[f"{k}_gap"] = metrics.get(k, float("nan")) - ideal_metrics[k]
    return replace(analysis, metrics=metrics, ideal=cm_ideal)


# =============================================================================== advice

@dataclass(frozen=True)
class Advice:
    """One finding with its number, and the change that fixes it.

    Attributes:
        text: the line shown in report.json and report.html.
        figure: the metric key the change improves.
        better: ``lower`` or ``higher``: which way is an improvement of ``figure``.
        changes: cell overrides in the cell file's own units (:func:`~robotpolish.cell.spec.load_cell`),
            e.g. ``{"pattern.a": 5.333}``; empty when the finding has no cell-level remedy.
    """

    text: str
    figure: str
    better: str = "lower"
    changes: dict = field(default_factory=dict)

    def __str__(self) -> str:
        return self.text


def advice(analysis: Analysis, cell, timing: dict | None = None, corner=None, loop_time_cap=None) -> list[str]:
    """One-line findings where the figures show a problem, each with its number and a remedy
    (the lines of :func:`advise`)."""
    return [a.text for a in advise(analysis, cell, timing, corner, loop_time_cap)]


def triangular_feeds(R: float, a: float, spread: float = 0.5) -> list[float]:
    """Feeds [m] within ``±spread`` of ``a`` for which the Triangular covering is uniform along the
    carrier with sharp corners: ``2R/a + 1/2`` an integer ``k``, ``a = 2R / (k - 1/2)``."""
    ks = np.arange(1, 200)
    out = 2 * R / (ks - 0.5)
    return [float(x) for x in out if abs(x - a) <= spread * a]


def _stripe_ratio_of(profile: np.ndarray, step: float, h: float, n: int) -> float:
    """Stripe ratio of ``n`` copies of a single-pass across profile (sampled at ``h`` [m]) spaced by
    ``step`` [m], between the outermost pass centres."""
    k = int(round(step / h))
    m = len(profile)
    tot = np.zeros(m + (n - 1) * k)
    for j in range(n):
        tot[j * k:j * k + m] += profile
    c = m // 2  # the pass centre in its own profile
    return stripe_ratio(tot[c:c + (n - 1) * k + 1])


def advise(analysis: Analysis, cell, timing: dict | None = None, corner=None,
           loop_time_cap: tuple[float, str] | None = None, commanded=None) -> list[Advice]:
    """Findings as :class:`Advice`, in the order of the issue's figures: covering (on the contact
    model's removal map, footprint included), stripes (with a step-over that meets the limit), tool
    wear (the contact model's tool-wear profile over the part of the tool that touches), the gap to
    the paper's ideal, the time law.

    Args:
        timing: optional timing metrics: ``time_proportionality_error`` (max ``|du/dt T - 1|``),
            ``time_share_off_rate`` (share of polishing time off the rate), ``min_loop_time_s`` /
            ``min_feasible_loop_time_s``.
        corner: optional :class:`~robotpolish.planning.corners.CornerRounding` of the plan (for the loop time at
            which sharp corners hold); else it is estimated from the rounding.
        loop_time_cap: optional ``(seconds, format)``: the longest loop time at which every pass still
            fits one piece of that program format (:func:`robotpolish.outputs.exporters.loop_time_cap`). A
            longer loop time is then advised without a change: the passes must be shortened first.
        commanded: optional ``(geometries, u)``: the pass geometries the motion was made from (with
            their per-corner blends) and the commanded ``u`` of each polishing sample: the realized
            motion is then measured against its own toolpath (:func:`commanded_errors`), a tracking
            error; without it against the analytic pattern at pass 0's mean blend
            (``wear_error``, ``periodic_error``), which also counts the per-corner rounding.
    """
    return [*_covering_advice(analysis, cell), *_stripe_advice(analysis, cell),
            *_wear_advice(analysis, cell, corner, loop_time_cap),
            *_ideal_advice(analysis, cell, corner, loop_time_cap, commanded),
            *_timing_advice(cell, timing, loop_time_cap)]


def _covering_advice(analysis: Analysis, cell) -> list[Advice]:
    """Covering along the carrier: on the removal map (footprint included), else the kinematic density."""
    m, cm = analysis.metrics, analysis.contact
    R, a, kind, delta = analysis.R, analysis.a, analysis.pattern, analysis.corner
    to_cell = 1.0 / cell.length_scale  # SI -> the cell file's lengths
    out: list[Advice] = []
    cov_key = "removal_along_cv" if cm is not None else "coverage_cv"
    cov = m.get(cov_key, float("nan"))
    if not (np.isfinite(cov) and cov > COVERING_CV_LIMIT):
        return out
    what = ("removal along the carrier (contact model)" if cm is not None
            else f"covering along the carrier (U1, {COVER_BINS_PER_FEED} bins per feed)")
    here = periodic_cv(kind, R, a, delta)
    feeds = triangular_feeds(R, a)
    scored = sorted((periodic_cv("triangular", R, f, delta), f) for f in feeds)
    if kind != "triangular":
        best_cv, best_a = min(scored + [(periodic_cv("triangular", R, a, delta), a)])
        ch = {"pattern.type": "triangular"}
        txt = "use the Triangular pattern (the paper's remedy for covering)"
        if best_a != a:
            ch["pattern.a"] = round(best_a * to_cell, 4)
            txt += f" with a = {best_a * 1e3:.2f} mm (2R/a + 1/2 an integer)"
        out.append(Advice(f"{what} is not uniform: CV {cov:.3f} (limit {COVERING_CV_LIMIT}) for {kind}; {txt}: "
                          f"periodic covering CV {best_cv:.3f} instead of {here:.3f} at the plan's corner "
                          f"rounding", cov_key, "lower", ch))
    elif scored and scored[0][0] < 0.8 * here:
        best_cv, best_a = scored[0]
        out.append(Advice(f"{what} is not uniform: CV {cov:.3f} (limit {COVERING_CV_LIMIT}); "
                          f"a = {best_a * 1e3:.2f} mm "
                          f"(2R/a + 1/2 an integer) gives a periodic covering CV of {best_cv:.3f} instead of "
                          f"{here:.3f} with the plan's corner rounding", cov_key, "lower",
                          {"pattern.a": round(best_a * to_cell, 4)}))
    return out


def _stripe_advice(analysis: Analysis, cell) -> list[Advice]:
    """Stripes across the carrier: on the removal map, with a step-over that meets the limit."""
    cm = analysis.contact
    stripe = analysis.metrics.get("stripe_ratio", float("nan"))
    so = cell.carrier.step_over
    limit = STRIPE_LIMIT if cell.process.stripe_limit is None else cell.process.stripe_limit
    if not (cm is not None and np.isfinite(stripe) and stripe < limit and so):
        return []
    where = _dip_place(cm)
    step = _stripe_step(analysis, cell, so, limit)
    given = "process.stripe_limit" if cell.process.stripe_limit is not None else "limit"
    txt = (f"step-over {so * 1e3:g} mm leaves stripes: {where} the removal dips to {stripe:.2f} of its "
           f"flanks ({given} {limit:g})")
    if step is not None:
        return [Advice(txt + f"; a step-over of {step[0] * 1e3:.2f} mm gives about {step[1]:.2f}",
                       "stripe_ratio", "higher", {"carrier.step_over": round(step[0] * (1.0 / cell.length_scale), 4)})]
    return [Advice(txt + "; no smaller step-over down to half of it meets the limit", "stripe_ratio", "higher")]


def _wear_advice(analysis: Analysis, cell, corner, loop_time_cap) -> list[Advice]:
    """Tool wear: the contact model's profile over the part of the tool that touches."""
    cm, R, kind, delta = analysis.contact, analysis.R, analysis.pattern, analysis.corner
    form = cm is not None and analysis.form is not None
    w_key = "tool_form_cv" if form else "wear_cv"
    w = analysis.metrics.get(w_key, float("nan"))
    if not (np.isfinite(w) and w > WEAR_CV_LIMIT):
        return []
    where = (f"over the {analysis.metrics.get('tool_used_length_mm', float('nan')):.1f} mm of the tool it uses "
             "(contact model, against an even stroke's form)" if form
             else f"over |U2| <= {R * (1 - MARGIN) * 1e3:.1f} mm (point-contact model)")
    txt = f"tool wear is not uniform along the tool axis: CV {w:.3f} {where} (limit {WEAR_CV_LIMIT})"
    if kind == "trochoid":
        return [Advice(txt + "; the Spade pattern wears the tool evenly (same U1)", w_key, "lower",
                       {"pattern.type": "spade"})]
    if delta > 0:
        t_sharp = _sharp_loop_time(corner, cell.process.loop_time, delta, cell)
        more, ch = _longer_loop(t_sharp * 1.02, loop_time_cap)
        return [Advice(txt + f"; the corner rounding makes the stroke dwell at its ends: sharp corners hold "
                       f"from a loop time of {t_sharp:.2f} s{more}", w_key, "lower", ch)]
    return []


def _ideal_advice(analysis: Analysis, cell, corner, loop_time_cap, commanded=None) -> list[Advice]:
    """The paper's ideal: time at the stroke ends, the realized motion against the analytic
    densities, footprints deeper than modelled."""
    m, R, kind, delta = analysis.metrics, analysis.R, analysis.pattern, analysis.corner
    out: list[Advice] = []
    outer, outer_i = m.get("wear_outer_share", np.nan), m.get("wear_outer_share_ideal", np.nan)
    if np.isfinite(outer) and outer - outer_i > OUTER_SHARE_GAP and delta > 0 and kind != "trochoid":
        t_sharp = _sharp_loop_time(corner, cell.process.loop_time, delta, cell)
        lo, hi = getattr(corner, "radius_min_m", None), getattr(corner, "radius_m", None)
        size = (f"{lo * 1e3:.2f}–{hi * 1e3:.2f} mm per corner, {_radius(R, delta) * 1e3:.2f} mm on average"
                if lo is not None and hi is not None and hi > lo else f"{_radius(R, delta) * 1e3:.2f} mm")
        more, ch = _longer_loop(t_sharp * 1.02, loop_time_cap)
        out.append(Advice(f"the corner rounding ({size}) spends {outer:.2f} of the polishing "
                          f"time in the outer 10 % of the stroke (ideal {outer_i:.2f}); sharp corners hold from a "
                          f"loop time of {t_sharp:.2f} s{more}", "wear_outer_share", "lower", ch))
    out += _departure_advice(analysis, commanded)
    if m.get("truncated_share", 0) > 0:
        out.append(Advice(f"contact deeper than modelled in {m['truncated_share'] * 100:.1f} % of the samples; "
                          "the removal map underestimates there (raise ContactModel.depth_cap)", "truncated_share"))
    return out


def _departure_advice(analysis: Analysis, commanded) -> list[Advice]:
    """The robot's departure from its own toolpath's pattern (:func:`commanded_errors`); without the
    toolpath, the departure from the analytic pattern at pass 0's mean blend, said as such."""
    m = analysis.metrics
    if commanded is not None:
        err, per = commanded_errors(analysis, *commanded)
        if not (np.isfinite(err) and err > 2 * IDEAL_TOLERANCE):
            return []
        return [Advice(f"the robot departs from its toolpath's pattern: wear density {err:.3f} and covering {per:.3f} "
                       "(total-variation distance) from those of the toolpath it was given (its own corner rounding, "
                       "u ∝ t): look at the rate and the IK errors", "wear_error")]
    err = m.get("wear_error", 0.0)
    if not (np.isfinite(err) and err > 2 * IDEAL_TOLERANCE):
        return []
    return [Advice(f"the realized motion departs from the ideal pattern (the analytic one at pass 0's mean corner "
                   f"blend, so per-corner rounding counts too): wear density {err:.3f} and covering "
                   f"{m.get('periodic_error', float('nan')):.3f} (total-variation distance)", "wear_error")]


def _timing_advice(cell, timing: dict | None, loop_time_cap) -> list[Advice]:
    """The time law: a loop time that breaks ``u`` proportional to time."""
    if not timing:
        return []
    T = cell.process.loop_time
    e = timing.get("time_proportionality_error")
    if not (e is not None and np.isfinite(e) and e > PROPORTIONALITY_LIMIT):
        return []
    share = timing.get("time_share_off_rate")
    tmin = timing.get("min_loop_time_s", timing.get("min_feasible_loop_time_s"))
    s = (f"loop time {T:g} s breaks u ∝ t: max |du/dt·T - 1| = {e * 100:.1f} %")
    if share is not None and np.isfinite(share):
        s += f" over {share * 100:.1f} % of the polishing time"
    ch: dict = {}
    if tmin is not None and np.isfinite(tmin) and float(tmin) * 1.02 > T:
        more, ch = _longer_loop(float(tmin) * 1.02, loop_time_cap)
        s += f"; the robot holds the rate from a loop time of {tmin:.3f} s{more}"
    elif tmin is not None and np.isfinite(tmin):  # the loop time is long enough: the rate breaks elsewhere
        s += f", though the passes hold it from a loop time of {tmin:.3f} s: see the timing lines"
    return [Advice(s, "time_proportionality_error", "lower", ch)]


def _longer_loop(T: float, cap: tuple[float, str] | None) -> tuple[str, dict]:
    """(text to add, cell change) for advising the loop time ``T`` [s]: the change, unless a pass
    would then no longer fit one piece of a program format (``cap``: its longest loop time)."""
    if cap is None or T <= cap[0]:
        return "", {"process.loop_time": round(T, 3)}
    return (f"; but beyond {cap[0]:.3f} s the longest pass no longer fits one {cap[1]} program piece "
            f"(a pass is never split): shorten the passes first"), {}


def _radius(R: float, delta: float) -> float:
    """Corner rounding radius ``v²/A = 4Rδ/(1 - 2δ)`` [m] of a blend of half-width ``δ`` [loops]."""
    return 4 * R * delta / (1 - 2 * delta) if delta > 0 else 0.0


def _sharp_loop_time(corner, T: float, delta: float, cell) -> float:
    """Loop time [s] from which sharp corners hold: the plan's own figure when given, else the
    scaling of the planner (acceleration at a blend ∝ 1/(δ T²); a sharp corner sampled at ``n``
    samples per loop behaves like ``δ ≈ 1/(2n)``)."""
    sharp = getattr(corner, "sharp", None)
    if sharp is not None and np.isfinite(getattr(sharp, "min_feasible_loop_time_s", np.nan)):
        return float(sharp.min_feasible_loop_time_s)
    t = getattr(corner, "sharp_loop_time_s", None)
    if t is not None and np.isfinite(t):
        return float(t)
    return float(T * np.sqrt(2 * cell.pattern.samples_per_loop * delta))


def _dip_place(cm: ContactMap) -> str:
    """Where the deepest dip of the across profile is: at the pass centres or between passes."""
    p, b = cm.across_profile, cm.grid.b
    ok = np.isfinite(p)
    if not ok.any() or len(cm.pass_centres) < 2:
        return "across the band"
    c = np.asarray(cm.pass_centres)
    pp, bb = p[ok], b[ok]
    inner = (bb > c[0] + 0.25 * np.diff(c).min()) & (bb < c[-1] - 0.25 * np.diff(c).min())
    if not inner.any():
        return "across the band"
    bmin = bb[inner][np.argmin(pp[inner])]
    d = np.min(np.abs(c - bmin))
    return "at the pass centres" if d < 0.25 * np.diff(c).min() else "between passes"


def _stripe_step(analysis: Analysis, cell, step: float,
                 limit: float = STRIPE_LIMIT) -> tuple[float, float] | None:
    """The largest step-over [m] at most ``step`` whose predicted stripe ratio meets ``limit``
    (with a margin of 0.05), and that ratio. Prediction: the across profile of the band is the sum of one
    pass's profile shifted by the step-over; one pass's profile is the contact model run on the
    middle pass alone. Candidates: ``2R/k`` (flat for a uniform U2 density) and a scan."""
    cm = analysis.contact
    if cm is None:
        return None
    c = cm.pass_centres
    if len(c) < 2:
        return None
    mid = sorted(np.unique(analysis.coords.pass_index))[len(c) // 2]
    prof = _pass_profile(analysis, cell, int(mid))
    if prof is None:
        return None
    h = cm.grid.spacing
    n = len(c)
    R = analysis.R
    cands = sorted({*(2 * R / k for k in range(1, 64) if 2 * R / k <= step + 1e-12),
                    *np.linspace(step, step / 2, 41)}, reverse=True)
    target = min(1.0, limit + 0.05)
    for s_ in cands:
        if s_ < step / 2 - 1e-12:
            break
        r = _stripe_ratio_of(prof, s_, h, max(n, int(np.ceil(n * step / s_))))
        if np.isfinite(r) and r >= target:
            return float(s_), float(r)
    return None


def _pass_profile(analysis: Analysis, cell, index: int) -> np.ndarray | None:
    """Across-carrier removal profile of pass ``index`` alone over its steady rows (grid spacing):
    the contact model run on that pass's samples only."""
    cm, motion = analysis.contact, analysis.motion
    if motion is None or cm is None or cm.along_profile is None:
        return None
    keep = np.where(motion.pass_index == index, index, -1)
    one = ToolMotion(motion.t, motion.positions, motion.axes, keep, motion.dt)
    model = ContactModel.from_cell(cell)
    single = contact_map(one, cm.grid, cell.tool, model, R=analysis.R)
    rows = np.isfinite(cm.along_profile)
    if not rows.any():
        return None
    v = cm.grid.valid[rows]
    prof = np.where(v, single.removal[rows], 0.0).sum(0) / np.maximum(v.sum(0), 1)
    nz = np.flatnonzero(prof > 1e-6 * prof.max()) if prof.max() > 0 else np.zeros(0, int)
    if not len(nz):
        return None
    return prof[nz[0]:nz[-1] + 1]
