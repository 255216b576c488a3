"""The reach check (tool poses) and its toolpath reference.

Forward kinematics at every polishing sample against the toolpath at the sample's ``u``: the
continuous toolpath the toolpath's samples were taken from (``Toolpath.geometries``, the
:class:`~robotpolish.planning.toolpath.PassGeometry` of each pass) when the toolpath carries it; else a
cubic spline through the samples. The position error is split along the surface normal (it
changes the penetration, i.e. the pressure) and tangentially (it shifts the pattern).

Tolerances: ``position_m`` (0.01 mm) and ``axis_rad`` (0.01 deg) at the IK waypoints (when the
:class:`~robotpolish.planning.timing.TimedProgram` is given, its pass splines are evaluated at the
waypoints' ``u``) and, between waypoints, ``position_m`` along the normal and ``axis_rad`` on the
axis; tangentially ``tangential_chord_fraction`` (1/4) of the longest chord between toolpath
samples. Why: the joint spline through the waypoints rounds the sharp reversals of the Spade and
Triangular patterns between samples (any executable path must); measured on the example cells
with sharp corners: 0.128 mm tangential = 0.15 chord at the reversal, and <= 0.0013 mm along the
normal and <= 0.003 deg on the axis everywhere.

Units: SI throughout: [m], [rad], [s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from robotpolish.checks.base import CheckResult, Details, Tolerances, first_message, unit, where

__all__ = ["ReachCheck", "ReachDetails", "REFERENCE_CONTINUOUS", "REFERENCE_SPLINE"]

#: ``details["reference"]`` of the reach check: what the tool poses were compared with
REFERENCE_CONTINUOUS = "continuous toolpath"
REFERENCE_SPLINE = "cubic spline through the toolpath samples"


def _sample_count(g, samples_per_loop: int) -> int:
    """Number of samples ``g.sample(samples_per_loop)`` gives (``loops * samples_per_loop + 1``),
    without evaluating the pass."""
    loops = getattr(g, "loops", None)
    if isinstance(loops, (int, np.integer)):
        return int(loops) * int(samples_per_loop) + 1
    return len(g.sample(samples_per_loop))


def _reference(toolpath):
    """Per pass: a function ``u -> (positions, axes, normals)`` of the toolpath, and its kind.

    The continuous toolpath, ``toolpath.geometries``, when the toolpath carries one geometry per
    pass, each giving its pass's number of samples; else cubic splines through the samples.
    """
    geoms = tuple(toolpath.geometries)
    spl = toolpath.samples_per_loop
    if not (geoms and len(geoms) == len(toolpath.passes)
            and all(_sample_count(g, spl) == len(p) for g, p in zip(geoms, toolpath.passes))):
        geoms = None
    out = []
    for i, p in enumerate(toolpath.passes):
        if geoms is not None:
            g = geoms[i]

            def f(u, g=g):
                e = g.evaluate(u)
                return e["positions"], unit(e["axes"]), unit(e["normals"])
            out.append(f)
        else:
            sp, sa, sn = CubicSpline(p.u, p.positions), CubicSpline(p.u, p.axes), CubicSpline(p.u, p.normals)
            out.append(lambda u, sp=sp, sa=sa, sn=sn: (sp(u), unit(sa(u)), unit(sn(u))))
    return out, (REFERENCE_CONTINUOUS if geoms is not None else REFERENCE_SPLINE)


@dataclass(frozen=True, eq=False)
class ReachDetails(Details):
    """The figures of the reach check (``report.json``'s ``checks.reach.details``).

    Attributes:
        reference: what the tool poses were compared with (:data:`REFERENCE_CONTINUOUS` or
            :data:`REFERENCE_SPLINE`).
        samples_checked: polishing samples compared.
        failing_samples: samples beyond a tolerance.
        tolerance_position_m, tolerance_normal_m: [m]; tolerance_axis_rad: [rad].
        tangential_chord_fraction: tangential tolerance, as a fraction of a pass's longest chord [-].
        max_position_error_m, max_normal_error_m, max_tangential_error_m: over the samples [m].
        max_axis_error_rad: over the samples [rad].
        waypoints: at the IK waypoints through the program's pass splines (``checked``,
            ``max_position_error_m`` [m], ``max_axis_error_rad`` [rad], ``first``); ``checked``
            False without a program.
        passes: per pass: ``pass``, ``samples``, ``tangential_tolerance_m`` [m] and its largest
            errors.
        problems: what else failed (``kind``: missing pass, pass coverage, unknown pass,
            waypoint; ``message``), 20 at most.
        first: the first failing sample (its ``where``, errors and ``message``), else the first
            problem, or None.
    """

    reference: str
    samples_checked: int
    failing_samples: int
    tolerance_position_m: float
    tolerance_normal_m: float
    tolerance_axis_rad: float
    tangential_chord_fraction: float
    max_position_error_m: float
    max_normal_error_m: float
    max_tangential_error_m: float
    max_axis_error_rad: float
    waypoints: dict
    passes: list
    problems: list
    first: dict | None


def _check_reach(cm, trajectory, toolpath, program, tol: Tolerances) -> CheckResult:
    ref, ref_kind = _reference(toolpath)
    pol = np.flatnonzero(trajectory.pass_index >= 0)
    n_pass = len(toolpath.passes)
    pe = np.zeros(len(pol))
    ne = np.zeros(len(pol))
    te = np.zeros(len(pol))
    ae = np.zeros(len(pol))
    ttol = np.zeros(len(pol))
    T = cm.tcp_poses(trajectory.q[pol]) if len(pol) else np.zeros((0, 4, 4))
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
        # one sample at the rate (and the slack of samples on another clock)
        du = (trajectory.sample_time + tol.coverage_slack_s) / max(toolpath.loop_time, 1e-12) * (1 + 1e-6)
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
        ae[sel] = np.arccos(np.clip(np.sum(unit(T[sel, :3, 2]) * A, axis=1), -1.0, 1.0))
        ttol[sel] = entry["tangential_tolerance_m"]
        entry.update(max_position_error_m=float(pe[sel].max()), max_normal_error_m=float(ne[sel].max()),
                     max_tangential_error_m=float(te[sel].max()), max_axis_error_rad=float(ae[sel].max()))
        per_pass.append(entry)
    for i in np.unique(pidx):
        if i >= n_pass:
            problems.append({"kind": "unknown pass", "pass": int(i),
                             "message": f"pass index {i} is not in the toolpath"})

    bad = (ne > tol.position_m) | (te > ttol) | (ae > tol.axis_rad)
    first = None
    if bad.any():
        j = int(np.argmax(bad))
        k = int(pol[j])
        kinds = [n for n, b in (("normal", ne[j] > tol.position_m), ("tangential", te[j] > ttol[j]),
                                ("axis", ae[j] > tol.axis_rad)) if b]
        first = {**where(trajectory, k, toolpath, program), "kind": ", ".join(kinds),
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
            Tw = cm.tcp_poses(tp.spline(p.u))
            e = np.linalg.norm(Tw[:, :3, 3] - p.positions, axis=1)
            a = np.arccos(np.clip(np.sum(Tw[:, :3, 2] * unit(p.axes), axis=1), -1.0, 1.0))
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
    ok = bool(not bad.any() and not problems)
    details = ReachDetails(
        reference=ref_kind,
        samples_checked=int(len(pol)),
        failing_samples=int(bad.sum()),
        tolerance_position_m=tol.position_m,
        tolerance_normal_m=tol.position_m,
        tolerance_axis_rad=tol.axis_rad,
        tangential_chord_fraction=tol.tangential_chord_fraction,
        max_position_error_m=float(pe.max()) if len(pe) else 0.0,
        max_normal_error_m=float(ne.max()) if len(ne) else 0.0,
        max_tangential_error_m=float(te.max()) if len(te) else 0.0,
        max_axis_error_rad=float(ae.max()) if len(ae) else 0.0,
        waypoints=wp or {"checked": False},
        passes=per_pass,
        problems=problems[:20],
        first=first,
    )
    return CheckResult("reach", ok, first_message(ok, details), details)


class ReachCheck:
    """The reach check (tool poses), a :class:`~robotpolish.checks.base.Check`; ``limits`` unused."""

    name: str = "reach"

    def __call__(self, cell_model, trajectory, toolpath, *, limits=None, tolerances: Tolerances = Tolerances(),
                 program=None) -> CheckResult:
        return _check_reach(cell_model, trajectory, toolpath, program, tolerances)
