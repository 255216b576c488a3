"""Timing stage: TOPP-RA, the exact maximum uniform rate, ruckig link moves (real libraries).

Joint paths are synthetic (no IK stage): the UR10 home configuration plus smooth sinusoids of
a few degrees with a period of one loop (like a trochoid's joint image), or triangle waves
(sharp reversals, like the Spade and Triangular patterns), 64 samples per loop.

Finite-difference tolerance: limits are checked on the resampled trajectory (8 ms) with first
differences of ``q`` (velocity) and second differences (acceleration), which average the true
derivative over one or two samples and so never exceed its maximum; the tolerance
``FD_TOL = 0.5 %`` covers TOPP-RA's residual overshoot between gridpoints (measured <= 0.1 %
with the defaults: refinement to 1e-3 against limits scaled by 0.995) and rounding.
"""

from __future__ import annotations

from importlib.metadata import distribution

import numpy as np
import pinocchio as pin
import pytest
import ruckig

from robotpolish.planning.ik import JointPath, PassJoints
from robotpolish.planning.timing import (
    JointLimits,
    Segment,
    Station,
    TimeLaw,
    link_move,
    max_uniform_rate,
    pass_spline,
    time_pass,
    time_program,
)
from robotpolish.planning.timing.windows import WindowLaw, _law_excess, toppra_window, window_ranges
from robotpolish.runtime.heavy import toppra

DEG = np.pi / 180
SPL = 64  # samples per loop
DT = 0.008  # resampling period [s]
FD_TOL = 0.005
LIMITS = JointLimits(
    velocity=np.array([120, 120, 180, 180, 180, 180]) * DEG,
    acceleration=np.full(6, 300 * DEG),
    jerk=np.full(6, 3000 * DEG),
)
AMPLITUDE = np.array([4, 3, 5, 4, 3, 6]) * DEG
PHASE = np.array([0.0, 0.05, 0.11, 0.18, 0.3, 0.4])  # [loops]
APPROACH = np.array([0, -0.1, 0.1, 0, 0, 0])  # [rad] joint offset of the approach configurations


def _ur10():
    files = distribution("example-robot-data").files
    urdf = next(f for f in files if str(f).endswith("ur_description/urdf/ur10_robot.urdf"))
    return pin.buildModelFromUrdf(str(urdf.locate()))


@pytest.fixture(scope="module")
def ur10():
    model = _ur10()
    home = np.array([0, -90, 90, -90, -90, 0]) * DEG
    names = tuple(model.names[1:])
    return model, home, names


def _tri(u):
    return 1 - 4 * np.abs(((u + 0.25) % 1) - 0.5)


def _pass(index, home, loops=3, shape="sin"):
    u = np.arange(loops * SPL + 1) / SPL
    base = home + np.array([0.1, 0.05, 0, 0, 0, 0]) * index
    drift = np.outer(u / loops, [0.2, 0.1, -0.1, 0.05, 0, 0])
    w = np.sin(2 * np.pi * (u[:, None] + PHASE)) if shape == "sin" else _tri(u[:, None] + PHASE)
    q = base + drift + AMPLITUDE * w
    z = np.zeros(len(u))
    return PassJoints(index, u, q, z, z, np.zeros_like(q), z, "synthetic")


def _path(names, home, n=3, **kw):
    return JointPath(names, tuple(_pass(i, home, **kw) for i in range(n)))


def _program(ur10, loop_time, n=3, **kw):
    model, home, names = ur10
    jp = _path(names, home, n=n, **kw)
    a0 = np.array([p.q[0] + APPROACH for p in jp.passes])
    a1 = np.array([p.q[-1] + APPROACH for p in jp.passes])
    for q in (*a0, *a1, *(p.q for p in jp.passes)):  # the synthetic paths are inside the UR10's range
        assert np.all(q >= model.lowerPositionLimit) and np.all(q <= model.upperPositionLimit)
    return jp, time_program(jp, a0, a1, home, LIMITS, loop_time, DT)


def _fd_ratios(tr):
    """Max |FD velocity|/v_max and |FD acceleration|/a_max on the uniform part of the samples."""
    q, t = tr.q, tr.t
    uni = np.abs(np.diff(t) - DT) < 1e-12
    v = np.diff(q, axis=0) / DT
    a = (q[2:] - 2 * q[1:-1] + q[:-2]) / DT**2
    ok_a = uni[1:] & uni[:-1]
    return (np.abs(v[uni]) / LIMITS.velocity).max(), (np.abs(a[ok_a]) / LIMITS.acceleration).max()


def _ordered_pieces(prog):
    links, passes = iter(prog.links), iter(prog.passes)
    return [next(links) if s.kind == "link" else next(passes) for s in prog.segments]


def _state(piece, t):
    q, qd, qdd = piece.at(np.array([t]))[:3]
    return q[0], qd[0], qdd[0]


# ---------------------------------------------------------------------------------------------


def test_max_uniform_rate_is_exact(ur10):
    _, home, _ = ur10
    for shape in ("sin", "tri"):
        pj = _pass(0, home, shape=shape)
        sp = pass_spline(pj.u, pj.q)
        ur = max_uniform_rate(sp, LIMITS)
        uu = np.linspace(pj.u[0], pj.u[-1], 400_001)
        d1, d2 = np.abs(sp(uu, 1)), np.abs(sp(uu, 2))
        with np.errstate(divide="ignore"):  # |q''| = 0 at the triangle's straight parts
            dense = np.minimum(LIMITS.velocity / d1, np.sqrt(LIMITS.acceleration / d2))
        k = np.unravel_index(np.argmin(dense), dense.shape)
        assert ur.rate_max == pytest.approx(dense.min(), rel=1e-6)
        assert ur.rate_max <= dense.min() * (1 + 1e-12)  # never above any sampled bound
        # the reported joint, place and kind bind there (minima may repeat from loop to loop)
        j = ur.joint
        at = (LIMITS.velocity[j] / abs(sp(ur.u, 1)[j]) if ur.kind == "velocity"
              else np.sqrt(LIMITS.acceleration[j] / abs(sp(ur.u, 2)[j])))
        assert at == pytest.approx(ur.rate_max, rel=1e-9)
        assert dense[:, j].min() == pytest.approx(dense.min(), rel=1e-6) or j == k[1]
        assert ur.min_feasible_loop_time_s == pytest.approx(1 / ur.rate_max)
        assert ur.kind in ("velocity", "acceleration")


def test_feasible_path_runs_at_rate(ur10):
    loop_time = 1.5
    jp, prog = _program(ur10, loop_time)
    tr = prog.trajectory
    assert all(p.at_rate and not p.toppra_used and p.warning is None for p in prog.passes)
    assert prog.warnings == ()
    # du/dt from the resampled trajectory
    same = tr.polishing[1:] & tr.polishing[:-1] & (tr.pass_index[1:] == tr.pass_index[:-1])
    dt = np.diff(tr.t)[same]
    ratio = np.diff(tr.u)[same] / dt * loop_time
    on_rate = np.abs(ratio - 1) <= 0.01
    assert dt[on_rate].sum() / dt.sum() >= 0.99
    # polishing time = loops x loop_time
    loops = sum(p.u[-1] - p.u[0] for p in jp.passes)
    assert prog.metrics["polishing_time_s"] == pytest.approx(loops * loop_time, rel=0.01)
    assert tr.polishing.sum() * DT == pytest.approx(loops * loop_time, rel=0.01)
    assert prog.metrics["time_proportionality_error"] < 0.01
    assert prog.metrics["time_share_off_rate"] == 0.0
    assert prog.metrics["cycle_time_s"] == pytest.approx(tr.duration)
    assert np.all(np.isnan(tr.u[~tr.polishing]))
    # pass u starts at the first sample: the pass is entered at its rate
    for p in prog.passes:
        assert p.law.sd[0] == pytest.approx(1 / loop_time)


@pytest.mark.parametrize("shape, loop_time", [("sin", 1.5), ("tri", 1.5), ("sin", 0.8)])
def test_limits_hold_by_finite_differences(ur10, shape, loop_time):
    _, prog = _program(ur10, loop_time, shape=shape)
    tr = prog.trajectory
    v_fd, a_fd = _fd_ratios(tr)
    assert v_fd <= 1 + FD_TOL
    assert a_fd <= 1 + FD_TOL
    # the exact sampled derivatives too
    assert (np.abs(tr.qd) / LIMITS.velocity).max() <= 1 + FD_TOL
    assert (np.abs(tr.qdd) / LIMITS.acceleration).max() <= 1 + FD_TOL
    assert max(p.limit_ratio for p in prog.passes) <= 1 + 1e-3
    # jerk of the link moves (third differences wholly inside one link move)
    seg = np.searchsorted([s.t0 for s in prog.segments], tr.t, side="right") - 1
    is_link = np.array([prog.segments[k].kind == "link" for k in seg])
    jerk = np.diff(tr.q, 3, axis=0) / DT**3
    uniform = np.abs(tr.t[3:] - tr.t[:-3] - 3 * DT) < 1e-9
    inside = is_link[:-3] & (seg[:-3] == seg[3:]) & uniform
    assert inside.sum() > 100
    assert (np.abs(jerk[inside]) / LIMITS.jerk).max() <= 1 + FD_TOL


def test_too_short_loop_time_reports_binding_joint(ur10):
    _, home, _ = ur10
    pj = _pass(0, home)
    t_min = max_uniform_rate(pass_spline(pj.u, pj.q), LIMITS).min_feasible_loop_time_s

    slow = time_pass(pj, LIMITS, 0.95 * t_min)
    assert not slow.at_rate and slow.toppra_used
    w = slow.warning
    assert w is not None and w.min_feasible_loop_time_s == pytest.approx(t_min)
    assert w.joint == slow.uniform.joint and w.kind in ("velocity", "acceleration")
    assert "joint" in w.message
    assert slow.slowed and min(r.min_rate_ratio for r in slow.slowed) < 0.99
    assert slow.limit_ratio <= 1 + 1e-3

    for factor in (1.0, 1.01):  # fed back, the minimum feasible loop time times at the rate
        ok = time_pass(pj, LIMITS, factor * t_min)
        assert ok.at_rate and not ok.toppra_used and ok.warning is None and ok.slowed == ()
        assert ok.limit_ratio <= 1 + 1e-9
        if factor == 1.0:
            assert ok.limit_ratio == pytest.approx(1.0)  # the binding joint sits at its limit

    # the whole program at 1.01 x the min feasible loop time: at rate and within limits
    _, prog = _program(ur10, 1.01 * t_min, n=2)
    assert prog.metrics["time_proportionality_error"] < 1e-9
    assert prog.metrics["min_feasible_loop_time_s"] == pytest.approx(
        max(p.uniform.min_feasible_loop_time_s for p in prog.passes)
    )
    v_fd, a_fd = _fd_ratios(prog.trajectory)
    assert v_fd <= 1 + FD_TOL and a_fd <= 1 + FD_TOL
    # and at 0.95 x: warnings, still timed within limits
    _, prog = _program(ur10, 0.95 * t_min, n=2)
    assert len(prog.warnings) == 2 and prog.metrics["time_share_off_rate"] > 0
    v_fd, a_fd = _fd_ratios(prog.trajectory)
    assert v_fd <= 1 + FD_TOL and a_fd <= 1 + FD_TOL


@pytest.mark.parametrize("shape", ["sin", "tri"])
def test_junctions_are_continuous(ur10, shape):
    _, prog = _program(ur10, 1.5, shape=shape)
    pieces = _ordered_pieces(prog)
    assert len(pieces) == 4 * 3 + 1
    for left, right, seg in zip(pieces[:-1], pieces[1:], prog.segments[1:]):
        q0, v0, a0 = _state(left, left.duration)
        q1, v1, a1 = _state(right, 0.0)
        assert np.abs(q1 - q0).max() < 1e-9, seg.label
        assert np.abs(v1 - v0).max() < 1e-9, seg.label
        assert np.abs(a1 - a0).max() < 1e-6, seg.label  # acceleration too (ruckig matches it)
        assert seg.t0 == pytest.approx(prog.segments[prog.segments.index(seg) - 1].t1)
    # the resampled trajectory starts and ends at home, at rest
    tr = prog.trajectory
    np.testing.assert_allclose(tr.q[0], ur10[1], atol=1e-12)
    np.testing.assert_allclose(tr.q[-1], ur10[1], atol=1e-9)
    assert np.abs(tr.qd[[0, -1]]).max() < 1e-9


def test_sharp_corners_slow_down_and_are_reported(ur10):
    loop_time = 1.5
    _, home, _ = ur10
    pj = _pass(0, home, shape="tri")
    tp = time_pass(pj, LIMITS, loop_time)
    assert tp.toppra_used and not tp.at_rate and tp.warning is not None
    assert len(tp.slowed) >= 3 * 2  # at least the two reversals of one joint per loop
    corners = np.concatenate([np.arange(-1, 5) + c for c in (0.25, 0.75)])[:, None] - PHASE[None, :]
    corners = corners[(corners >= 0) & (corners <= 3)]
    for r in tp.slowed:
        assert r.min_rate_ratio < 0.99 and r.time_lost_s > 0
        assert r.u_start <= r.u_min <= r.u_end
        # every slowed range holds a reversal of some joint (within one sample)
        assert np.any((corners >= r.u_start - 1 / SPL) & (corners <= r.u_end + 1 / SPL)), r
    # outside the slowed ranges the pass is at the rate
    s, sd, _ = tp.law(np.linspace(0, tp.duration, 20001))
    inside = np.zeros(len(s), bool)
    for r in tp.slowed:
        inside |= (s >= r.u_start) & (s <= r.u_end)
    assert np.all(np.abs(sd[~inside] * loop_time - 1) <= 0.01)
    assert tp.limit_ratio <= 1 + 1e-3
    # the program reports it in its metrics
    _, prog = _program(ur10, loop_time, shape="tri")
    assert prog.metrics["time_share_off_rate"] > 0.05
    assert prog.metrics["time_proportionality_error"] > 0.1


def test_entry_at_rest(ur10):
    _, home, names = ur10
    jp = _path(names, home, n=1)
    a0 = np.array([p.q[0] + APPROACH for p in jp.passes])
    a1 = np.array([p.q[-1] + APPROACH for p in jp.passes])
    prog = time_program(jp, a0, a1, home, LIMITS, 1.5, DT, entry="rest")
    p = prog.passes[0]
    assert p.law.sd[0] == 0 and p.law.sd[-1] == 0 and p.toppra_used
    assert prog.metrics["time_proportionality_error"] == pytest.approx(1.0)
    assert prog.metrics["time_share_off_rate"] < 0.1  # only the two ramps
    v_fd, a_fd = _fd_ratios(prog.trajectory)
    assert v_fd <= 1 + FD_TOL and a_fd <= 1 + FD_TOL


def test_link_move_matches_ruckig_and_limits():
    rng = np.random.default_rng(7)
    for _ in range(20):
        q0, q1 = rng.uniform(-1, 1, 6), rng.uniform(-1, 1, 6)
        v1, a1 = rng.uniform(-0.3, 0.3, 6), rng.uniform(-1, 1, 6)
        mv = link_move(q0, np.zeros(6), q1, v1, LIMITS.velocity, LIMITS.acceleration, LIMITS.jerk, a1=a1)
        ts = np.linspace(0, mv.duration, 200)
        q, qd, qdd = mv.at(ts)
        # against ruckig's own evaluation
        otg, inp, traj = ruckig.Ruckig(6), ruckig.InputParameter(6), ruckig.Trajectory(6)
        inp.current_position, inp.current_velocity, inp.current_acceleration = q0, [0] * 6, [0] * 6
        inp.target_position, inp.target_velocity, inp.target_acceleration = q1, v1, a1
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = LIMITS.velocity, LIMITS.acceleration, LIMITS.jerk
        assert otg.calculate(inp, traj) == ruckig.Result.Working
        ref = np.array([np.concatenate(traj.at_time(t)[:3]) for t in ts])
        np.testing.assert_allclose(np.hstack([q, qd, qdd]), ref, atol=1e-10)
        np.testing.assert_allclose(q[-1], q1, atol=1e-10)
        np.testing.assert_allclose(qd[-1], v1, atol=1e-10)
        assert (np.abs(qd) / LIMITS.velocity).max() <= 1 + 1e-9
        assert (np.abs(qdd) / LIMITS.acceleration).max() <= 1 + 1e-9
        assert (np.abs(mv.phase_j) / LIMITS.jerk[:, None]).max() <= 1 + 1e-9


def test_time_law_is_toppra_const_accel(ur10):
    """Our TimeLaw reproduces toppra's ParametrizeConstAccel for the same gridpoints and sd."""
    _, home, _ = ur10
    pj = _pass(0, home, loops=1, shape="tri")
    sp = pass_spline(pj.u, pj.q)
    path = toppra().SplineInterpolator(pj.u, pj.q)  # same curve: scipy not-a-knot cubic
    np.testing.assert_allclose(path(pj.u[:10] + 0.003, 2), sp(pj.u[:10] + 0.003, 2), atol=1e-9)
    grid = np.linspace(0, 1, 129)
    sd = 0.4 + 0.2 * np.sin(6 * grid)
    ref = toppra().parametrizer.ParametrizeConstAccel(path, grid, sd)
    law = TimeLaw.from_knots(grid, sd)
    assert law.duration == pytest.approx(ref.duration, rel=1e-9)
    ts = np.linspace(0, law.duration, 777)
    s, sdt, sdd = law(ts)
    np.testing.assert_allclose(sp(s), ref(ts), atol=1e-9)
    np.testing.assert_allclose(sp(s, 1) * sdt[:, None], ref(ts, 1), atol=1e-7)


def test_local_windows_join_the_closed_form(ur10):
    """A local sharp bump: TOPP-RA only on a window around it, constant rate elsewhere."""
    loop_time = 1.5
    _, home, names = ur10
    p = _pass(0, home)
    q = p.q.copy()
    q[:, 2] += 3 * DEG * np.exp(-(((p.u - 1.3) / 0.02) ** 2))  # a sharp 3 deg bump at u = 1.3
    pj = PassJoints(0, p.u, q, p.position_error, p.axis_error, p.limit_margin, p.manipulability, p.branch)
    tp = time_pass(pj, LIMITS, loop_time)
    assert tp.toppra_used and len(tp.toppra_windows) == 1
    (w0, w1), = tp.toppra_windows
    assert 0 < w0 < 1.3 < w1 < 3 and w1 - w0 < 1.0
    assert tp.slowed and all(w0 <= r.u_start and r.u_end <= w1 for r in tp.slowed)
    # constant rate outside the window, slowed inside, continuous path velocity at the joins
    s, sd, _ = tp.law(np.linspace(0, tp.duration, 50001))
    out = (s < w0) | (s > w1)
    assert np.all(np.abs(sd[out] * loop_time - 1) < 1e-9)
    assert np.abs(np.diff(sd)).max() < 0.01
    assert tp.limit_ratio <= 1 + 1e-3
    jp = JointPath(names, (pj,))
    prog = time_program(jp, [q[0] + APPROACH], [q[-1] + APPROACH], home, LIMITS, loop_time, DT)
    v_fd, a_fd = _fd_ratios(prog.trajectory)
    assert v_fd <= 1 + FD_TOL and a_fd <= 1 + FD_TOL
    assert 0 < prog.metrics["time_share_off_rate"] < 0.2


def test_window_ranges_widen_and_merge():
    bad = np.zeros(10, bool)
    assert window_ranges(bad, 3) == []
    bad[[1, 6]] = True
    assert window_ranges(bad, 0) == [[1, 2], [6, 7]]
    assert window_ranges(bad, 1) == [[0, 3], [5, 8]]
    assert window_ranges(bad, 2) == [[0, 9]]  # [0, 4) and [4, 9) touch: one window
    assert window_ranges(bad, 5) == [[0, 10]]  # clipped to the intervals


def test_toppra_window_from_rest_to_rest(ur10):
    """One window over a whole pass with sharp reversals: a law within the limits between
    gridpoints, at rest at both ends and never above the rate cap."""
    _, home, _ = ur10
    pj = _pass(0, home, loops=1, shape="tri")
    sp = pass_spline(pj.u, pj.q)
    rate = 1 / 1.5
    win = toppra_window(sp, sp.x[0], sp.x[-1], rate, LIMITS, 0.0, 0.0, np.full(len(sp.x) - 1, 4), 0.995)
    assert isinstance(win, WindowLaw)
    assert win.grid[0] == sp.x[0] and win.grid[-1] == sp.x[-1] and np.all(np.diff(win.grid) > 0)
    assert win.sd[0] == 0 and win.sd[-1] == 0 and np.all(win.sd <= rate)
    assert win.excess == pytest.approx(_law_excess(sp, win.grid, win.sd, LIMITS).max())
    assert win.excess <= 1 + 1e-3
    assert np.any(win.sd < 0.99 * rate)  # the reversals slow it down


def test_segments_are_typed_and_labelled_as_the_reports_name_them(ur10):
    jp, prog = _program(ur10, 1.5, n=2)
    a0 = np.array([p.q[0] + APPROACH for p in jp.passes])
    a1 = np.array([p.q[-1] + APPROACH for p in jp.passes])
    _, home, _ = ur10
    high = time_program(jp, a0, a1, home, LIMITS, 1.5, DT, clearance_start=a0 + 0.05, clearance_end=a1 + 0.05)
    assert [s.label for s in prog.segments] == [
        "home->approach 0", "approach 0->pass 0", "pass 0", "pass 0->retract 0",
        "retract 0->approach 1", "approach 1->pass 1", "pass 1", "pass 1->retract 1", "retract 1->home"]
    assert [s.label for s in high.segments] == [
        "home->clearance 0", "clearance 0->approach 0", "approach 0->pass 0", "pass 0", "pass 0->retract 0",
        "retract 0->clearance 0", "clearance 0 end->clearance 1", "clearance 1->approach 1", "approach 1->pass 1",
        "pass 1", "pass 1->retract 1", "retract 1->clearance 1", "clearance 1 end->home"]
    # the move up from the retract point reaches the transit point above the pass's end, not its start
    up = high.segments[5].segment
    assert (up.start, up.end) == (Station("retract", 0), Station("clearance_end", 0))
    assert up.pass_index == 0 and not up.touches_pass
    assert high.segments[2].segment.touches_pass and high.segments[6].segment.pass_index == 1
    assert [s.index for s in prog.segments if s.kind == "pass"] == [0, 1]
    assert Segment.link(Station("retract", 1), Station("home")).pass_index == 1
    assert Segment.link(Station("home"), Station("home")).pass_index is None
    # a via point keeps the move's segment (two pieces, one label)
    via = time_program(jp, a0, a1, home, LIMITS, 1.5, DT, vias={"retract 0->approach 1": [0.5 * (a1[0] + a0[1])]})
    labels = [s.label for s in via.segments]
    assert labels.count("retract 0->approach 1") == 2 and len(labels) == len(prog.segments) + 1
