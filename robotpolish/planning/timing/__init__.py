"""Timing: joint paths to a timed joint trajectory at ``u`` proportional to time (docs/design.md §4).

The paper's optimisation needs ``du/dt = 1/loop_time`` while polishing. This package makes that
happen within the joints' velocity and acceleration limits:

* :mod:`.rate`: each pass's joint waypoints ``q(u)`` are interpolated by one cubic spline in
  ``u`` (:func:`pass_spline`). With a constant rate ``r = du/dt`` the joint velocity is
  ``q'(u) r`` and the acceleration ``q''(u) r^2``, so the largest constant rate a pass allows
  follows exactly from the spline's coefficients (:func:`max_uniform_rate`).
* :mod:`.windows`: every time law (closed form or TOPP-RA) is a :class:`TimeLaw`: knots with
  path velocities and constant path acceleration between them (TOPP-RA's
  ``ParametrizeConstAccel``); TOPP-RA runs on windows of the pass spline.
* :mod:`.passes`: where ``1/loop_time`` is feasible the time law is the closed form
  ``u(t) = u0 + t/loop_time``. Only the windows of ``u`` around the places where it is not
  (sharp reversals, a loop time that is too short) are timed with TOPP-RA, with the path speed
  capped at ``1/loop_time`` and entered and left at that rate, so the pass keeps ``u``
  proportional to time everywhere else (:func:`time_pass`).
* :mod:`.links`: moves between passes are jerk-limited state-to-state joint moves from ruckig
  (:func:`link_move`).
* :mod:`.program`: :func:`time_program` assembles home -> approach -> pass -> retract -> ... ->
  home and resamples it every ``sample_time`` into one
  :class:`robotpolish.planning.trajectory.Trajectory`. By default a pass is entered *at its rate*:
  ruckig brings the robot to the pass start with the pass's own start velocity and
  acceleration, so the pass runs at constant rate from its first sample and velocity and
  acceleration are continuous at every junction.

Units: joint angles [rad], ``u`` [loops], time [s], rates ``du/dt`` [loops/s].
"""

from robotpolish.planning.timing.links import LinkMove, link_move
from robotpolish.planning.timing.passes import SlowedRange, TimedPass, TimingWarning, time_pass
from robotpolish.planning.timing.program import TimedProgram, TimedSegment, time_program
from robotpolish.planning.timing.rate import OFF_RATE_TOLERANCE, JointLimits, UniformRate, max_uniform_rate, pass_spline
from robotpolish.planning.timing.windows import TimeLaw
from robotpolish.planning.trajectory import Segment, Station

__all__ = [
    "OFF_RATE_TOLERANCE",
    "JointLimits",
    "UniformRate",
    "TimeLaw",
    "SlowedRange",
    "TimingWarning",
    "TimedPass",
    "LinkMove",
    "Segment",
    "Station",
    "TimedSegment",
    "TimedProgram",
    "pass_spline",
    "max_uniform_rate",
    "time_pass",
    "link_move",
    "time_program",
]
