"""Exact joints of many tool poses at once from a nearby guess: Gauss-Newton on every waypoint of
a pass together (:func:`exact_poses`), checked by forward kinematics (:func:`_exact_checked`).

Used by :mod:`robotpolish.planning.ik.passes` after placo's follow and when a pass is solved
again with other corner blends. Units: SI (m, rad).
"""

from __future__ import annotations

import numpy as np

from robotpolish.planning.ik.reach import fk_errors
from robotpolish.planning.ik.solver import CellIK

__all__ = ["NEWTON_STEPS", "NEWTON_MAX_STEP", "exact_poses"]

#: Gauss-Newton steps :func:`exact_poses` takes at most; each one squares the error
NEWTON_STEPS = 4
#: a Gauss-Newton step larger than this on any joint [rad] means the guess is not near: :func:`exact_poses` declines
NEWTON_MAX_STEP = 0.2


def exact_poses(cell_model, P: np.ndarray, A: np.ndarray, Q0: np.ndarray):
    """Every waypoint's joints solved exactly from a nearby guess, by Gauss-Newton on all of them at
    once: ``(Q (n, 6) [rad], steps)``, or None (other joint types, a singular Jacobian, a step over
    :data:`NEWTON_MAX_STEP`).

    Each waypoint's full pose is the target: the TCP position ``P`` and unit tool axis ``A`` (n, 3),
    and the spindle roll of the guess ``Q0`` there (its tcp x axis, projected normal to the axis), so
    the free rotation stays the guess's. The steps solve ``J dq = e`` with the tool Jacobians of
    :meth:`~robotpolish.model.scene.CellModel.tcp_jacobians` (position error, and half the sum of the
    axes' cross products for the rotation), at most :data:`NEWTON_STEPS`: each squares the error.
    The result may still miss where the guess was poor: :func:`_exact_checked` checks it.
    """
    Q = np.array(Q0, dtype=float)
    first = cell_model.tcp_jacobians(Q)
    if first is None:
        return None
    p, R, J = first
    X = R[:, :, 0] - np.sum(R[:, :, 0] * A, axis=1)[:, None] * A
    X /= np.linalg.norm(X, axis=1)[:, None]
    goal = np.stack([X, np.cross(A, X), A], axis=2)  # the wanted TCP rotations
    steps = 0
    for steps in range(NEWTON_STEPS + 1):
        if steps:
            p, R, J = cell_model.tcp_jacobians(Q)
        e = np.concatenate([P - p, 0.5 * sum(np.cross(R[:, :, c], goal[:, :, c]) for c in range(3))], axis=1)
        if np.abs(e).max() < 1e-12 or steps == NEWTON_STEPS:
            break
        try:
            dq = np.linalg.solve(J, e[:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(dq)) or np.abs(dq).max() > NEWTON_MAX_STEP:
            return None
        Q += dq
    return Q, steps


def _exact_checked(ik: CellIK, P: np.ndarray, A: np.ndarray, guess: np.ndarray):
    """:func:`exact_poses` from ``guess``, checked: ``(Q, position errors [m], axis errors [rad], TCP
    rotations, steps)``, or None where it declines, a waypoint misses the accuracy or a configuration
    is past a joint limit. The accuracy check is :meth:`~robotpolish.model.scene.CellModel.tcp_poses` (the
    FK kernel that checks itself against Pinocchio), not the solve's own figures."""
    o = ik.options
    exact = exact_poses(ik.cell_model, P, A, guess)
    if exact is None:
        return None
    Q, steps = exact
    T = ik.cell_model.tcp_poses(Q)
    R = T[:, :3, :3]
    pe, ae = fk_errors(T[:, :3, 3], R, P, A)
    if pe.max() > o.tol_position or ae.max() > o.tol_axis or np.any(Q < ik.lower) or np.any(Q > ik.upper):
        return None
    return Q, pe, ae, R, steps
