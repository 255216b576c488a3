"""Motion bounds of the collision bodies: lever arms, interval motion bounds, and the
configurations at which collisions are checked.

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

import coal
import numpy as np

from robotpolish.checks.base import Tolerances

__all__ = ["lever_arms", "interval_motion_bounds", "collision_configurations"]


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
    ancestors: list[list[int]] = [[] for _ in range(nj)]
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


def pair_weights(cm, R: np.ndarray) -> np.ndarray:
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
    return _interval_motion_bounds(cm, np.abs(np.diff(q, axis=0)), q, R).T


def _interval_motion_bounds(cm, dq: np.ndarray, q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """:func:`interval_motion_bounds` transposed, (n_geometries, m-1) contiguous [m], from
    ``dq = |diff(q)|`` (m-1, nq) [rad]."""
    GT = np.ascontiguousarray((dq @ R).T)
    if len(dq) == 0:
        return GT
    steps = cm.joint_steps(q)
    if steps is None:
        return GT
    d_origin, d_rot = steps
    s1 = dq.sum(axis=1)
    s2 = s1 * s1
    for g, go in enumerate(cm.collision_model.geometryObjects):
        j = go.parentJoint
        if j == 0:
            continue
        K = s2 * R[:, g].max()
        np.minimum(GT[g], d_origin[j] + _farthest_from_joint(go) * d_rot[j] + 1.5 * K, out=GT[g])
    return GT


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


def collision_inputs(cm, trajectory, tol: Tolerances):
    """Lever arms, collision configurations (:func:`collision_configurations`) and the cumulative
    motion bound of each pair over them, ``M`` (n_pairs, n_configurations) [m]."""
    R = lever_arms(cm)
    q = trajectory.q
    dq = np.abs(np.diff(q, axis=0))
    GT = _interval_motion_bounds(cm, dq, q, R)  # (n_geometries, m-1)
    Q, T, src, bound, n_sub = collision_configurations(q, trajectory.t, R, tol.collision_spacing_m, GT.T)
    # relative motion of each pair per sample interval: the lever-arm bound without the joints the
    # two bodies share, or the sum of the two bodies' own bounds (one of them 0 for a fixed body)
    W = pair_weights(cm, R)
    a = np.array([i for i, _ in cm.pairs], dtype=int)
    b = np.array([k for _, k in cm.pairs], dtype=int)
    dM = W.T @ dq.T  # (n_pairs, m-1)
    M = np.empty((len(cm.pairs), len(Q)))  # (n_pairs, M), built row-major (no transposed copy)
    M[:, 0] = 0.0
    for p in range(len(cm.pairs)):  # pair by pair: row-sized temporaries
        np.minimum(dM[p], GT[a[p]] + GT[b[p]], out=dM[p])
        # within an interval split in n parts each part moves at most 1/n of the interval's bound
        np.cumsum(np.repeat(dM[p] / n_sub, n_sub), out=M[p, 1:])
    return R, Q, T, src, bound, n_sub, M
