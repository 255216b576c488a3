"""The planning stages of a cell: toolpath -> IK -> timing, with the corner rounding chosen.

:func:`plan_motion` runs the stages and returns a :class:`Motion`; it raises only for bad input.
Whether the motion may be exported is for the checks to say (:mod:`robotpolish.pipeline`).

Corner rounding (Spade and Triangular): chosen by :func:`robotpolish.planning.corners.corner_search` (the
smallest rounding that holds the rate, found continuously).

Search before failing (:func:`screen_motion`, :func:`alternatives`): a motion is screened cheaply
(coal clearance of every environment and self pair along each pass and each link move, and the
abrasive's plunge into the part in the link moves next to a pass); where it fails,
:func:`robotpolish.pipeline.plan` tries the alternatives in a bounded, reported order: the failing
pass's next-best start candidates (other roll and branch), then higher approach/retract lifts
(another link-move transit), and keeps the first that screens clean (else the motion as planned).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from robotpolish.cell.spec import Cell
from robotpolish.errors import RobotpolishError
from robotpolish.model.scene import CellModel, build_cell_model
from robotpolish.planning.corners import (
    MAX_CORNER,
    CornerRounding,
    ProbeRequest,
    SolveRequest,
    corner_search,
)
from robotpolish.planning.ik import (
    CellIK,
    IKOptions,
    JointPath,
    PassEnds,
    approach_configurations,
    flange_off_axis,
    reach_report,
    resolve_pass,
    resolved_joints,
    solve_pass,
    solve_toolpath,
)
from robotpolish.planning.patterns import corner_quarters, corner_widths
from robotpolish.planning.timing import JointLimits, TimedProgram, max_uniform_rate, pass_spline, time_program
from robotpolish.planning.toolpath import Toolpath, build_toolpath
from robotpolish.planning.trajectory import Segment, Station, Trajectory

log = logging.getLogger(__name__)



@dataclass(frozen=True)
class Motion:
    """What the planning stages produced for one cell.

    Attributes:
        cell, cell_model, toolpath, joint_path: the stage values.
        ends: approach/retract configurations per pass.
        program: the timed program; ``trajectory`` is ``program.trajectory``, what is exported.
        reach: :func:`robotpolish.planning.ik.reach_report` of the joint path, plus ``approach_retract``
            (the approach and retract poses the IK could not reach).
        corner: the corner rounding chosen.
        limits: the joint limits the program was timed against (scaled by the cell's ``limits``).
        stage_seconds: wall time per stage [s].
        ik_options: the IK options it was solved with (``start_ranks``: the alternatives asked).
        search: the alternatives tried before this motion was kept, in order (dicts from
            :func:`robotpolish.pipeline.plan`'s search: ``alternative``, ``ok``, ``min_clearance_mm``,
            ``pair``, ``where``, ``max_plunge_mm``, ``seconds``, ``kept``); empty when the first
            motion screened clean.
        transits: the transit configurations above each pass's start and end ((n, dof) arrays
            [rad]), or None without transits.
        vias: link move label (:attr:`~robotpolish.planning.trajectory.Segment.label`) -> the via
            configurations it goes through (a way around an obstacle).
    """

    cell: Cell
    cell_model: CellModel
    toolpath: Toolpath
    joint_path: JointPath
    ends: tuple[PassEnds, ...]
    program: TimedProgram
    trajectory: Trajectory
    reach: dict
    corner: CornerRounding
    limits: JointLimits
    stage_seconds: dict = field(default_factory=dict)
    ik_options: IKOptions | None = None
    search: tuple = ()
    transits: tuple | None = None
    vias: dict = field(default_factory=dict)


def _resolve_each(ik: CellIK, todo, dt: float, samples_per_loop: int) -> list:
    """Each ``(k, pass, previous pass joints, q_previous)`` of ``todo`` solved again: from its previous
    solution (:func:`~robotpolish.planning.ik.resolve_pass`), else followed with placo from ``q_previous``."""
    return [resolve_pass(ik, p, old) or solve_pass(ik, p, dt=dt, samples_per_loop=samples_per_loop, q_previous=q)
            for _, p, old, q in todo]


def plan_motion(cell: Cell, *, cell_model: CellModel | None = None, progress=None, executor=None,
                ik_options: IKOptions | None = None) -> Motion:
    """Run toolpath -> IK -> timing for a cell.

    Args:
        cell_model: a prebuilt cell model to reuse (else built here).
        progress: optional ``progress(stage, done, total)`` callback for long stages.
        executor: where the IK may solve half of the passes meanwhile
            (:mod:`robotpolish.runtime.executors`); None: everything here.
        ik_options: :class:`~robotpolish.planning.ik.IKOptions` (e.g. ``start_ranks`` of the search).
    """
    secs = {}
    t0 = time.perf_counter()
    cm = cell_model or build_cell_model(cell)
    secs["model"] = time.perf_counter() - t0
    limits = JointLimits.from_robot(cm.robot, cell.limits.velocity_scale, cell.limits.acceleration_scale)
    ik = CellIK(cm, ik_options)
    loop_time = cell.process.loop_time
    cb = (lambda d, n: progress("IK", d, n)) if progress else None

    def solve(request: SolveRequest, previous):
        t = time.perf_counter()
        tp = build_toolpath(cell, corner=request.corner)
        secs["toolpath"] = secs.get("toolpath", 0.0) + time.perf_counter() - t
        t = time.perf_counter()
        if not request.again:
            jp = solve_toolpath(cm, tp, loop_time=loop_time, progress=cb, ik=ik, executor=executor)
        else:  # these passes (default: all) again, from their previous solution; the others as they were
            jp = _solve_again(ik, tp, previous[1], request.only, loop_time, executor)
        secs["ik"] = secs.get("ik", 0.0) + time.perf_counter() - t
        return tp, jp

    def probe(request: ProbeRequest):
        t = time.perf_counter()
        spl = cell.pattern.samples_per_loop
        pj = request.pass_joints
        i0, i1 = int(round(request.u0 * spl)), int(round(request.u1 * spl))
        e = request.geometry.evaluate(np.arange(i0, i1 + 1) / spl)
        x_ref = ik.tcp_poses(pj.q[i0][None])[1][0, :, 0]  # keep the spindle roll of pj
        Q, _ = ik.follow(e["positions"], e["axes"], x_ref, pj.q[i0], loop_time / spl)
        secs["ik"] = secs.get("ik", 0.0) + time.perf_counter() - t
        return e["u"], Q

    # the corner loop: toolpath -> IK -> corners -> toolpath, until the corner search is done
    search = corner_search(cell, limits)
    request, solved = next(search), None
    while True:
        try:
            if isinstance(request, ProbeRequest):
                request = search.send(probe(request))
            else:
                solved = solve(request, solved)
                request = search.send(solved)
        except StopIteration as done:
            tp, jp, corner = done.value
            break

    t = time.perf_counter()
    ends = approach_configurations(cm, tp, jp, cell.process.approach, ik=ik)
    high = None
    if cell.process.clearance > 0:  # transit points above the approach points, same branch
        high = approach_configurations(cm, tp, jp, cell.process.approach + cell.process.clearance, ik=ik)
    secs["ik"] += time.perf_counter() - t
    reach = reach_report(jp)
    bad_ends = [{"pass": e.index, "which": w, "position_error_m": float(e.position_error[k]),
                 "axis_error_deg": float(np.degrees(e.axis_error[k]))}
                for e in ends + (high or ()) for k, w in enumerate(("approach", "retract"))
                if e.position_error[k] > 1e-5 or e.axis_error[k] > np.radians(0.01)]
    reach["approach_retract"] = bad_ends
    if bad_ends:
        reach["ok"] = False

    t = time.perf_counter()
    transits = None if high is None else (np.array([e.approach for e in high]), np.array([e.retract for e in high]))
    program = _time(cell, cm, jp, ends, limits, transits, {})
    secs["timing"] = time.perf_counter() - t
    return Motion(cell, cm, tp, jp, tuple(ends), program, program.trajectory, reach, corner, limits, secs,
                  ik.options, transits=transits)



def _solve_again(ik: CellIK, tp: Toolpath, previous: JointPath, only, loop_time: float, executor) -> JointPath:
    """The passes of ``only`` (None: all) solved again on the toolpath ``tp``, each from its
    previous solution, half of them on the executor's second core; the other passes as they were."""
    passes = list(previous.passes)
    todo = [(k, p, passes[k], passes[k - 1].q[-1] if k else ik.home) for k, p in enumerate(tp.passes)
            if only is None or p.index in only]
    dt = loop_time / tp.samples_per_loop
    half = len(todo) // 2 if executor is not None and executor.workers > 1 and len(todo) > 1 else 0
    call = executor.submit(_resolve_each, ik, todo[:half], dt, tp.samples_per_loop) if half else None
    done = _resolve_each(ik, todo[half:], dt, tp.samples_per_loop) + (call.result() if call else [])
    for (k, _, _, _), pj in zip(todo[half:] + todo[:half], done):
        passes[k] = pj
    return replace(previous, passes=tuple(passes))

def _time(cell, cm, jp, ends, limits, transits, vias) -> TimedProgram:
    return time_program(jp, np.array([e.approach for e in ends]), np.array([e.retract for e in ends]),
                        cm.home, limits, cell.process.loop_time, cell.export.sample_time,
                        clearance_start=None if transits is None else transits[0],
                        clearance_end=None if transits is None else transits[1], vias=vias)


def retime(motion: Motion, vias: dict) -> Motion:
    """``motion`` timed again with its link moves through ``vias`` (label -> configurations), the
    joint path and the passes unchanged."""
    t = time.perf_counter()
    program = _time(motion.cell, motion.cell_model, motion.joint_path, motion.ends, motion.limits, motion.transits,
                    vias)
    secs = {**motion.stage_seconds, "timing": motion.stage_seconds.get("timing", 0.0) + time.perf_counter() - t}
    return replace(motion, program=program, trajectory=program.trajectory, vias=dict(vias), stage_seconds=secs)


#: joints whose angle via points change (the shoulder lift and the elbow of a 6-axis arm), and by
#: how much [rad], both ways, from the middle of the link move
VIA_JOINTS = (1, 2)
VIA_STEPS = (0.3, 0.6, 1.0)
#: random via candidates about the move (one or two via points each), from a fixed seed
VIA_RANDOM = 120
VIA_SEED = 20261215
#: configurations per straight half of a via candidate's path checked for collision
VIA_SAMPLES = 40


def _rest_states(motion: Motion, segment: Segment):
    """The configurations a rest-to-rest link move ``segment`` (between ``home``, ``clearance``,
    ``clearance_end``, ``approach`` and ``retract`` stations) starts and ends at, or None."""
    def state(st: Station):
        if st.kind == "home":
            return motion.cell_model.home
        if st.index is None or st.kind not in ("clearance", "clearance_end", "approach", "retract"):
            return None
        if st.kind in ("clearance", "clearance_end"):
            side = 1 if st.kind == "clearance_end" else 0
            return None if motion.transits is None else motion.transits[side][st.index]
        e = motion.ends[st.index]
        return e.approach if st.kind == "approach" else e.retract

    if segment.kind != "link":
        return None
    a, b = state(segment.start), state(segment.end)
    return None if a is None or b is None else (np.asarray(a, float), np.asarray(b, float))


def segment_named(motion: Motion, label: str) -> Segment | None:
    """The program segment whose :attr:`~robotpolish.planning.trajectory.Segment.label` is ``label``."""
    return next((s.segment for s in motion.program.segments if s.label == label), None)


def via_points(motion: Motion, segment: Segment | str):
    """Via configurations that take the rest-to-rest link move ``segment`` (or the one of that
    label) around what it hits.
    Candidates: one via point, the move's middle with the shoulder lift or the elbow moved; or two,
    both ends moved by the same shoulder-lift and elbow offsets (the arm lifted away from the
    part, the other joints turned up there, then down). Each is checked for collision along every
    straight piece of its joint path (``VIA_SAMPLES`` configurations a piece, the real part); the
    one clearest of everything wins. Returns ``(vias [(dof,) rad], clearance [m], candidates
    tried)``, or ``(None, None, tried)`` when none is clear or the move is not rest-to-rest."""
    cm = motion.cell_model
    seg = segment_named(motion, segment) if isinstance(segment, str) else segment
    ends = None if seg is None else _rest_states(motion, seg)
    if ends is None:
        return None, None, 0
    qa, qb = ends
    return _clearest_vias(cm, qa, qb, _via_candidates(qa, qb))


def _via_candidates(qa: np.ndarray, qb: np.ndarray) -> list[list[np.ndarray]]:
    """The via point candidates of the move ``qa`` -> ``qb`` [rad], in the order tried (see
    :func:`via_points`)."""
    candidates = []
    for j in VIA_JOINTS:  # one via point: the middle of the move with one joint moved
        for step in VIA_STEPS:
            for sign in (1.0, -1.0):
                v = 0.5 * (qa + qb)
                v[j] += sign * step
                candidates.append([v])
    for d1 in (-1.0, -0.6, -0.3, 0.0, 0.3, 0.6, 1.0):  # two: lifted away from both ends, the rest turned there
        for d2 in (-1.0, -0.6, -0.3, 0.0, 0.3, 0.6, 1.0):
            if d1 == d2 == 0.0:
                continue
            d = np.zeros_like(qa)
            d[VIA_JOINTS[0]], d[VIA_JOINTS[1]] = d1, d2
            candidates.append([qa + d, qb + d])
    rng = np.random.default_rng(VIA_SEED)  # then random ones about the move, the same every run
    for _ in range(VIA_RANDOM):
        f = rng.uniform(0.2, 0.8)
        v = qa + f * (qb - qa) + rng.normal(0.0, 0.6, len(qa))
        w = v + (qb - qa) * rng.uniform(0.1, 0.4) + rng.normal(0.0, 0.3, len(qa))
        candidates.append([v] if rng.uniform() < 0.5 else [v, w])
    return candidates


def _clearest_vias(cm: CellModel, qa: np.ndarray, qb: np.ndarray, candidates):
    """The candidate within the joint limits whose straight joint pieces are clearest of
    everything (none in collision): ``(vias, clearance [m], tried)``, or ``(None, None, tried)``."""
    lo, hi = cm.robot.lower, cm.robot.upper
    s = np.linspace(0.0, 1.0, VIA_SAMPLES)[:, None]
    best: tuple[list | None, float] = (None, -np.inf)
    tried = 0
    for vias in candidates:
        if any(np.any(v < lo) or np.any(v > hi) for v in vias):
            continue
        tried += 1
        nodes = [qa, *vias, qb]
        path = np.concatenate([a + s * (b - a) for a, b in zip(nodes[:-1], nodes[1:])])
        if cm.collides(path).any():
            continue
        c = float(np.min(cm.clearance(path)[0]))
        if c > best[1]:
            best = (vias, c)
    return (best[0], best[1], tried) if best[0] is not None else (None, None, tried)


# --------------------------------------------------------------------------- search before failing

#: clearance at or below which the screen fails a motion [m] (coal distances; a margin over the
#: checks' 0, which sample densely with motion bounds: the checks decide)
SCREEN_CLEARANCE = 1e-3
#: plunge of the abrasive beyond the nominal penetration in a link move that fails the screen [m]
#: (half the checks' ``process_excess_m``)
SCREEN_PLUNGE = 5e-4
#: configurations screened per pass at most
SCREEN_PASS_SAMPLES = 30
#: exported samples screened per link move at most (evenly spread)
SCREEN_LINK_SAMPLES = 40
#: approach lifts tried as other transits, as multiples of the cell's approach distance
TRANSIT_FACTORS = (2.0, 4.0)
#: next-best start candidates tried for the failing pass
START_RANKS = (1, 2)


def _pass_of(segment: Segment, n_passes: int) -> int:
    """Pass a link segment belongs to (:attr:`~robotpolish.planning.trajectory.Segment.pass_index`;
    home to home: the last pass)."""
    i = segment.pass_index
    return n_passes - 1 if i is None else i


def screen_motion(motion: Motion) -> dict:
    """Cheap screen of a motion before the checks (coal distances on the cell model).

    Clearance of every environment and self pair at up to ``SCREEN_PASS_SAMPLES`` waypoints of
    each pass (mesh workpieces by their bounding convex, the mesh below 4 mm); collisions (the real part) at
    ``SCREEN_LINK_SAMPLES`` exported samples of each link move, and the clearance of a move where
    one is found; the abrasive's interference with the part beyond the
    nominal penetration at the samples of the moves leaving and entering a pass where it touches.
    Not a verdict (the checks sample densely with motion bounds); a motion that fails it fails
    the checks.

    Returns:
        ``ok``, ``min_clearance_mm``, ``pair`` and ``where`` (segment) of the smallest clearance,
        ``max_plunge_mm`` (beyond nominal) and ``plunge_where``, ``pass`` (the pass the first
        problem belongs to, or None), ``problem`` (``clearance`` or ``plunge``) and
        ``where_problem`` (its segment), ``seconds``.
    """
    t0 = time.perf_counter()
    cm = motion.cell_model
    best, first = _screen_passes(cm, motion.joint_path)
    best, first, plunge, plunge_where = _screen_links(motion, best, first)
    bad_pass, kind, where = first
    ok = best[0] > SCREEN_CLEARANCE and plunge <= SCREEN_PLUNGE
    return {"ok": bool(ok), "min_clearance_mm": 1e3 * best[0] if np.isfinite(best[0]) else None,
            "pair": cm.describe_pair(best[1]) if best[1] >= 0 else "", "where": best[2],
            "max_plunge_mm": 1e3 * plunge, "plunge_where": plunge_where,
            "pass": None if ok else bad_pass, "problem": None if ok else kind,
            "where_problem": None if ok else where,
            "seconds": time.perf_counter() - t0}


def _screen_passes(cm: CellModel, jp: JointPath) -> tuple[tuple[float, int, str], tuple]:
    """The smallest clearance at up to ``SCREEN_PASS_SAMPLES`` waypoints of each pass, ``(clearance
    [m], pair, where)``, and the first problem, ``(pass, kind, where)`` (Nones without one)."""
    best = (np.inf, -1, "")
    first: tuple = (None, None, None)
    for pj in jp.passes:
        step = max(1, len(pj.q) // SCREEN_PASS_SAMPLES)
        rows = np.unique(np.r_[np.arange(0, len(pj.q), step), len(pj.q) - 1])
        c, w = cm.clearance(pj.q[rows])
        k = int(np.argmin(c))
        if c[k] < best[0]:
            best = (float(c[k]), int(w[k]), f"pass {pj.index}")
        if c[k] <= SCREEN_CLEARANCE and first[0] is None:
            first = (pj.index, "clearance", f"pass {pj.index}")
    return best, first


def _screen_links(motion: Motion, best: tuple, first: tuple) -> tuple:
    """:func:`_screen_passes`'s ``best`` and ``first`` with the link moves screened too (collisions
    at up to ``SCREEN_LINK_SAMPLES`` exported samples; the abrasive's plunge beyond the nominal
    penetration in every link move); and the largest plunge [m] and where."""
    cm, tr = motion.cell_model, motion.trajectory
    nominal = motion.cell.tool.penetration
    plunge, plunge_where = 0.0, ""
    n = len(motion.joint_path.passes)
    for seg in motion.program.segments:
        if seg.kind != "link":
            continue
        m = np.flatnonzero((tr.t >= seg.t0) & (tr.t <= seg.t1))
        if not len(m):
            continue
        if len(m) > SCREEN_LINK_SAMPLES:
            m = m[np.unique(np.linspace(0, len(m) - 1, SCREEN_LINK_SAMPLES).astype(int))]
        Q = tr.q[m]
        if cm.collides(Q).any():  # measured only where something collides (a boolean is ~5x cheaper)
            c, w = cm.clearance(Q)
            k = int(np.argmin(c))
            if c[k] < best[0]:
                best = (float(c[k]), int(w[k]), seg.label)
            if first[0] is None:
                first = (_pass_of(seg.segment, n), "clearance", seg.label)
                best = min(best, (min(float(c[k]), 0.0), int(w[k]), seg.label))
        # every link move: a transit between two walls of a pocket can swing the abrasive through the part
        for i in np.flatnonzero(cm.abrasive_distance(Q) <= 0.0):
            ex = cm.process_interference(Q[i]) - nominal
            if ex > plunge:
                plunge, plunge_where = float(ex), seg.label
        if plunge > SCREEN_PLUNGE and first[0] is None:
            first = (_pass_of(seg.segment, n), "plunge", seg.label)
    return best, first, plunge, plunge_where


def alternatives(motion: Motion, screen: dict):
    """The alternatives to a motion that failed :func:`screen_motion`, in the order tried:
    ``(label, cell, ik_options)``, or ``(label, None, None)`` for one skipped (the label says
    why); bounded (``START_RANKS`` and ``TRANSIT_FACTORS``: 4 at most).

    - the failing pass's next-best start candidates (other spindle roll / branch; the passes after
      it follow from its end as usual), skipped when its start search previewed no other
      candidate clear of every body by ``SCREEN_CLEARANCE``;
    - higher approach / retract lifts (another transit: the link moves leave and reach the part
      more steeply), with the best start choice; only when the problem is in a link move.

    Where the first problem is the abrasive plunging in a link move, the transits come first.

    Skipped, as planning them cannot change the outcome: other ranks when no start candidate
    reached the pass's first pose (every rank starts the same); and where the IK misses pass
    waypoints (:func:`pass_misses`: the reach check fails whatever the link moves do) the transits,
    each start candidate whose preview misses too, and every other roll and branch when the misses
    exceed twice the flange's distance from the tool axis (:func:`_beyond_roll`).
    """
    cell = motion.cell
    base = motion.ik_options or IKOptions()
    k = screen.get("pass")
    starts: list[tuple[str, Cell | None, IKOptions | None]] = []
    transits: list[tuple[str, Cell | None, IKOptions | None]] = []
    out_of_reach = pass_misses(motion)
    if k is not None:
        pj = next((p for p in motion.joint_path.passes if p.index == k), None)
        rows = [r for r in (pj.starts if pj is not None else ()) if r.get("how", "").startswith("search")]
        ranks = list(START_RANKS)
        beyond = _beyond_roll(motion, k, out_of_reach)
        if pj is not None and not any(r["chosen"] for r in pj.starts):
            starts.append((f"pass {k}: other rolls/branches skipped: no start candidate reaches its first pose "
                           "(another rank starts the same)", None, None))
            ranks = []
        elif beyond is not None:
            starts.append((f"pass {k}: other rolls/branches skipped: {beyond}", None, None))
            ranks = []
        elif len(rows) > 1:
            clear = [i for i, r in enumerate(rows) if not r["chosen"] and
                     (r["clearance_mm"] is None or r["clearance_mm"] > 1e3 * SCREEN_CLEARANCE)]
            ranks = clear[: len(START_RANKS)]
            if not ranks:
                best = max((r["clearance_mm"] for r in rows if r["clearance_mm"] is not None), default=None)
                starts.append((f"pass {k}: other rolls/branches skipped: none of its {len(rows)} previewed start "
                               f"candidates is clear (best {best:.1f} mm)" if best is not None else
                               f"pass {k}: other rolls/branches skipped: no other start candidate", None, None))
        for r in ranks:
            if out_of_reach and r < len(rows) and rows[r].get("miss", 0.0) > 0:
                starts.append((f"pass {k}: start candidate {r + 1} skipped: its preview misses "
                               f"{100 * rows[r]['miss']:.0f} % of the pass as well ({out_of_reach})", None, None))
                continue
            rk = tuple((i, v) for i, v in base.start_ranks if i != k) + ((k, r),)
            starts.append((f"pass {k}: start candidate {r + 1} (other roll/branch)", cell,
                           replace(base, start_ranks=rk)))
    in_link = not str(screen.get("where_problem", "")).startswith("pass ") or screen.get("problem") == "plunge"
    for f in TRANSIT_FACTORS:
        a = cell.process.approach * f
        label = f"approach/retract lift {1e3 * a:.0f} mm (other transit)"
        if in_link and out_of_reach:  # the passes miss whatever the transit: the reach check fails anyway
            transits.append((f"{label} skipped: {out_of_reach}; a higher approach moves only the link moves",
                             None, None))
        elif in_link:
            transits.append((label, replace(cell, process=replace(cell.process, approach=a)), base))
    if not in_link:
        transits.append(("other transits skipped: the problem is in the pass itself, not in a link move", None, None))
    yield from (transits + starts if screen.get("problem") == "plunge" else starts + transits)


def pass_misses(motion: Motion) -> str:
    """Words for the pass waypoints the IK misses (the reach check fails on them), or ``""``."""
    bad = motion.reach.get("unreachable") or []
    if not bad:
        return ""
    worst = max(u["max_position_error_m"] for u in bad)
    passes = sorted({u["pass"] for u in bad})
    return (f"pass{'es' if len(passes) > 1 else ''} {', '.join(map(str, passes))} waypoints out of reach "
            f"(error up to {1e3 * worst:.0f} mm)")


def _beyond_roll(motion: Motion, k: int, out_of_reach: str) -> str | None:
    """Why no other spindle roll or branch of pass ``k``'s start can make its waypoints reach, or None:
    they miss by more than twice the flange's distance from the tool axis (:data:`ROLL_MARGIN` more)
    — the most another roll moves the flange (another branch does not move it at all)."""
    if not out_of_reach:
        return None
    miss = max((u["max_position_error_m"] for u in motion.reach["unreachable"] if u["pass"] >= k), default=0.0)
    arm = flange_off_axis(motion.cell_model)
    if arm is None or miss <= 2.0 * arm + ROLL_MARGIN:
        return None
    return (f"{out_of_reach}, more than another roll moves the flange (twice its {1e3 * arm:.0f} mm from the tool "
            "axis)")


#: how much further than another spindle roll moves the flange [m] pass waypoints must be missed for
#: the search to leave the other start candidates out
ROLL_MARGIN = 0.01


def _rounded(toolpath: Toolpath, widths: list) -> Toolpath:
    """``toolpath`` with each pass's corners at ``widths`` (per pass, per quarter loop [loops]): what
    ``build_toolpath(cell, corner=widths)`` gives, on the passes' own carriers (not made again)."""
    geoms = []
    for g, w in zip(toolpath.geometries, widths):
        at = corner_widths(g.kind, g.loops, w)[1]
        geoms.append(replace(g, corner=float(at.mean()) if at.size else 0.0, corners=np.asarray(w, dtype=float)))
    n = toolpath.samples_per_loop
    return replace(toolpath, passes=tuple(g.sample(n) for g in geoms), geometries=tuple(geoms),
                   corner=max((g.largest_corner for g in geoms), default=0.0))


def _widest_loop_time(motion: Motion, tp: Toolpath) -> float:
    """The shortest loop time [s] at which every pass of ``tp`` (the motion's toolpath at other
    corner blends) holds the rate: each pass solved again from the motion's joints, as
    :func:`_solve_again` solves it (exact from the previous solution, else followed with placo),
    without the figures of a plan's pass where the exact solve is taken."""
    ik = CellIK(motion.cell_model, motion.ik_options)
    old = motion.joint_path.passes
    dt = motion.cell.process.loop_time / tp.samples_per_loop
    worst = 0.0
    for k, p in enumerate(tp.passes):
        q = resolved_joints(ik, p, old[k])
        if q is None:  # as _resolve_each: followed with placo from the previous pass's end
            q = solve_pass(ik, p, dt=dt, samples_per_loop=tp.samples_per_loop,
                           q_previous=old[k - 1].q[-1] if k else ik.home).q
        rate = max_uniform_rate(pass_spline(np.asarray(p.u, float), q), motion.limits)
        worst = max(worst, float(rate.min_feasible_loop_time_s))
    return worst


def shortest_loop_time(motion: Motion) -> float:
    """The shortest loop time [s] at which every pass holds the rate (``u`` proportional to time
    within the joint limits). The plan's own figure (``min_feasible_loop_time_s``) is at its corner
    rounding, which the automatic search sizes to the cell's loop time, so it is about the loop
    time itself. With automatic rounding the passes are solved once more with every corner at the
    widest blend (:data:`~robotpolish.planning.corners.MAX_CORNER`; about 0.5 s on the knee cell) and
    the smaller of the two figures is returned: a rounding exists that holds the rate there. The
    trochoid and a rounding from the cell: the plan's own figure (exact)."""
    own = float(motion.program.metrics.get("min_feasible_loop_time_s", np.nan))
    cell = motion.cell
    if (cell.pattern.type == "trochoid" or cell.pattern.corner_radius is not None or not motion.reach.get("ok")
            or not motion.joint_path.passes):
        return own
    widths: Any = []  # per pass, per quarter loop [loops] (corners.SolveRequest's)
    for g in motion.toolpath.geometries:
        w = np.zeros(4 * g.loops + 1)
        q = corner_quarters(g.kind, g.loops)
        w[q[(q > 0) & (q < 4 * g.loops)]] = MAX_CORNER  # as the search: not at the pass's ends
        widths.append(w)
    try:
        widest = _widest_loop_time(motion, _rounded(motion.toolpath, widths))
    except (RobotpolishError, ValueError) as exc:  # no solve of the widest rounding: the plan's own figure
        log.info("shortest loop time: the widest corner rounding did not solve (%s)", exc)
        return own
    return float(min(own, widest)) if np.isfinite(widest) else own
