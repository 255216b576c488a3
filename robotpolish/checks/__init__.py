"""Safety checks before export: reach, limits and collisions of the trajectory that is sent.

:func:`verify` looks at the resampled joint trajectory (:class:`robotpolish.planning.trajectory.Trajectory`)
as exported, independently of how it was produced, and densely enough to catch what happens
between samples:

* **reach** (tool poses, :mod:`robotpolish.checks.reach`): forward kinematics at every polishing
  sample against the toolpath at the sample's ``u``, split along the surface normal and
  tangentially;
* **limits** (:mod:`robotpolish.checks.limits`): joint position, velocity, acceleration, jumps
  and jerk at the samples and on the program's own segments; the rate (``u`` proportional to time);
* **collision** (:mod:`robotpolish.checks.collision`): self, environment and process contact at
  configurations spaced by the motion bounds of :mod:`robotpolish.checks.motion`.

What they share (tolerances, results, the verification) is in :mod:`robotpolish.checks.base`.

Units: SI throughout: [m], [rad], [s].
"""

from __future__ import annotations

import logging
import time
from typing import cast

from robotpolish.checks.base import CHECK_NAMES, Check, CheckResult, Details, Tolerances, Verification
from robotpolish.checks.collision import CollisionCheck, CollisionDetails, ProcessContact
from robotpolish.checks.limits import LimitsCheck, LimitsDetails, RateDetails
from robotpolish.checks.motion import collision_configurations, interval_motion_bounds, lever_arms
from robotpolish.checks.reach import ReachCheck, ReachDetails

log = logging.getLogger(__name__)

__all__ = ["Tolerances", "CheckResult", "Check", "Verification", "CHECKS", "CHECK_NAMES", "verify",
           "lever_arms", "interval_motion_bounds", "collision_configurations",
           "ReachCheck", "LimitsCheck", "CollisionCheck", "Details", "ReachDetails", "LimitsDetails",
           "RateDetails", "CollisionDetails", "ProcessContact"]

#: the three checks, in the order of :attr:`Verification.results`
CHECKS: tuple[Check, ...] = (ReachCheck(), LimitsCheck(), CollisionCheck())


def _timed(check: Check, cell_model, trajectory, toolpath, limits, tolerances, program) -> tuple[CheckResult, float]:
    """``check(...)`` and its wall time [s] (where it ran: here or in an executor's process)."""
    t0 = time.perf_counter()
    r = check(cell_model, trajectory, toolpath, limits=limits, tolerances=tolerances, program=program)
    return r, time.perf_counter() - t0


def verify(cell_model, trajectory, toolpath, *, limits, tolerances: Tolerances = Tolerances(), program=None,
           executor=None) -> Verification:
    """Check the exported trajectory: reach (tool poses), limits (and rate), collisions.

    Args:
        cell_model: :class:`robotpolish.model.scene.CellModel` of the cell.
        trajectory: :class:`robotpolish.planning.trajectory.Trajectory`, what is exported.
        toolpath: :class:`robotpolish.planning.toolpath.Toolpath` the trajectory must follow (its
            ``geometries``, when it carries them, are the reach check's reference).
        limits: :class:`robotpolish.planning.timing.JointLimits` (already scaled by the cell's ``limits``);
            position limits are the robot's (``cell_model.robot.lower/upper``).
        tolerances: :class:`Tolerances`.
        program: the :class:`robotpolish.planning.timing.TimedProgram` the trajectory came from, if any: its
            segments are re-evaluated densely (>= 1 kHz), its pass splines at the IK waypoints,
            and failures are named by segment. Everything else uses the samples only.
        executor: where the collision check runs (an object whose ``submit(fn, *args)`` returns a
            call with ``result()``, see :mod:`robotpolish.runtime.executors`), while reach and limits
            run here meanwhile; None: all three here, in turn. The results are the same.

    Returns:
        :class:`Verification`. Nothing raises on a failed check.
    """
    reach_check, limits_check, collision_check = CHECKS
    args = (cell_model, trajectory, toolpath, limits, tolerances, program)
    secs = {}
    call = executor.submit(_timed, collision_check, *args) if executor is not None else None
    try:
        reach, secs["reach"] = _timed(reach_check, *args)
        lim, secs["limits"] = _timed(limits_check, *args)
    except BaseException:
        cancel = getattr(call, "cancel", None)
        if cancel is not None:
            cancel()  # the collision check's result is not needed any more
        raise
    col, secs["collision"] = call.result() if call is not None else _timed(collision_check, *args)
    ld, cd = cast(LimitsDetails, lim.details), cast(CollisionDetails, col.details)
    rd = cast(ReachDetails, reach.details)

    def worst(kind):
        v = ld.max_ratio.get(kind, {})
        return float(max(v.values())) if v else 0.0

    metrics = {
        "max_joint_velocity_ratio": worst("velocity"),
        "max_joint_acceleration_ratio": worst("acceleration"),
        "min_collision_distance_m": cd.min_distance_m,
        "max_position_error_m": rd.max_position_error_m,
        "max_axis_error_rad": rd.max_axis_error_rad,
        "max_normal_error_m": rd.max_normal_error_m,
        "max_process_interference_m": cd.process.max_interference_m,
        "max_process_excess_m": cd.process.max_excess_m,
        "min_polishing_interference_m": cd.process.min_polishing_interference_m,
        "time_share_off_rate_samples": ld.rate.time_share_off_rate,
    }
    v = Verification((reach, lim, col), metrics, secs)
    log.info("verify: %s in %.2f s (reach %.2f, limits %.2f, collision %.2f)",
             "ok" if v.ok else "FAILED " + ", ".join(v.failures), sum(secs.values()),
             secs["reach"], secs["limits"], secs["collision"])
    return v
