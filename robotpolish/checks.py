"""Safety checks before export: reach, limits and collisions of the trajectory that is sent.

:func:`verify` looks at the resampled joint trajectory (:class:`robotpolish.trajectory.Trajectory`)
as exported, independently of how it was produced, and densely enough to catch what happens
between samples:

* **reach** (tool poses): forward kinematics at every polishing sample against the toolpath at the
  sample's ``u`` (the continuous toolpath, :func:`robotpolish.toolpath.pass_geometries`, when it
  reproduces the toolpath's samples; else a cubic spline through them). The position error is split
  along the surface normal (it changes the penetration, i.e. the pressure) and tangentially (it
  shifts the pattern). Tolerances: ``position_m`` (0.01 mm) and ``axis_rad`` (0.01 deg) at the IK
  waypoints (when the :class:`~robotpolish.timing.TimedProgram` is given, its pass splines are
  evaluated at the waypoints' ``u``) and, between waypoints, ``position_m`` along the normal and
  ``axis_rad`` on the axis; tangentially ``tangential_chord_fraction`` (1/4) of the longest chord
  between toolpath samples. Why: the joint spline through the waypoints rounds the sharp reversals
  of the Spade and Triangular patterns between samples (any executable path must); measured on
  the example cells with sharp corners: 0.128 mm tangential = 0.15 chord at the reversal, and
  <= 0.0013 mm along the normal and <= 0.003 deg on the axis everywhere.
* **limits**: joint position, velocity and acceleration at the exported samples (their ``q``,
  ``qd``, ``qdd`` columns), by finite differences of the exported ``q`` (a divided difference is a
  mean of the derivative, so an executable trajectory through the samples satisfies it exactly),
  on the program's own segments when given (a pass at a constant rate by the exact extremes of
  its cubic spline, times the rate; any segment beyond a limit, or with another time law,
  re-evaluated at >= 1 kHz, which finds the first violation and counts them), and jumps
  (``|dq| <= v_max dt (1 + jump_rtol)`` between consecutive samples). Jerk is reported, and failed
  for link moves against the ruckig limit (third divided differences inside link moves, and
  ruckig's own phase jerks when the program is given). The rate (``u`` proportional to time) is
  reported in ``details.rate`` and fails when the share of polishing time more than 1 % off
  ``1/loop_time`` exceeds ``rate_share`` (1 %).
* **collision**: robot self-collision, every robot link and tool body against the workpiece and
  every obstacle (``environment`` and ``self`` pairs of the cell model), at configurations spaced
  so that no point of any body moves more than ``collision_spacing_m`` between checks; minimum
  clearance per pair by conservative advancement; the abrasive's interference with the workpiece
  (process contact) is reported beyond the nominal penetration. Each pair's distances clear the
  configurations it cannot reach before its motion bound has used them up; a pair is queried for
  collision at every configuration they do not clear (the verdict of ``pin.computeCollisions``
  at every configuration, without the queries of pairs provably apart).

Spacing rule: between two configurations ``q_a``, ``q_b`` joined linearly, a point of a body carried
by joint ``k`` moves at most ``sum_j |dq_j| * R_jg``, with ``R_jg`` an upper bound of the distance of
the body from joint ``j``'s origin (which is on joint ``j``'s axis): the sum of the joint offsets from
``j`` to ``k`` plus the body's bounding-sphere reach from joint ``k``. Where joints move together
this adds up every joint's worst case (the tool's bound was ~4x its real path on the benchmark),
so the chord of joint ``k``'s own frame between the two samples is used where it is smaller:
``|d origin| + rho |dR|_2 + 1.5 (sum_j |dq_j|)^2 max_j R_jg`` (``rho``: the body's farthest point
from joint ``k``'s origin; the last term bounds the bend of the path), see
:func:`interval_motion_bounds`. Each sample interval is subdivided into ``ceil(max_g bound /
spacing)`` equal joint steps. A pair's relative motion is the smaller of the two bodies' bounds
added and, for a self pair, the lever-arm bound over the joints after their common ancestor only
(the distance is invariant under the common motion).

Units: SI throughout: [m], [rad], [s].
"""

from __future__ import annotations

import heapq
import logging
import math
import time
from bisect import bisect_left
from dataclasses import dataclass, field, replace

import coal
import numpy as np
import pinocchio as pin

from .model import reset_gjk_guesses
from scipy.interpolate import CubicSpline

log = logging.getLogger(__name__)

__all__ = ["Tolerances", "Verification", "verify", "lever_arms", "interval_motion_bounds", "collision_configurations"]


@dataclass(frozen=True)
class Tolerances:
    """What the checks accept (SI units).

    Attributes:
        position_m: TCP position error at the IK waypoints, and along the surface normal between
            them [m] (0.01 mm: 5 % of a 0.2 mm nominal penetration).
        axis_rad: tool-axis error, everywhere [rad] (0.01 deg).
        tangential_chord_fraction: tangential TCP error allowed between waypoints, as a fraction
            of the longest chord between consecutive toolpath samples of the pass [-].
        limit_rtol: relative excess over a velocity, acceleration or jerk limit that is accepted
            (TOPP-RA's own refinement tolerance between gridpoints is 1e-3) [-].
        position_limit_rad: excess over a joint position limit that is accepted [rad].
        jump_rtol: ``|dq| <= v_max dt (1 + jump_rtol)`` between exported samples [-].
        dense_rate_hz: re-evaluation rate of the program's segments [Hz] (>= 1 kHz).
        collision_spacing_m: largest motion of any body point between collision checks [m].
        rate_tolerance: ``|du/dt * loop_time - 1|`` above this counts as off the rate [-].
        rate_share: largest accepted share of polishing time off the rate [-].
        process_excess_m: interference of the abrasive with the workpiece beyond the nominal
            penetration that fails the collision check [m]; ``None``: reported only.
        process_samples_max: polishing samples at most on which the interference is evaluated
            (evenly subsampled above; mesh surfaces cost ~0.8 ms per evaluation).
    """

    position_m: float = 1e-5
    axis_rad: float = math.radians(0.01)
    tangential_chord_fraction: float = 0.25
    limit_rtol: float = 2e-3
    position_limit_rad: float = 1e-9
    jump_rtol: float = 1e-3
    dense_rate_hz: float = 1000.0
    collision_spacing_m: float = 2e-3
    rate_tolerance: float = 0.01
    rate_share: float = 0.01
    process_excess_m: float | None = 1e-3
    process_samples_max: int = 500


@dataclass(frozen=True)
class Verification:
    """Result of :func:`verify`.

    Attributes:
        checks: ``{"reach" | "limits" | "collision": {"ok": bool, "details": {...}}}``; the details
            name the first failure (time [s], pass, waypoint, pair or joint) and hold the figures.
        metrics: ``max_joint_velocity_ratio``, ``max_joint_acceleration_ratio``,
            ``min_collision_distance_m``, ``max_position_error_m``, ``max_axis_error_rad``,
            ``max_process_interference_m``, ``max_process_excess_m``,
            ``min_polishing_interference_m``, ``time_share_off_rate_samples``.
        seconds: wall time per check [s].
    """

    checks: dict
    metrics: dict
    seconds: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        """All three checks pass and the rate holds (``checks.limits.details.rate.ok``)."""
        return not self.failures

    @property
    def failures(self) -> list[str]:
        """Names of what failed: ``reach``, ``limits``, ``limits.rate``, ``collision``."""
        out = [k for k in ("reach", "limits", "collision") if not self.checks[k]["ok"]]
        rate = self.checks["limits"]["details"].get("rate", {})
        if not rate.get("ok", True):
            out.append("limits.rate")
        return out

    def summary(self) -> str:
        """One line per failure, for the CLI."""
        lines = []
        for name in self.failures:
            if name == "limits.rate":
                d = self.checks["limits"]["details"]["rate"]
                lines.append(f"rate: {100 * d['time_share_off_rate']:.1f} % of the polishing time is off "
                             f"1/loop_time by more than {100 * d['tolerance']:.0f} % (first at t = "
                             f"{d['first']['time_s']:.3f} s, pass {d['first']['pass']}, u = {d['first']['u']:.4g})")
                continue
            f = self.checks[name]["details"].get("first") or {}
            lines.append(f"{name}: {f.get('message', 'failed')}")
        return "\n".join(lines)


# --------------------------------------------------------------------------- helpers


def _segment_of(program, t: float) -> str:
    if program is None:
        return ""
    for s in program.segments:
        if s.t0 - 1e-12 <= t <= s.t1 + 1e-12:
            return s.name
    return ""


def _waypoint(u: float, samples_per_loop: int) -> int | None:
    return None if not np.isfinite(u) else int(round(u * samples_per_loop))


def _where(trajectory, k: int, toolpath, program) -> dict:
    """Time, pass, u, nearest waypoint and segment of exported sample ``k``."""
    t = float(trajectory.t[k])
    p = int(trajectory.pass_index[k])
    u = float(trajectory.u[k])
    return {"time_s": t, "sample": int(k), "pass": p, "u": u if p >= 0 else None,
            "waypoint": _waypoint(u, toolpath.samples_per_loop) if p >= 0 else None,
            "segment": _segment_of(program, t) or (f"pass {p}" if p >= 0 else "link move")}


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# --------------------------------------------------------------------------- kinematics

_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def _joint_frames(cm, Q):
    """World rotations (n, 3, 3) and origins (n, 3) of every joint of the model for joint rows
    ``Q`` (n, nq) [rad], composed for all rows at once (revolute joints: the model's own joint
    placements and axes); None for other joint types. Index 0 is the world."""
    m = cm.model
    axes = []
    for j in m.joints[1:]:
        name = j.shortname()
        if name in _AXES and j.nq == 1:
            axes.append(np.array(_AXES[name]))
        elif name == "JointModelRevoluteUnaligned" and j.nq == 1:
            axes.append(np.asarray(j.extract().axis, dtype=float))
        else:
            return None
    n = len(Q)
    Rs = [np.broadcast_to(np.eye(3), (n, 3, 3))]
    ps = [np.zeros((n, 3))]
    for k in range(1, m.njoints):
        a = axes[k - 1]
        th = Q[:, m.joints[k].idx_q]
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        J = m.jointPlacements[k]
        par = m.parents[k]
        P2 = Rs[par].reshape(-1, 3)  # (3n, 3): 2-D products instead of n small ones
        ps.append(ps[par] + (P2 @ J.translation).reshape(n, 3))
        A2 = P2 @ J.rotation
        # A Rot(a, th) = A + sin(th) A K + (1 - cos(th)) A K^2 (Rodrigues)
        Rs.append((A2 + np.repeat(np.sin(th), 3)[:, None] * (A2 @ K)
                   + np.repeat(1.0 - np.cos(th), 3)[:, None] * (A2 @ (K @ K))).reshape(n, 3, 3))
    return Rs, ps


def _tcp_poses(cm, Q) -> np.ndarray:
    """(n, 4, 4) TCP poses for joint rows ``Q`` (n, nq) [rad]: ``cm.tcp_poses`` vectorised over the rows.

    :func:`_joint_frames` and the TCP frame's placement; checked against Pinocchio
    (``cm.tcp_poses``) on a few rows, which it falls back to for other joint types or any
    disagreement above 1e-12 m / rad.
    """
    Q = np.ascontiguousarray(np.atleast_2d(Q), dtype=float)
    frames = _joint_frames(cm, Q) if len(Q) >= 16 else None
    if frames is None:
        return cm.tcp_poses(Q)
    Rs, ps = frames
    frame = cm.model.frames[cm.tcp_frame]
    n = len(Q)
    jf = frame.parentJoint
    out = np.zeros((n, 4, 4))
    F2 = Rs[jf].reshape(-1, 3)
    out[:, :3, :3] = (F2 @ frame.placement.rotation).reshape(n, 3, 3)
    out[:, :3, 3] = ps[jf] + (F2 @ frame.placement.translation).reshape(n, 3)
    out[:, 3, 3] = 1.0
    rows = np.unique(np.r_[0, n - 1, np.linspace(0, n - 1, 8).astype(int)])
    if np.abs(cm.tcp_poses(Q[rows]) - out[rows]).max() > 1e-12:
        log.warning("vectorised forward kinematics disagree with Pinocchio; using Pinocchio row by row")
        return cm.tcp_poses(Q)
    return out


# --------------------------------------------------------------------------- toolpath reference


def _sample_count(g, samples_per_loop: int) -> int:
    """Number of samples ``g.sample(samples_per_loop)`` gives (``loops * samples_per_loop + 1``),
    without evaluating the pass."""
    loops = getattr(g, "loops", None)
    if isinstance(loops, (int, np.integer)):
        return int(loops) * int(samples_per_loop) + 1
    return len(g.sample(samples_per_loop))


def _reference(cell, toolpath, only=None):
    """Per pass: a function ``u -> (positions, axes, normals)`` of the toolpath, and its kind.

    The continuous toolpath when :func:`pass_geometries` (at one of the corner roundings the
    planner uses, or the cell's) reproduces the toolpath's samples within 1 nm; else cubic splines
    through the samples. ``only``: the pass indices to check and give (the others: None); the
    third value returned is the index of the corner rounding chosen (None: the splines).
    """
    geoms, chosen = None, None
    only = range(len(toolpath.passes)) if only is None else only
    try:
        from .patterns import corner_halfwidth, pattern_uv
        from .plan import AUTO_CORNERS
        from .toolpath import pass_geometries

        base = pass_geometries(cell, corner=0.0)
        cands = list(AUTO_CORNERS)
        if cell.pattern.corner_radius:
            cands.insert(0, corner_halfwidth(cell.pattern.corner_radius, cell.pattern.R))
        # a pattern without corners (the trochoid) is the same at every rounding: then every 8th
        # sample (and the last) tells whether the continuous toolpath reproduces the samples
        uu = np.linspace(0.0, 1.0, 257)
        shapes = [np.concatenate(pattern_uv(cell.pattern.type, uu, cell.pattern.R, cell.pattern.a, c)) for c in cands]
        stride = 8 if all(np.array_equal(shapes[0], x) for x in shapes[1:]) else 1

        def sub(p):
            return np.unique(np.r_[np.arange(0, len(p), stride), len(p) - 1])

        if len(base) == len(toolpath.passes):
            for ci, c in enumerate(cands):
                gs = [replace(g, corner=c) for g in base]
                pairs = [(gs[i], toolpath.passes[i]) for i in only]
                if all(_sample_count(g, toolpath.samples_per_loop) == len(p) for g, p in pairs) and \
                        all(np.abs(g.evaluate(p.u[sub(p)])["positions"] - p.positions[sub(p)]).max() < 1e-9
                            for g, p in pairs):
                    geoms, chosen = gs, ci
                    break
    except Exception as exc:  # the reference falls back to the samples; never fail the check on it
        log.debug("pass geometries unavailable: %s", exc)
    out = []
    for i, p in enumerate(toolpath.passes):
        if i not in only:
            out.append(None)
        elif geoms is not None:
            g = geoms[i]

            def f(u, g=g):
                e = g.evaluate(u)
                return e["positions"], _unit(e["axes"]), _unit(e["normals"])
            out.append(f)
        else:
            sp, sa, sn = CubicSpline(p.u, p.positions), CubicSpline(p.u, p.axes), CubicSpline(p.u, p.normals)
            out.append(lambda u, sp=sp, sa=sa, sn=sn: (sp(u), _unit(sa(u)), _unit(sn(u))))
    return out, ("continuous toolpath" if geoms is not None else "cubic spline through the toolpath samples"), chosen


def _pass_u(trajectory, toolpath, i: int) -> np.ndarray:
    """``u`` of the polishing samples of pass ``i``, clipped to the pass (where the reference is evaluated)."""
    pol = np.flatnonzero(trajectory.pass_index >= 0)
    u = trajectory.u[pol][trajectory.pass_index[pol] == i]
    p = toolpath.passes[i]
    return np.clip(u, p.u[0], p.u[-1])


def _forked_reference(only):
    """The reference of passes ``only`` at the trajectory's ``u``: (kind, chosen, {pass: (P, A, N)})."""
    a = _FORKED
    ref, kind, chosen = _reference(a["cm"].cell, a["toolpath"], only)
    return kind, chosen, {i: ref[i](_pass_u(a["trajectory"], a["toolpath"], i)) for i in only}


def _check_reach(cm, trajectory, toolpath, program, tol: Tolerances, reference=None) -> dict:
    """reference: (values {pass: (P, A, N) at :func:`_pass_u`}, kind) computed elsewhere, or None."""
    if reference is None:
        ref, ref_kind, _ = _reference(cm.cell, toolpath)
    else:
        values, ref_kind = reference
        ref = [(lambda u, i=i: values[i]) for i in range(len(toolpath.passes))]
    pol = np.flatnonzero(trajectory.pass_index >= 0)
    n_pass = len(toolpath.passes)
    pe = np.zeros(len(pol))
    ne = np.zeros(len(pol))
    te = np.zeros(len(pol))
    ae = np.zeros(len(pol))
    ttol = np.zeros(len(pol))
    T = _tcp_poses(cm, trajectory.q[pol]) if len(pol) else np.zeros((0, 4, 4))
    pidx = trajectory.pass_index[pol]
    problems = []
    per_pass = []
    for i, p in enumerate(toolpath.passes):
        sel = np.flatnonzero(pidx == i)
        chord = float(np.linalg.norm(np.diff(p.positions, axis=0), axis=1).max()) if len(p) > 1 else 0.0
        entry = {"pass": i, "samples": int(len(sel)), "tangential_tolerance_m": tol.tangential_chord_fraction * chord}
        if len(sel) == 0:
            problems.append({"kind": "missing pass", "pass": i, "message": f"pass {i} is not in the trajectory"})
            per_pass.append(entry)
            continue
        u = trajectory.u[pol][sel]
        covered = (u.min() - p.u[0], p.u[-1] - u.max())
        du = trajectory.sample_time / max(toolpath.loop_time, 1e-12) * (1 + 1e-6)  # one sample at the rate
        if max(covered) > du or np.any(np.diff(u) < -1e-12):
            problems.append({"kind": "pass coverage", "pass": i,
                             "message": f"pass {i}: the trajectory covers u {u.min():.4g}..{u.max():.4g} of "
                                        f"{p.u[0]:.4g}..{p.u[-1]:.4g} (or goes backwards)"})
        P, A, N = ref[i](np.clip(u, p.u[0], p.u[-1]))
        err = T[sel, :3, 3] - P
        en = np.sum(err * N, axis=1)
        pe[sel] = np.linalg.norm(err, axis=1)
        ne[sel] = np.abs(en)
        te[sel] = np.linalg.norm(err - en[:, None] * N, axis=1)
        ae[sel] = np.arccos(np.clip(np.sum(_unit(T[sel, :3, 2]) * A, axis=1), -1.0, 1.0))
        ttol[sel] = entry["tangential_tolerance_m"]
        entry.update(max_position_error_m=float(pe[sel].max()), max_normal_error_m=float(ne[sel].max()),
                     max_tangential_error_m=float(te[sel].max()), max_axis_error_rad=float(ae[sel].max()))
        per_pass.append(entry)
    for i in np.unique(pidx):
        if i >= n_pass:
            problems.append({"kind": "unknown pass", "pass": int(i), "message": f"pass index {i} is not in the toolpath"})

    bad = (ne > tol.position_m) | (te > ttol) | (ae > tol.axis_rad)
    first = None
    if bad.any():
        j = int(np.argmax(bad))
        k = int(pol[j])
        kinds = [n for n, b in (("normal", ne[j] > tol.position_m), ("tangential", te[j] > ttol[j]),
                                ("axis", ae[j] > tol.axis_rad)) if b]
        first = {**_where(trajectory, k, toolpath, program), "kind": ", ".join(kinds),
                 "position_error_m": float(pe[j]), "normal_error_m": float(ne[j]),
                 "tangential_error_m": float(te[j]), "axis_error_rad": float(ae[j])}
        first["message"] = (f"tool pose off the toolpath at t = {first['time_s']:.3f} s, pass {first['pass']}, "
                            f"waypoint {first['waypoint']}: position error {1e3 * pe[j]:.3f} mm (normal "
                            f"{1e3 * ne[j]:.4f} mm, tangential {1e3 * te[j]:.3f} mm), axis error "
                            f"{math.degrees(ae[j]):.4f} deg")

    # at the IK waypoints: the program's pass splines at the toolpath's u
    wp = None
    if program is not None:
        wpe, wae, wfirst = 0.0, 0.0, None
        for tp, p in zip(program.passes, toolpath.passes):
            Tw = _tcp_poses(cm, tp.spline(p.u))
            e = np.linalg.norm(Tw[:, :3, 3] - p.positions, axis=1)
            a = np.arccos(np.clip(np.sum(Tw[:, :3, 2] * _unit(p.axes), axis=1), -1.0, 1.0))
            wpe, wae = max(wpe, float(e.max())), max(wae, float(a.max()))
            b = (e > tol.position_m) | (a > tol.axis_rad)
            if b.any() and wfirst is None:
                j = int(np.argmax(b))
                wfirst = {"pass": p.index, "waypoint": j, "u": float(p.u[j]), "position_error_m": float(e[j]),
                          "axis_error_rad": float(a[j]),
                          "message": f"IK waypoint {j} of pass {p.index} missed by {1e3 * e[j]:.3f} mm / "
                                     f"{math.degrees(a[j]):.4f} deg"}
        wp = {"checked": True, "max_position_error_m": wpe, "max_axis_error_rad": wae, "first": wfirst}
        if wfirst is not None:
            problems.append({"kind": "waypoint", **wfirst})
    if first is None and problems:
        first = problems[0]
    ok = not bad.any() and not problems
    details = {
        "reference": ref_kind,
        "samples_checked": int(len(pol)),
        "failing_samples": int(bad.sum()),
        "tolerance_position_m": tol.position_m,
        "tolerance_normal_m": tol.position_m,
        "tolerance_axis_rad": tol.axis_rad,
        "tangential_chord_fraction": tol.tangential_chord_fraction,
        "max_position_error_m": float(pe.max()) if len(pe) else 0.0,
        "max_normal_error_m": float(ne.max()) if len(ne) else 0.0,
        "max_tangential_error_m": float(te.max()) if len(te) else 0.0,
        "max_axis_error_rad": float(ae.max()) if len(ae) else 0.0,
        "waypoints": wp or {"checked": False},
        "passes": per_pass,
        "problems": problems[:20],
        "first": first,
    }
    return {"ok": bool(ok), "details": details}


# --------------------------------------------------------------------------- limits


def _program_segments(program):
    """(segment, its pass or link move) in program order."""
    pi = iter(program.passes)
    li = iter(program.links)
    for s in program.segments:
        yield s, (next(pi) if s.kind == "pass" else next(li))


def _dense(s, obj, rate_hz: float):
    """One segment re-evaluated at >= ``rate_hz`` by its own law: (t, q, qd, qdd)."""
    n = max(int(math.ceil((s.t1 - s.t0) * rate_hz)), 1)
    tl = np.linspace(0.0, s.t1 - s.t0, n + 1)
    q, qd, qdd = obj.at(tl)[:3]
    return s.t0 + tl, q, qd, qdd


def _exact_pass_peaks(tp):
    """A pass timed at a constant rate (``u = u0 + rate t``): exactly, per joint, the range of
    ``q`` [rad] and the largest ``|qd|`` [rad/s] and ``|qdd|`` [rad/s^2] (its cubic spline's
    extremes, times the rate and its square). None for other time laws."""
    law = getattr(tp, "law", None)
    spline = getattr(tp, "spline", None)
    if law is None or spline is None or len(law.s) != 2 or law.sd[0] != law.sd[1]:
        return None
    if abs(spline.x[0] - law.s[0]) > 1e-12 or abs(spline.x[-1] - law.s[-1]) > 1e-12:
        return None
    rate = float(law.sd[0])
    qmin, qmax = _cubic_value_range(spline)
    vpk, apk = _cubic_derivative_peaks(spline)
    return qmin, qmax, vpk * rate, apk * rate * rate


def _cubic_value_range(cs) -> tuple[np.ndarray, np.ndarray]:
    """Exact smallest and largest value per column of a scipy ``CubicSpline`` (ends of every
    piece and the roots of its derivative inside it)."""
    c = cs.c  # (4, pieces, columns): c0 x^3 + c1 x^2 + c2 x + c3 on [0, h]
    h = np.diff(cs.x)[:, None]
    ends = np.concatenate([c[3], c[0] * h ** 3 + c[1] * h * h + c[2] * h + c[3]])
    lo, hi = ends.min(axis=0), ends.max(axis=0)
    A, B, C = 3 * c[0], 2 * c[1], c[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = B * B - 4 * A * C
        sq = np.sqrt(np.maximum(disc, 0.0))
        roots = [np.where(A != 0, (-B + sq) / (2 * A), -C / B), np.where(A != 0, (-B - sq) / (2 * A), -C / B)]
    for x in roots:
        inside = np.isfinite(x) & (x > 0) & (x < h) & (disc >= 0)
        v = np.where(inside, ((c[0] * x + c[1]) * x + c[2]) * x + c[3], np.nan)
        lo, hi = np.fmin(lo, np.nanmin(np.where(inside, v, np.inf), axis=0)), np.fmax(hi, np.nanmax(np.where(inside, v, -np.inf), axis=0))
    return lo, hi


def _cubic_derivative_peaks(cs) -> tuple[np.ndarray, np.ndarray]:
    """Exact largest ``|first|`` and ``|second derivative|`` per column of a scipy ``CubicSpline``:
    per piece the velocity is a quadratic (ends or vertex), the acceleration linear (ends)."""
    c = cs.c  # (4, pieces, columns): c0 x^3 + c1 x^2 + c2 x + c3 on [0, h]
    h = np.diff(cs.x)[:, None]
    v0, v1 = c[2], 3 * c[0] * h * h + 2 * c[1] * h + c[2]
    a0, a1 = 2 * c[1], 6 * c[0] * h + 2 * c[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        xs = -c[1] / (3 * c[0])
    inside = np.isfinite(xs) & (xs > 0) & (xs < h)
    vx = np.where(inside, c[2] - c[1] * c[1] / np.where(inside, 3 * c[0], 1.0), 0.0)
    vpk = np.maximum(np.maximum(np.abs(v0), np.abs(v1)), np.abs(vx)).max(axis=0)
    apk = np.maximum(np.abs(a0), np.abs(a1)).max(axis=0)
    return vpk, apk


def _check_limits(cm, trajectory, toolpath, program, limits, tol: Tolerances) -> dict:
    names = trajectory.joint_names
    lo, hi = np.asarray(cm.robot.lower, float), np.asarray(cm.robot.upper, float)
    vmax, amax, jmax = np.asarray(limits.velocity), np.asarray(limits.acceleration), np.asarray(limits.jerk)
    t, q = trajectory.t, trajectory.q
    dt = np.diff(t)
    link = trajectory.pass_index < 0
    violations = []
    ratios = {}

    def record(source, kind, times, values, limit=None, where_k=None):
        """values (m, dof) against limit (dof,) or (lo, hi) for positions."""
        if kind == "position":
            over = np.maximum(lo - values, values - hi)  # [rad] beyond the range
            bad = over > tol.position_limit_rad
            worst = float(over.max()) if over.size else -np.inf
            ratios.setdefault("position_excess_rad", {})[source] = worst
        else:
            r = np.abs(values) / limit
            ratios.setdefault(kind, {})[source] = float(r.max()) if r.size else 0.0
            bad = r > 1.0 + tol.limit_rtol
        if not bad.any():
            return
        row = int(np.argmax(bad.any(axis=1)))
        j = int(np.argmax(bad[row]))
        tt = float(times[row])
        val = float(values[row, j])
        k = int(where_k[row]) if where_k is not None else int(np.clip(np.searchsorted(t, tt) , 0, len(t) - 1))
        w = _where(trajectory, k, toolpath, program)
        w["time_s"] = tt
        if program is not None:
            w["segment"] = _segment_of(program, tt) or w["segment"]
        lim = [float(lo[j]), float(hi[j])] if kind == "position" else float(limit[j])
        unit = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s^2", "jerk": "rad/s^3",
                "jump": "rad"}[kind]
        msg = (f"{names[j]} {kind} {val:.6g} {unit} beyond its limit {lim} {unit} at t = {tt:.3f} s "
               f"({w['segment']}; {source})")
        violations.append({**w, "joint": names[j], "kind": kind, "source": source, "value": val, "limit": lim,
                           "count": int(bad.any(axis=1).sum()), "message": msg})

    # at the exported samples
    record("samples", "position", t, q)
    record("samples", "velocity", t, trajectory.qd, vmax)
    record("samples", "acceleration", t, trajectory.qdd, amax)
    # finite differences of the exported positions (divided differences = means of the derivative)
    v = np.diff(q, axis=0) / dt[:, None]
    a = 2.0 * np.diff(v, axis=0) / (dt[1:] + dt[:-1])[:, None]
    tv, ta = 0.5 * (t[1:] + t[:-1]), t[1:-1]
    record("finite_difference", "velocity", tv, v, vmax, np.arange(len(v)))
    record("finite_difference", "acceleration", ta, a, amax, np.arange(1, len(a) + 1))
    # jumps: |dq| <= v_max dt (1 + tol)
    step = np.abs(np.diff(q, axis=0))
    jr = step / (vmax * dt[:, None])
    jumps = jr > 1.0 + tol.jump_rtol
    jump_first = None
    if jumps.any():
        row = int(np.argmax(jumps.any(axis=1)))
        j = int(np.argmax(jumps[row]))
        w = _where(trajectory, row + 1, toolpath, program)
        jump_first = {**w, "joint": names[j], "kind": "jump", "source": "samples", "value": float(step[row, j]),
                      "limit": float(vmax[j] * dt[row]), "count": int(jumps.any(axis=1).sum()),
                      "message": f"{names[j]} jumps {step[row, j]:.6g} rad between samples {row} and {row + 1} "
                                 f"(t = {t[row]:.3f} s, {w['segment']}); the velocity limit allows "
                                 f"{vmax[j] * dt[row]:.6g} rad"}
        violations.insert(0, jump_first)
    # jerk: third divided differences, failed inside link moves only (ruckig's limit)
    jerk_max = {}
    if len(q) >= 4:
        d3 = 3.0 * np.diff(a, axis=0) / (t[3:] - t[:-3])[:, None]  # 6 q[t_k..t_k+3], window k..k+3
        inlink = link[:-3] & link[1:-2] & link[2:-1] & link[3:]
        pol = ~(link[:-3] | link[1:-2] | link[2:-1] | link[3:])
        jerk_max["polishing_ratio"] = float((np.abs(d3[pol]) / jmax).max()) if pol.any() else 0.0
        jerk_max["link_ratio"] = float((np.abs(d3[inlink]) / jmax).max()) if inlink.any() else 0.0
        if inlink.any():
            idx = np.flatnonzero(inlink)
            record("finite_difference_link_moves", "jerk", 0.5 * (t[idx] + t[idx + 3]), d3[idx], jmax, idx + 1)
    # dense re-evaluation of the program's own segments
    dense = {"checked": False}
    if program is not None:
        # segment by segment (the whole program at 1 kHz would be ~100 MB): the peak ratio of each
        # kind, the rows beyond it, and the first segment with a violation, recorded as above
        peak = {"position": -np.inf, "velocity": 0.0, "acceleration": 0.0}
        count = dict.fromkeys(peak, 0)
        first_bad = {}
        points, sampled_s, exact = 0, 0.0, 0
        rate_hz = max(tol.dense_rate_hz, 1000.0)
        for seg, obj in _program_segments(program):
            ex = _exact_pass_peaks(obj) if seg.kind == "pass" else None
            if ex is not None:  # a pass at a constant rate: its exact extremes, sampled only if beyond a limit
                qmin, qmax, vpk, apk = ex
                worst = {"position": float(np.max(np.maximum(lo - qmin, qmax - hi))),
                         "velocity": float(np.max(vpk / vmax)), "acceleration": float(np.max(apk / amax))}
                if worst["position"] <= tol.position_limit_rad and max(worst["velocity"], worst["acceleration"]) \
                        <= 1.0 + tol.limit_rtol:
                    for kind, w in worst.items():
                        peak[kind] = max(peak[kind], w)
                    exact += 1
                    continue
            td, qd_, vd, ad = _dense(seg, obj, rate_hz)
            points += len(td)
            sampled_s += seg.t1 - seg.t0
            over = np.maximum(lo - qd_, qd_ - hi)
            for kind, worst, bad in (
                    ("position", over, over > tol.position_limit_rad),
                    ("velocity", np.abs(vd) / vmax, None),
                    ("acceleration", np.abs(ad) / amax, None)):
                if bad is None:
                    bad = worst > 1.0 + tol.limit_rtol
                peak[kind] = max(peak[kind], float(worst.max()))
                rows = int(bad.any(axis=1).sum())
                if rows:
                    count[kind] += rows
                    first_bad.setdefault(kind, (td, qd_, vd, ad))
        for kind, limit, col in (("position", None, 1), ("velocity", vmax, 2), ("acceleration", amax, 3)):
            if kind in first_bad:
                seg = first_bad[kind]
                record("dense_program", kind, seg[0], seg[col], limit)
                violations[-1]["count"] = count[kind]
            key = "position_excess_rad" if kind == "position" else kind
            ratios.setdefault(key, {})["dense_program"] = peak[kind]
        pj = np.array([np.abs(mv.phase_j).max(axis=1) for mv in program.links]) if program.links else np.zeros((1, 6))
        jerk_max["ruckig_ratio"] = float((pj / jmax).max())
        if np.any(pj > jmax * (1 + tol.limit_rtol)):
            i, j = np.unravel_index(np.argmax(pj / jmax), pj.shape)
            seg = [s for s in program.segments if s.kind == "link"][i]
            violations.append({"time_s": seg.t0, "pass": -1, "segment": seg.name, "joint": names[j], "kind": "jerk",
                               "source": "ruckig", "value": float(pj[i, j]), "limit": float(jmax[j]), "count": 1,
                               "message": f"{names[j]} jerk {pj[i, j]:.6g} rad/s^3 beyond {jmax[j]:.6g} in {seg.name}"})
        dense = {"checked": True, "rate_hz": float(points / sampled_s) if sampled_s > 0 else None,
                 "points": int(points), "exact_passes": int(exact),
                 "note": "passes at a constant rate within the limits: the exact extremes of their splines; "
                         "every other segment sampled at rate_hz"}
    # independent dense view of what is sent: a cubic spline through the exported samples (reported)
    interp = {}
    if len(t) >= 4:
        vpk, apk = _cubic_derivative_peaks(CubicSpline(t, q))
        interp = {"velocity_ratio": float((vpk / vmax).max()),
                  "acceleration_ratio": float((apk / amax).max()),
                  "note": "cubic spline through the exported samples, its exact largest velocity and "
                          "acceleration (how a controller might interpolate them); reported, not failed: "
                          "its overshoot at jerk steps is the spline's"}

    rate = _rate(trajectory, toolpath, program, tol)
    violations.sort(key=lambda x: x["time_s"])
    first = violations[0] if violations else None
    margin = np.minimum(q - lo, hi - q)
    details = {
        "first": first,
        "violations": violations[:30],
        "max_ratio": ratios,
        "min_position_margin_rad": float(margin.min()),
        "min_position_margin_joint": names[int(np.argmin(margin.min(axis=0)))],
        "jumps": {"ok": jump_first is None, "max_step_ratio": float(jr.max()) if jr.size else 0.0,
                  "tolerance": tol.jump_rtol, "first": jump_first},
        "jerk": jerk_max,
        "dense": dense,
        "interpolated_samples": interp,
        "tolerance": tol.limit_rtol,
        "rate": rate,
    }
    return {"ok": not violations, "details": details}


def _rate(trajectory, toolpath, program, tol: Tolerances) -> dict:
    """``u`` proportional to time: ``du/dt * loop_time`` by finite differences of the samples."""
    p, u, t = trajectory.pass_index, trajectory.u, trajectory.t
    same = (p[1:] >= 0) & (p[1:] == p[:-1])
    dt = np.diff(t)
    r = np.where(same, np.diff(np.nan_to_num(u)) / dt * toolpath.loop_time, 1.0)
    off = same & (np.abs(r - 1.0) > tol.rate_tolerance)
    pol_time = float(dt[same].sum())
    share = float(dt[off].sum() / pol_time) if pol_time > 0 else 0.0
    first = None
    if off.any():
        k = int(np.argmax(off))
        first = _where(trajectory, k, toolpath, program)
        first["rate_ratio"] = float(r[k])
    out = {
        "ok": share <= tol.rate_share,
        "time_share_off_rate": share,
        "max_error": float(np.abs(r[same] - 1.0).max()) if same.any() else 0.0,
        "min_rate_ratio": float(r[same].min()) if same.any() else 1.0,
        "tolerance": tol.rate_tolerance,
        "share_allowed": tol.rate_share,
        "loop_time_s": float(toolpath.loop_time),
        "first": first,
    }
    if program is not None:
        out["program"] = {k: program.metrics.get(k) for k in
                          ("time_share_off_rate", "time_proportionality_error", "min_feasible_loop_time_s")}
        out["slowed"] = [{"pass": tp.index, "u_start": s.u_start, "u_end": s.u_end, "min_rate_ratio": s.min_rate_ratio,
                          "time_lost_s": s.time_lost_s} for tp in program.passes for s in tp.slowed][:20]
    if not out["ok"]:
        out["message"] = (f"the robot cannot hold loop_time {toolpath.loop_time:g} s: {100 * share:.1f} % of the "
                          f"polishing time is more than {100 * tol.rate_tolerance:g} % off the rate")
    return out


# --------------------------------------------------------------------------- collision


def _reach_of(go) -> tuple[np.ndarray, float]:
    """Bounding sphere of a geometry object in its parent joint's frame: (centre (3,), radius) [m]."""
    g = go.geometry
    M = go.placement
    if isinstance(g, coal.ConvexBase) and hasattr(g, "points"):
        P = np.asarray(g.points(), dtype=float).reshape(-1, 3) if callable(g.points) else np.asarray(g.points)
        P = P @ M.rotation.T + M.translation
        c = P.mean(axis=0)
        return c, float(np.linalg.norm(P - c, axis=1).max())
    g.computeLocalAABB()
    return M.act(np.asarray(g.aabb_center, dtype=float)), float(g.aabb_radius)


def lever_arms(cm) -> np.ndarray:
    """(nq, n_geometries) ``R[j, g]``: upper bound of the distance of geometry ``g`` from the axis of
    joint ``j`` (0 when ``g`` does not move with ``j``) [m]. Serial or tree models."""
    m, gm = cm.model, cm.collision_model
    nj = m.njoints
    ancestors = [[] for _ in range(nj)]
    for k in range(1, nj):
        a, chain = k, []
        while a > 0:
            chain.append(a)
            a = m.parents[a]
        ancestors[k] = chain  # k, parent(k), ..., first joint
    off = [float(np.linalg.norm(m.jointPlacements[k].translation)) for k in range(nj)]
    R = np.zeros((m.nq, len(gm.geometryObjects)))
    for gi, go in enumerate(gm.geometryObjects):
        k = go.parentJoint
        if k == 0:
            continue
        c, rad = _reach_of(go)
        reach = float(np.linalg.norm(c)) + rad  # from joint k's origin
        for a in ancestors[k]:  # a = k, parent, ...
            R[m.joints[a].idx_q, gi] = reach
            reach += off[a]  # joint a's origin is off[a] from its parent's origin
    return R


def _pair_weights(cm, R: np.ndarray) -> np.ndarray:
    """(nq, n_pairs): relative motion bound per unit |dq_j| for each pair [m/rad]."""
    m, gm = cm.model, cm.collision_model
    W = np.zeros((m.nq, len(cm.pairs)))
    for p, (a, b) in enumerate(cm.pairs):
        ja, jb = gm.geometryObjects[a].parentJoint, gm.geometryObjects[b].parentJoint

        def chain(k):
            s = set()
            while k > 0:
                s.add(m.joints[k].idx_q)
                k = m.parents[k]
            return s
        ca, cb = chain(ja), chain(jb)
        common = ca & cb
        for j in ca - common:
            W[j, p] += R[j, a]
        for j in cb - common:
            W[j, p] += R[j, b]
    return W


def interval_motion_bounds(cm, q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(m-1, n_geometries) upper bound of the path length of every point of every geometry over
    each sample interval of ``q`` (m, nq) [rad], joints moving linearly between samples [m].

    The smaller of two bounds, each of which holds for any point and any part of the interval (a
    fraction ``f`` of the interval moves a point at most ``f`` times the bound):

    - the lever-arm bound ``sum_j |dq_j| R[j, g]``;
    - the chord bound from the geometry's joint frames at the two samples, ``|d origin| + rho
      |dR|_2`` (``rho``: the geometry's largest distance from the joint origin), plus ``1.5 K``
      for the bend of the path, where ``K = (sum_j |dq_j|)^2 max_j R[j, g]`` bounds its second
      derivative. It is the tighter one where joints move together (the lever arms add up
      every joint's worst case).
    """
    dq = np.abs(np.diff(q, axis=0))
    G = dq @ R
    if len(dq) == 0:
        return G
    frames = _joint_frames(cm, np.ascontiguousarray(q, dtype=float))
    if frames is None:
        return G
    Rs, ps = frames
    s1 = dq.sum(axis=1)
    chord = {}
    for g, go in enumerate(cm.collision_model.geometryObjects):
        j = go.parentJoint
        if j == 0:
            continue
        if j not in chord:
            chord[j] = (np.linalg.norm(np.diff(ps[j], axis=0), axis=1),
                        np.linalg.norm(np.diff(Rs[j], axis=0), axis=(1, 2)) / math.sqrt(2.0))  # |dR|_2
        d_origin, d_rot = chord[j]
        K = s1 * s1 * R[:, g].max()
        G[:, g] = np.minimum(G[:, g], d_origin + _farthest_from_joint(go) * d_rot + 1.5 * K)
    return G


def _farthest_from_joint(go) -> float:
    """Largest distance of a geometry's points from its parent joint's origin [m] (bound)."""
    g = go.geometry
    if isinstance(g, coal.ConvexBase) and hasattr(g, "points"):
        P = np.asarray(g.points(), dtype=float).reshape(-1, 3) if callable(g.points) else np.asarray(g.points)
        return float(np.linalg.norm(P @ go.placement.rotation.T + go.placement.translation, axis=1).max())
    c, rad = _reach_of(go)
    return float(np.linalg.norm(c)) + rad


def collision_configurations(q: np.ndarray, t: np.ndarray, R: np.ndarray, spacing: float, G: np.ndarray | None = None):
    """Configurations at which collisions are checked: the samples and linear subdivisions.

    Args:
        q: (m, nq) exported samples [rad]; t: (m,) times [s].
        R: lever arms from :func:`lever_arms` (nq, n_geometries) [m].
        spacing: largest motion of any body point between consecutive configurations [m].
        G: per-interval motion bounds of the geometries (:func:`interval_motion_bounds`); default
            the lever-arm bound ``|dq| @ R``.

    Returns:
        Q (M, nq) [rad], T (M,) [s], source (M,) index of the sample interval start,
        bound (m-1,) motion bound of each sample interval [m], n_sub (m-1,) subdivisions.
    """
    dq = np.abs(np.diff(q, axis=0))
    if G is None:
        G = dq @ R
    bound = G.max(axis=1) if len(dq) else np.zeros(0)
    n_sub = np.maximum(np.ceil(bound / spacing).astype(int), 1)
    k = np.repeat(np.arange(len(dq)), n_sub)
    start = np.cumsum(n_sub) - n_sub
    f = (np.arange(len(k)) - start[k]) / n_sub[k]
    Q = np.vstack([q[k] + f[:, None] * (q[k + 1] - q[k]), q[-1:]])
    T = np.append(t[k] + f * (t[k + 1] - t[k]), t[-1])
    src = np.append(k, len(q) - 1)
    return Q, T, src, bound, n_sub


# --------------------------------------------------------------------------- both cores

#: exported samples at least, for the checks to run in two worker processes (forking costs ~0.05 s)
PARALLEL_MIN_SAMPLES = 10_000
_FORKED: dict = {}  # what the forked workers inherit: the arguments of the current verify


def _pool():
    """A 2-process pool (fork: the workers inherit the cell model and arrays), or None when the
    machine has one core or fork is not available."""
    import multiprocessing as mp
    import os

    if (os.cpu_count() or 1) < 2 or "fork" not in mp.get_all_start_methods():
        return None
    from concurrent.futures import ProcessPoolExecutor

    return ProcessPoolExecutor(max_workers=2, mp_context=mp.get_context("fork"))


def _forked_advance(pairs):
    a = _FORKED
    _, Q, _, _, _, _, M = a["collision_inputs"]
    return _advance(a["cm"], Q, M, pairs, a["tol"].collision_spacing_m)


#: a mesh workpiece's convex-hull distance at least this [m] stands for its mesh distance in the
#: clearance pass (a lower bound, cheaper); closer, the mesh distance is computed
_HULL_TRUST_M = 4e-3

#: a distance above this margin [m] is trusted to clear a pair without a collision query (coal's
#: distance and collision queries may disagree on grazing contacts; 0.064 mm was seen)
_DISTANCE_TRUST_M = 1e-4


def _advance(cm, Q, M, pairs, spacing: float):
    """Conservative advancement of each pair over the configurations ``Q`` (the clearance pass).

    Pair ``p`` is evaluated (``pin.computeDistance``) at configuration 0, then at the first
    configuration where its cumulative motion bound ``M[p]`` has grown by ``max(spacing, d)``
    since the last evaluation (``d``: the distance found there), and at the last configuration.

    Returns:
        mind (n_pairs,) smallest distance found [m], argk (n_pairs,) its configuration,
        evals {p: (k (e,), d (e,))} every evaluation of each pair, n evaluations.
    """
    m, d, gm = cm.model, cm.data, cm.collision_model
    ddata = pin.GeometryData(gm)
    upd, dist_of = pin.updateGeometryPlacements, pin.computeDistance
    dreq = list(ddata.distanceRequests)  # live references, built once (indexing the vector costs ~0.4 us)
    mind = np.full(len(cm.pairs), np.inf)
    argk = np.zeros(len(cm.pairs), dtype=int)
    ek = {int(p): [] for p in pairs}
    ed = {int(p): [] for p in pairs}
    rows = {int(p): memoryview(np.ascontiguousarray(M[int(p)])) for p in pairs}  # scalar reads as floats
    heap = [(0, int(p)) for p in pairs]
    heapq.heapify(heap)
    last = len(Q) - 1
    n = 0
    pop, push = heapq.heappop, heapq.heappush
    placed = -1
    # pairs with a mesh workpiece: the distance to its convex hull where that is at least
    # _HULL_TRUST_M (a lower bound, so the advancement stays conservative), else the mesh's
    hull = {}
    if cm.workpiece_hull is not None:
        hull = {int(p): (b if a == cm._workpiece else a) for p in pairs for a, b in [cm.pairs[int(p)]]
                if cm._workpiece in (a, b)}
    while heap:  # (configuration, pair) in order: each configuration's pairs come out together
        k, p = pop(heap)
        if k != placed:
            upd(m, d, gm, ddata, Q[k])
            placed = k
        dist = cm.hull_distance(hull[p], ddata) if p in hull else -math.inf
        if dist < _HULL_TRUST_M:
            reset_gjk_guesses(dreq, (p,))
            dist = dist_of(gm, ddata, p).min_distance
        n += 1
        ek[p].append(k)
        ed[p].append(dist)
        if k < last:
            mv = rows[p]
            target = mv[k] + (dist if dist > spacing else spacing)
            # the first configuration whose motion bound reaches the target (usually the next one)
            nk = k + 1 if mv[k + 1] >= target else bisect_left(mv, target, k + 1)
            push(heap, (nk if nk < last else last, p))
    for p in ek:
        i = int(np.argmin(ed[p]))
        mind[p], argk[p] = ed[p][i], ek[p][i]
    evals = {p: (np.asarray(ek[p], dtype=int), np.asarray(ed[p], dtype=float)) for p in ek}
    return mind, argk, evals, n


def _uncleared(M, evals, n_conf: int, margin: float):
    """(configuration, pair) rows, sorted by configuration then pair, that no distance evaluation
    clears: a distance ``d > margin`` at configuration ``k`` clears every configuration ``j`` of
    the pair with ``|M[p, j] - M[p, k]| < d - margin`` (no point of either body can have moved
    ``d`` relative to the other, along the linear joint steps between them)."""
    cfg, prs = [], []
    for p, (k, dist) in evals.items():
        r = dist - margin
        ok = r > 0
        Mp = M[p]
        cover = np.zeros(n_conf + 1, dtype=np.int64)
        if ok.any():
            c, rr = Mp[k[ok]], r[ok]
            np.add.at(cover, Mp.searchsorted(c - rr, side="right"), 1)
            np.add.at(cover, Mp.searchsorted(c + rr, side="left"), -1)
        left = np.flatnonzero(np.cumsum(cover[:-1]) <= 0)
        cfg.append(left)
        prs.append(np.full(len(left), p, dtype=int))
    if not cfg:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    cfg, prs = np.concatenate(cfg), np.concatenate(prs)
    o = np.lexsort((prs, cfg))
    return cfg[o], prs[o]


def _collision_inputs(cm, trajectory, tol: Tolerances):
    """Lever arms, collision configurations (:func:`collision_configurations`) and the cumulative
    motion bound of each pair over them, ``M`` (n_pairs, n_configurations) [m]."""
    R = lever_arms(cm)
    G = interval_motion_bounds(cm, trajectory.q, R)
    Q, T, src, bound, n_sub = collision_configurations(trajectory.q, trajectory.t, R, tol.collision_spacing_m, G)
    # relative motion of each pair per sample interval: the lever-arm bound without the joints the
    # two bodies share, or the sum of the two bodies' own bounds (one of them 0 for a fixed body)
    W = _pair_weights(cm, R)
    dq = np.abs(np.diff(trajectory.q, axis=0))
    a = np.array([i for i, _ in cm.pairs], dtype=int)
    b = np.array([k for _, k in cm.pairs], dtype=int)
    dM = np.minimum((W.T @ dq.T), (G[:, a] + G[:, b]).T)  # (n_pairs, m-1)
    # within an interval split in n parts each part moves at most 1/n of the interval's bound
    M = np.empty((len(cm.pairs), len(Q)))  # (n_pairs, M), built row-major (no transposed copy)
    M[:, 0] = 0.0
    np.cumsum(np.repeat(dM / n_sub, n_sub, axis=1), axis=1, out=M[:, 1:])
    return R, Q, T, src, bound, n_sub, M


def _process_contact(cm, trajectory, R, tol: Tolerances):
    """Interference of the abrasive with the workpiece at (at most ``process_samples_max``)
    polishing samples and at the link samples where it is within the spacing of the workpiece.

    Returns: polishing sample indices, their depths [m], [(link sample, depth [m])], seconds.
    """
    m, d, gm = cm.model, cm.data, cm.collision_model
    process = np.flatnonzero(np.array(cm.pair_kinds) == "process")
    t0 = time.perf_counter()
    pol = np.flatnonzero(trajectory.pass_index >= 0)
    sub = pol if len(pol) <= tol.process_samples_max else pol[np.linspace(0, len(pol) - 1, tol.process_samples_max).astype(int)]
    depth_pol = np.array([cm.process_interference(trajectory.q[k]) for k in sub]) if len(sub) else np.zeros(0)
    # link moves: where the abrasive is within the spacing of the workpiece
    link = np.flatnonzero(trajectory.pass_index < 0)
    depth_link = []
    if len(process) and len(link):
        # every link sample whose abrasive-workpiece distance is below the spacing; a distance d at
        # sample k proves the samples after it farther than the spacing until the pair's motion
        # bound has grown by d - spacing (conservative advancement over the samples)
        p = int(process[0])
        ddata = pin.GeometryData(gm)
        W = _pair_weights(cm, R)[:, p]
        Mt = np.concatenate([[0.0], np.cumsum(np.abs(np.diff(trajectory.q, axis=0)) @ W)])[link]
        i = 0
        while i < len(link):
            k = int(link[i])
            pin.updateGeometryPlacements(m, d, gm, ddata, trajectory.q[k])
            dist = -np.inf
            if cm.workpiece_hull is not None:  # a lower bound, enough where it is far (see _advance)
                dist = cm.hull_distance(cm._abrasive, ddata)
            if dist < tol.collision_spacing_m + _HULL_TRUST_M:
                reset_gjk_guesses(ddata.distanceRequests, (p,))
                dist = float(pin.computeDistance(gm, ddata, p).min_distance)
            if dist < tol.collision_spacing_m:
                depth_link.append((k, cm.process_interference(trajectory.q[k])))
            free = dist - tol.collision_spacing_m - _DISTANCE_TRUST_M
            i = max(i + 1, int(Mt.searchsorted(Mt[i] + free, side="left"))) if free > 0 else i + 1
    t_proc = time.perf_counter() - t0
    return sub, depth_pol, depth_link, t_proc


def _forked_process():
    a = _FORKED
    return _process_contact(a["cm"], a["trajectory"], a["collision_inputs"][0], a["tol"])


def _check_collision(cm, trajectory, toolpath, program, tol: Tolerances, pool=None, while_waiting=None) -> dict:
    m, d, gm = cm.model, cm.data, cm.collision_model
    kinds = np.array(cm.pair_kinds)
    checked = np.flatnonzero(kinds != "process")
    process = np.flatnonzero(kinds == "process")
    # the cell model's collision data, as before (NB: its verdicts can depend on its history: a
    # warm GeometryData was seen to miss a 15 mm penetration, see the second line of defence below)
    gd = cm.collision_data
    t0 = time.perf_counter()
    R, Q, T, src, bound, n_sub, M = _FORKED["collision_inputs"] if pool is not None else \
        _collision_inputs(cm, trajectory, tol)
    step_bound = float((bound / n_sub).max()) if len(bound) else 0.0

    # 1. clearance per pair by conservative advancement on the configurations
    fut_proc = None
    if pool is not None and len(checked) > 1:
        # each pair's advancement is independent of the others': chunks of pairs in the workers
        futs = [pool.submit(_forked_advance, checked[i::8]) for i in range(min(8, len(checked)))]
        fut_proc = pool.submit(_forked_process)
        if while_waiting is not None:
            while_waiting()
        mind = np.full(len(cm.pairs), np.inf)
        argk = np.zeros(len(cm.pairs), dtype=int)
        evals, n_dist = {}, 0
        for f in futs:
            mi, ak, ev, n = f.result()
            for p in ev:
                mind[p], argk[p] = mi[p], ak[p]
            evals.update(ev)
            n_dist += n
        evals = {int(p): evals[int(p)] for p in checked}
    else:
        mind, argk, evals, n_dist = _advance(cm, Q, M, checked, tol.collision_spacing_m)
    argt = T[argk]
    t_dist = time.perf_counter() - t0

    # 2. collisions at every configuration: a pair is queried (pin.computeCollision) at each
    # configuration its distances do not clear; a configuration is in collision when any pair is
    # (the same verdict as pin.computeCollisions at every configuration, without querying pairs
    # that are provably apart)
    t0 = time.perf_counter()
    ucfg, upair = _uncleared(M, evals, len(Q), _DISTANCE_TRUST_M)
    cc1, upd = pin.computeCollision, pin.updateGeometryPlacements
    creq = gd.collisionRequests
    hits = []
    n_coll = 0
    bounds = np.flatnonzero(np.diff(ucfg)) + 1 if len(ucfg) else np.zeros(0, dtype=int)
    starts = np.concatenate([[0], bounds]).astype(int) if len(ucfg) else []
    ends = np.append(bounds, len(ucfg)).astype(int) if len(ucfg) else []
    ucfg_l, upair_l = ucfg.tolist(), upair.tolist()
    for a, b in zip(starts, ends):
        i = ucfg_l[a]
        upd(m, d, gm, gd, Q[i])
        for p in upair_l[a:b]:
            n_coll += 1
            reset_gjk_guesses(creq, (p,))
            if cc1(gm, gd, p):
                hits.append(i)
                break
    t_coll = time.perf_counter() - t0
    per_pair = {}
    first = None
    res = gd.collisionResults
    cc = pin.computeCollisions
    for i in hits[:500]:  # pair names of the first 500 configurations in collision (the rest counted)
        reset_gjk_guesses(creq)
        cc(m, d, gm, gd, Q[i], False)
        pairs = [int(p) for p in checked if res[int(p)].isCollision()]
        for p in pairs:
            e = per_pair.setdefault(p, {"pair": cm.describe_pair(p), "names": list(cm.pair_names[p]),
                                        "kind": cm.pair_kinds[p], "first_time_s": float(T[i]), "configurations": 0})
            e["configurations"] += 1
        if first is None and pairs:
            w = _where(trajectory, int(src[i]), toolpath, program)
            w["time_s"] = float(T[i])
            if program is not None:
                w["segment"] = _segment_of(program, float(T[i])) or w["segment"]
            first = {**w, "pair": cm.describe_pair(pairs[0]), "pairs": [cm.describe_pair(p) for p in pairs],
                     "names": list(cm.pair_names[pairs[0]]), "q": [float(x) for x in Q[i]]}
            first["message"] = (f"collision {', '.join(first['pairs'])} at t = {T[i]:.3f} s ({w['segment']}"
                                + (f", waypoint {w['waypoint']}" if w.get("waypoint") is not None else "") + ")")

    # 3. process contact: interference of the abrasive with the workpiece
    d0 = float(cm.cell.tool.penetration)
    sub, depth_pol, depth_link, t_proc = fut_proc.result() if fut_proc is not None else \
        _process_contact(cm, trajectory, R, tol)
    all_depth = list(zip(sub, depth_pol)) + depth_link
    kmax, dmax = max(all_depth, key=lambda x: x[1]) if all_depth else (0, 0.0)
    excess = max(0.0, dmax - d0)
    proc = {
        "nominal_penetration_m": d0,
        "max_interference_m": float(dmax),
        "max_excess_m": float(excess),
        "at": _where(trajectory, int(kmax), toolpath, program) if all_depth else None,
        "min_polishing_interference_m": float(depth_pol.min()) if len(depth_pol) else None,
        "max_polishing_interference_m": float(depth_pol.max()) if len(depth_pol) else None,
        "polishing_samples_evaluated": int(len(sub)),
        "link_samples_near_part": int(len(depth_link)),
        "max_link_interference_m": float(max((x[1] for x in depth_link), default=0.0)),
        "excess_allowed_m": tol.process_excess_m,
    }
    proc_bad = tol.process_excess_m is not None and excess > tol.process_excess_m
    if proc_bad and first is None:
        first = {**proc["at"], "pair": cm.describe_pair(int(process[0])), "names": list(cm.pair_names[int(process[0])]),
                 "message": f"the abrasive plunges {1e3 * dmax:.3f} mm into the workpiece ({1e3 * excess:.3f} mm beyond "
                            f"the nominal {1e3 * d0:.3f} mm) at t = {proc['at']['time_s']:.3f} s"}

    # second line of defence: a penetration the distance pass saw but computeCollisions did not
    # (GJK on warm-started data was seen to miss a 15 mm cylinder-box penetration)
    missed = [int(p) for p in checked if mind[p] < 0 and int(p) not in per_pair]
    for p in missed:
        per_pair[p] = {"pair": cm.describe_pair(p), "names": list(cm.pair_names[p]), "kind": cm.pair_kinds[p],
                       "first_time_s": float(argt[p]), "configurations": None, "found_by": "distance"}
    if missed and first is None:
        p = missed[0]
        first = {"time_s": float(argt[p]), "pair": cm.describe_pair(p), "names": list(cm.pair_names[p]),
                 "message": f"collision {cm.describe_pair(p)}: penetration {-1e3 * mind[p]:.2f} mm at "
                            f"t = {argt[p]:.3f} s (distance query)"}
    ok = not hits and not proc_bad and not missed
    env = checked[np.isfinite(mind[checked])]
    jmin = int(env[np.argmin(mind[env])]) if len(env) else -1
    clearance = {cm.describe_pair(int(p)): {"min_distance_m": float(mind[p]), "at_time_s": float(argt[p])}
                 for p in checked[np.argsort(mind[checked])]}
    near = [k for k, v in clearance.items() if v["min_distance_m"] < tol.collision_spacing_m]
    details = {
        "first": first,
        "collisions": list(per_pair.values()),
        "configurations_in_collision": len(hits),
        "spacing_m": tol.collision_spacing_m,
        "max_motion_between_checks_m": step_bound,
        "configurations_checked": int(len(Q)),
        "min_distance_m": float(mind[jmin]) if jmin >= 0 else None,
        "min_distance_pair": cm.describe_pair(jmin) if jmin >= 0 else None,
        "near_misses": near,
        "clearance": clearance,
        "distance_evaluations": int(n_dist),
        "process": proc,
        "seconds": {"collisions": t_coll, "distances": t_dist, "process": t_proc},
        "rule": "linear joint steps between exported samples, subdivided so that sum_j |dq_j| * R_jg <= spacing "
                "for every body g (R_jg: bound of body g's distance from joint j's axis); clearances by "
                "conservative advancement (next distance after a motion bound of max(spacing, d): no contact can occur before)",
    }
    return {"ok": bool(ok), "details": details}


# --------------------------------------------------------------------------- verify


def _verify_in_workers(pool, cell_model, trajectory, toolpath, program, limits, tolerances, secs):
    """:func:`verify`'s checks with two worker processes: (reach, limits, collision)."""
    # the reach reference, chunks of the clearance pass and the process contact as tasks of two
    # workers, the limits and the rest of the reach here meanwhile (the same results)
    _FORKED.clear()
    t0 = time.perf_counter()
    _FORKED.update(cm=cell_model, trajectory=trajectory, toolpath=toolpath, program=program, limits=limits,
                   tol=tolerances, collision_inputs=_collision_inputs(cell_model, trajectory, tolerances))
    try:
        with pool:  # the workers fork at the first submit, with _FORKED as it is now
            n_pass = len(toolpath.passes)
            fut_ref = [pool.submit(_forked_reference, list(range(i, n_pass, 4))) for i in range(min(4, n_pass))]
            out = {}

            def here():  # in this process, while the workers run the other tasks
                t = time.perf_counter()
                out["limits"] = _check_limits(cell_model, trajectory, toolpath, program, limits, tolerances)
                out["limits_s"] = t1 = time.perf_counter() - t
                t = time.perf_counter()
                parts = [f.result() for f in fut_ref]
                values = {i: v for part in parts for i, v in part[2].items()}
                same = len({(part[0], part[1]) for part in parts}) == 1
                out["reach"] = _check_reach(cell_model, trajectory, toolpath, program, tolerances,
                                            (values, parts[0][0]) if same and parts else None)
                out["reach_s"] = time.perf_counter() - t
                out["seconds"] = t1 + out["reach_s"]

            col = _check_collision(cell_model, trajectory, toolpath, program, tolerances, pool, here)
            if "limits" not in out:
                here()
            secs["collision"] = time.perf_counter() - t0 - out["seconds"]
            reach, lim, secs["reach"], secs["limits"] = out["reach"], out["limits"], out["reach_s"], out["limits_s"]
    finally:
        _FORKED.clear()
    return reach, lim, col


def verify(cell_model, trajectory, toolpath, *, limits, tolerances: Tolerances = Tolerances(), program=None,
           workers: bool | None = None) -> Verification:
    """Check the exported trajectory: reach (tool poses), limits (and rate), collisions.

    Args:
        cell_model: :class:`robotpolish.model.CellModel` of the cell.
        trajectory: :class:`robotpolish.trajectory.Trajectory`, what is exported.
        toolpath: :class:`robotpolish.toolpath.Toolpath` the trajectory must follow.
        limits: :class:`robotpolish.timing.JointLimits` (already scaled by the cell's ``limits``);
            position limits are the robot's (``cell_model.robot.lower/upper``).
        tolerances: :class:`Tolerances`.
        program: the :class:`robotpolish.timing.TimedProgram` the trajectory came from, if any: its
            segments are re-evaluated densely (>= 1 kHz), its pass splines at the IK waypoints,
            and failures are named by segment. Everything else uses the samples only.
        workers: run the checks in two worker processes (the same results); default: when the
            trajectory has ``PARALLEL_MIN_SAMPLES`` samples or more. False when the other core is
            busy anyway (forking and splitting the work cost ~30 % more CPU).

    Returns:
        :class:`Verification`. Nothing raises on a failed check.
    """
    secs = {}
    if workers is None:
        workers = len(trajectory.t) >= PARALLEL_MIN_SAMPLES
    pool = _pool() if workers else None
    if pool is not None:
        try:
            reach, lim, col = _verify_in_workers(pool, cell_model, trajectory, toolpath, program, limits, tolerances,
                                                 secs)
        except Exception as exc:  # e.g. a worker killed: the same checks in this process
            log.warning("checks in worker processes failed (%s: %s); checking in this process",
                        type(exc).__name__, exc)
            pool = None
    if pool is None:
        t0 = time.perf_counter()
        reach = _check_reach(cell_model, trajectory, toolpath, program, tolerances)
        secs["reach"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        lim = _check_limits(cell_model, trajectory, toolpath, program, limits, tolerances)
        secs["limits"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        col = _check_collision(cell_model, trajectory, toolpath, program, tolerances)
        secs["collision"] = time.perf_counter() - t0
    ld, cd, rd = lim["details"], col["details"], reach["details"]

    def worst(kind):
        v = ld["max_ratio"].get(kind, {})
        return float(max(v.values())) if v else 0.0

    metrics = {
        "max_joint_velocity_ratio": worst("velocity"),
        "max_joint_acceleration_ratio": worst("acceleration"),
        "min_collision_distance_m": cd["min_distance_m"],
        "max_position_error_m": rd["max_position_error_m"],
        "max_axis_error_rad": rd["max_axis_error_rad"],
        "max_normal_error_m": rd["max_normal_error_m"],
        "max_process_interference_m": cd["process"]["max_interference_m"],
        "max_process_excess_m": cd["process"]["max_excess_m"],
        "min_polishing_interference_m": cd["process"]["min_polishing_interference_m"],
        "time_share_off_rate_samples": ld["rate"]["time_share_off_rate"],
    }
    v = Verification({"reach": reach, "limits": lim, "collision": col}, metrics, secs)
    log.info("verify: %s in %.2f s (reach %.2f, limits %.2f, collision %.2f)",
             "ok" if v.ok else "FAILED " + ", ".join(v.failures), sum(secs.values()),
             secs["reach"], secs["limits"], secs["collision"])
    return v
