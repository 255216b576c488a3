"""The start configuration of a pass, chosen on purpose (:func:`choose_start`).

Each pass is warm-started from a configuration chosen on purpose: seeds from home or the previous
pass's end and their elbow / wrist variants, times a set of candidate spindle rolls, scored by
clearance (coal distances of every environment and self pair on the cell model,
:meth:`~robotpolish.model.scene.CellModel.clearance`), joint-limit margin, manipulability and distance
from the previous configuration, with a coarse preview of the whole pass. A :class:`StartHint`
carries the chosen branch and roll to the next pass, which takes them without a search when they
still fit. The previewed candidates and their scores are returned as a table (``PassJoints.starts``)
so the report can say why a roll was chosen.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from robotpolish.planning.ik.geometry import normalize, reference_x, rotate_about, signed_angle
from robotpolish.planning.ik.reach import pose_errors
from robotpolish.planning.ik.solver import CellIK

log = logging.getLogger(__name__)


def _seed_variants(q: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> list[np.ndarray]:
    """Seeds on other branches: elbow mirrored (q2 + q3, -q3), wrist flipped (q4 + pi, -q5, q6 + pi)."""
    out = [q.copy()]
    e = q.copy()
    e[1], e[2] = q[1] + q[2], -q[2]
    out.append(e)
    for base in (q, e):
        w = base.copy()
        w[3] += math.pi
        w[4] = -base[4]
        w[5] += math.pi
        for j in (3, 5):  # bring back into the limits by whole turns
            while w[j] > upper[j]:
                w[j] -= 2 * math.pi
            while w[j] < lower[j]:
                w[j] += 2 * math.pi
        out.append(w)
    return [np.clip(s, lower, upper) for s in out]


def _start_score(margin, man, dist, clear=np.inf, clearance_ref=0.02, clearance_weight=1.0):
    """Score of a start: joint-limit margin [rad] (capped at 1), task manipulability [-] (capped
    at 0.1), distance from the previous configuration at full speed [s] (capped at 5) and the
    clearance [m] (``clearance_weight`` per ``clearance_ref``, within [0, ``clearance_ref``];
    minus 5 when a pair touches or penetrates, so any clear candidate beats any colliding one,
    and among colliding ones the other figures decide)."""
    clear = np.asarray(clear, float)
    c = clearance_weight * np.clip(clear / clearance_ref, 0.0, 1.0) - 5.0 * (clear <= 0.0)
    return np.minimum(margin, 1.0) + 2.0 * np.minimum(man / 0.1, 1.0) - 0.2 * np.minimum(dist, 5.0) + c


def _clearance(ik: CellIK, Q) -> tuple[np.ndarray, np.ndarray]:
    """Clearance [m] and binding pair index of configurations ``Q`` (n, 6) on the cell model
    (inf and -1 when the model has no :meth:`~robotpolish.model.scene.CellModel.clearance`)."""
    f = getattr(ik.cell_model, "clearance", None)
    if f is None or ik.options.clearance_weight <= 0:
        return np.full(len(Q), np.inf), np.full(len(Q), -1)
    return f(Q)


def _pair_name(ik: CellIK, i: int) -> str:
    names = getattr(ik.cell_model, "pair_names", None)
    return "" if i < 0 or names is None else " <-> ".join(names[i])


def _preview_score(ik: CellIK, pass_, q, x_ref, dist, dt, samples_per_loop) -> tuple[float, float, dict]:
    """Coarse preview of a pass from start ``q`` (a few waypoints per loop, 3 solves each).

    Returns:
        score (start score with the preview's worst margin, manipulability and clearance, minus
        10 per share of missed preview waypoints), share of missed preview waypoints, and the
        figures: ``limit_margin_rad``, ``task_manipulability``, ``clearance_mm`` and ``pair``
        (where the clearance binds), ``distance_s``, ``miss``.
    """
    o = ik.options
    step = max(1, samples_per_loop // max(o.preview_per_loop, 1))
    sub = np.arange(0, len(pass_), step)
    if sub[-1] != len(pass_) - 1:
        sub = np.r_[sub, len(pass_) - 1]
    Ps, As = pass_.positions[sub], pass_.axes[sub]
    Qp, _ = ik.follow(Ps, As, x_ref, q, dt, solves=3, velocity_limits=False)
    pe, ae = pose_errors(ik, Qp, Ps, As)
    every = max(1, len(Qp) // 40)
    _, _, Jp, _ = ik.figures(Qp[::every])
    m_p = np.minimum(Qp - ik.lower, ik.upper - Qp).min()
    man_p = ik.task_manipulability(Jp, As[::every]).min()
    rows = np.unique(np.r_[np.arange(0, len(Qp), max(1, len(Qp) // max(o.clearance_samples, 1))), len(Qp) - 1])
    cl, pair = _clearance(ik, Qp[rows])
    k = int(np.argmin(cl))
    clear = float(cl[k])
    miss = float(np.mean((pe > 1e-3) | (ae > 1e-2)))
    score = float(_start_score(m_p, man_p, dist, clear, o.clearance_ref, o.clearance_weight)) - 10.0 * miss
    figs = {"limit_margin_rad": float(m_p), "task_manipulability": float(man_p),
            "clearance_mm": 1e3 * clear if np.isfinite(clear) else None, "pair": _pair_name(ik, int(pair[k])),
            "distance_s": float(dist), "miss": miss}
    return score, miss, figs


@dataclass(frozen=True)
class StartHint:
    """What the previous pass started with, offered to :func:`choose_start` as first candidate.

    Attributes:
        roll: spindle roll of the start: angle of the tcp x axis about the tool axis from the
            pass's roll-zero direction (world -z projected normal to the axis) [rad].
        branch: branch words of the start without the roll (``shoulder ..., elbow ..., wrist ...``).
        score: preview score the start was chosen with [-].
        clear: whether that start's preview was clear of every body (a pass whose start collided
            does not make the next pass leave its branch for clearance: the program collides
            already, and continuity decides).
    """

    roll: float
    branch: str
    score: float
    clear: bool = True


def choose_start(
    ik: CellIK,
    pass_,
    q_previous: np.ndarray,
    *,
    dt: float,
    samples_per_loop: int,
    hint: StartHint | None = None,
) -> tuple[np.ndarray, np.ndarray, str]:
    """Choose the start configuration of a pass on purpose.

    Seeds are ``q_previous`` (home for the first pass, the previous pass's end after) and the
    robot's home, each with its elbow-mirrored and wrist-flipped variants; each seed is solved at
    ``options.n_rolls`` spindle rolls (tcp x about the tool axis). Candidates that reach the first
    pose are scored by joint-limit margin, task manipulability and distance from ``q_previous``;
    the best few are previewed along the pass (a few waypoints per loop) and scored again with the
    worst margin and manipulability of the preview.

    With a ``hint`` (the previous pass's start: passes of a raster are alike), the first candidate
    is ``q_previous`` solved at the hint's roll. When it stays on the hint's branch, its preview
    misses nothing and scores at least ``hint.score - options.start_reuse_slack``, it is taken
    and the search above is skipped.

    Returns:
        q (6,) start configuration [rad], x_ref (3,) reference tcp x direction [-], branch text.
    """
    return choose_start_and_hint(ik, pass_, q_previous, dt=dt, samples_per_loop=samples_per_loop, hint=hint)[:3]


def _is_clear(figs: dict) -> bool:
    """Whether a preview's clearance (``figs["clearance_mm"]``, None: not measured) is above 0."""
    return figs["clearance_mm"] is None or figs["clearance_mm"] > 0


def _row(text, roll, score, figs, chosen, how) -> dict:
    """One row of the start table (``PassJoints.starts``)."""
    return {"branch": _branch_words(text), "roll_deg": round(math.degrees(roll) % 360.0, 3), "score": round(score, 4),
            **figs, "chosen": chosen, "how": how}


def _branch_words(text: str) -> str:
    """The branch words of a :meth:`CellIK.branch_label` without the spindle roll."""
    return text.split(", spindle roll")[0]


def _roll_and_label(ik: CellIK, q, x_ref, xr0, a0) -> tuple[float, str]:
    """Spindle roll [rad] of tcp x direction ``x_ref`` from roll zero ``xr0`` about the tool axis
    ``a0``, and the branch label of configuration ``q`` with that roll."""
    roll = float(signed_angle(xr0[None], x_ref[None], a0[None])[0])
    return roll, ik.branch_label(q, math.degrees(roll) % 360.0)


def _distinct(C: np.ndarray) -> np.ndarray:
    """The rows of ``C`` (n, 6) [rad] without duplicates (a configuration reached from several
    seeds: within 1e-3 rad of an earlier row), in order."""
    keep: list[int] = []
    for i, q in enumerate(C):
        if all(np.max(np.abs(q - C[k])) > 1e-3 for k in keep):
            keep.append(i)
    return C[keep]


def choose_start_and_hint(
    ik: CellIK, pass_, q_previous, *, dt, samples_per_loop, hint=None, rank: int = 0
) -> tuple[np.ndarray, np.ndarray, str, StartHint | None, tuple]:
    """:func:`choose_start`, also returning the :class:`StartHint` for the next pass (None when no
    candidate reaches the first pose) and the table of the previewed candidates (dicts: branch,
    roll_deg, score, clearance_mm, pair, limit_margin_rad, task_manipulability, distance_s, miss,
    chosen, how), best first.

    ``rank`` > 0 skips the hint and takes the ``rank``-th best previewed candidate (0 = the best):
    the search before failing of :mod:`robotpolish.pipeline` asks for the alternatives this way.
    """
    o = ik.options
    p0, a0 = pass_.positions[0], normalize(pass_.axes[0])
    xr0 = reference_x(a0)
    q_previous = np.asarray(q_previous, float)
    table = []
    if hint is not None and o.start_reuse_slack >= 0 and rank == 0:
        x = rotate_about(xr0, a0, hint.roll)
        q, pe, ae = ik.solve_pose(p0, a0, q_previous, x_axis=x, roll_weight=1.0, iterations=150)
        if pe <= o.tol_position and ae <= o.tol_axis:
            x_ref = ik.tcp_poses(q[None])[1][0][:, 0]
            roll, text = _roll_and_label(ik, q, x_ref, xr0, a0)
            dist = float(np.max(np.abs(q - q_previous) / ik.velocity))
            s, miss, figs = _preview_score(ik, pass_, q, x_ref, dist, dt, samples_per_loop)
            clear_ok = _is_clear(figs) or not hint.clear
            if (_branch_words(text) == hint.branch and miss == 0 and clear_ok
                    and s >= hint.score - o.start_reuse_slack):
                log.info("pass %d start: %s (previous pass's roll and branch, score %.3f)", pass_.index, text, s)
                row = _row(text, roll, s, figs, True, "previous pass's roll and branch")
                nxt = StartHint(roll, _branch_words(text), max(s, hint.score), _is_clear(figs))
                return q, x_ref, text, nxt, (row,)
            table.append(_row(text, roll, s, figs, False, "previous pass's roll and branch"))
            log.debug("pass %d: previous start does not carry over (score %.3f, miss %.2f)", pass_.index, s, miss)
    seeds = _seed_variants(q_previous, ik.lower, ik.upper)
    if not np.allclose(q_previous, ik.home):
        seeds += _seed_variants(ik.home, ik.lower, ik.upper)
    rolls = np.arange(o.n_rolls) * (2 * math.pi / o.n_rolls)
    cands = []
    for seed in seeds:
        for r in rolls:
            x = rotate_about(xr0, a0, float(r))
            q, pe, ae = ik.solve_pose(p0, a0, seed, x_axis=x, roll_weight=1.0, iterations=150)
            if pe <= o.tol_position and ae <= o.tol_axis:
                cands.append(q)
    if not cands:
        log.warning("pass %d: no start candidate reaches the first pose; starting from the previous configuration",
                    pass_.index)
        return q_previous, xr0, "no branch reaches the first pose", None, tuple(table)
    C = _distinct(np.array(cands))
    margin = np.minimum(C - ik.lower, ik.upper - C).min(axis=1)
    _, R, J, _ = ik.figures(C)
    man = ik.task_manipulability(J, np.broadcast_to(a0, (len(C), 3)))
    dist = np.max(np.abs(C - q_previous) / ik.velocity, axis=1)  # [s] at full speed
    clear0, _ = _clearance(ik, C)  # at the first pose: colliding starts fall back in the order

    s0 = _start_score(margin, man, dist, clear0, o.clearance_ref, o.clearance_weight)
    order = np.argsort(-s0)[: max(o.preview_candidates, rank + 1)]
    # coarse preview of the pass from each of the best candidates
    previewed = []
    for c in order:
        s, _, figs = _preview_score(ik, pass_, C[c], R[c][:, 0], dist[c], dt, samples_per_loop)
        previewed.append((s, int(c), figs))
    previewed.sort(key=lambda t: -t[0])
    pick = min(rank, len(previewed) - 1)
    best_s, best, _ = previewed[pick]
    q = C[best]
    x_ref = R[best][:, 0]
    roll, text = _roll_and_label(ik, q, x_ref, xr0, a0)
    for k, (s, c, figs) in enumerate(previewed):
        r_c, t_c = _roll_and_label(ik, C[c], R[c][:, 0], xr0, a0)
        table.append(_row(t_c, r_c, s, figs, k == pick, f"search ({len(C)} candidates)"))
    log.info("pass %d start: %s (%d candidates, score %.3f, rank %d)", pass_.index, text, len(C), best_s, pick)
    nxt = StartHint(roll, _branch_words(text), float(best_s), _is_clear(previewed[pick][2]))
    return q, x_ref, text, nxt, tuple(table)
