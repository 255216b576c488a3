"""The contact grid of a free-form mesh in charts: each chart a height field seen along its own
direction, so that a blade's two sides, a wrap past 180° or a tube are gridded on the mesh itself.

The mesh's faces are split by their normals (:func:`chart_directions`). Greedily, each chart's
direction ``n_k`` is the area-weighted mean normal of the faces left whose normals are within
:data:`CONE` of it, seeded at the face left with the most such area, until less than
:data:`LEFT_SHARE` of the area is left; then every face goes to the chart whose direction is
nearest its normal: the faces a chart *owns*. Faces owned by one chart face its direction within
the cone, so each chart is a height field seen along ``n_k``.

Each chart (:func:`chart_rays`) is a regular grid of step ``h`` in the plane normal to ``n_k``:
``a`` along the carrier direction as that plane sees it (else the part frame's axis most across
``n_k``), ``b = n_k × a``. A node is the top-most hit along ``-n_k`` on the chart's faces: those it
owns and, in its *margin*, every face within ``reach`` of them that faces ``n_k`` (normal within
:data:`MARGIN_FACING`). A node is *owned* where its hit face is, so the owned nodes of all charts
cover the mesh once; the margin lets the contact model see a footprint that crosses the chart's
border whole (:func:`robotpolish.analysis.contact.contact_map` integrates every chart on its own).

Units: SI (m).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from robotpolish.model.meshes import face_areas_normals
from robotpolish.model.surfaces import barycentric_xy

#: a chart takes the faces whose normals are within this angle of its direction [rad]
CONE = np.radians(50.0)
#: charts are made until less than this share of the mesh's area is left (then it goes to the nearest)
LEFT_SHARE = 2e-3
#: the margin's faces face the chart's direction within this angle [rad] (a height field, area x <= 4)
MARGIN_FACING = np.radians(75.0)
#: the area of a node is ``h² / max(|n · n_k|, NZ_FLOOR)`` (the slope's area, bounded)
NZ_FLOOR = 0.2
#: triangles tried per ray (the nearest centres seen along the chart's direction)
CANDIDATES = 32
#: rays cast at a time
CHUNK = 8192
#: the area round a seed direction is estimated on at most this many faces (drawn at random, seed 0)
SUPPORT_FACES = 20000


@dataclass(frozen=True)
class ChartRays:
    """One chart's nodes, part frame.

    Attributes:
        direction: (3,) the chart's direction ``n_k``. frame: (3, 3) columns ``a``, ``b``, ``n_k``.
        a: (na,) [m]. b: (nb,) [m]: the grid's coordinates in the chart's plane.
        points, normals: (na, nb, 3) hits (NaN where none), normals interpolated from the vertices.
        hit: (na, nb) bool, a face of the chart (owned or margin) is hit.
        owned: (na, nb) bool, the hit face is the chart's own.
        area: (na, nb) [m²] (0 where no hit). ta, tb: (na, nb, 3) surface displacement per unit of
            ``a`` / ``b`` [m/m].
    """

    direction: np.ndarray
    frame: np.ndarray
    a: np.ndarray
    b: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    hit: np.ndarray
    owned: np.ndarray
    area: np.ndarray
    ta: np.ndarray
    tb: np.ndarray


def chart_directions(normals: np.ndarray, areas: np.ndarray, seeds: int = 512) -> tuple[np.ndarray, np.ndarray]:
    """The charts' directions (k, 3) and the chart owning each face (m,) (see the module docstring),
    from unit face normals (m, 3) and areas (m,) [m²]."""
    cos = np.cos(CONE)
    left = areas > 0
    total = float(areas.sum())
    dirs: list[np.ndarray] = []
    rng = np.random.default_rng(0)
    while left.any() and areas[left].sum() > LEFT_SHARE * total and len(dirs) < 64:
        idx = np.flatnonzero(left)
        cand = idx if len(idx) <= seeds else rng.choice(idx, seeds, replace=False)
        few = idx if len(idx) <= SUPPORT_FACES else rng.choice(idx, SUPPORT_FACES, replace=False)
        support = ((normals[few] @ normals[cand].T) > cos).T @ areas[few]  # area within the cone of each seed
        d = normals[cand[int(np.argmax(support))]]
        for _ in range(4):  # the area-weighted mean normal of the cone, a few times
            near = idx[normals[idx] @ d > cos]
            m = (areas[near, None] * normals[near]).sum(axis=0)
            if np.linalg.norm(m) < 1e-12:
                break
            d = m / np.linalg.norm(m)
        take = idx[normals[idx] @ d > cos]
        if not len(take):
            take = idx[:1]
        dirs.append(d)
        left[take] = False
    if not dirs:
        dirs = [np.array([0.0, 0.0, 1.0])]
    D = np.array(dirs)
    return D, np.argmax(normals @ D.T, axis=1)


def _chart_frame(n: np.ndarray, carrier: np.ndarray) -> np.ndarray:
    """Columns ``a`` (the carrier direction in the plane normal to ``n``, else the part axis most
    across ``n``), ``b = n × a``, ``n``."""
    a = carrier - (carrier @ n) * n
    if np.linalg.norm(a) < 0.3:
        axis = np.eye(3)[int(np.argmin(np.abs(n)))]
        a = axis - (axis @ n) * n
    a = a / np.linalg.norm(a)
    return np.stack([a, np.cross(n, a), n], -1)


def chart_rays(surf, carrier: np.ndarray, h: float, reach: float) -> list[ChartRays]:
    """The charts of the mesh surface ``surf`` (its ``V``, ``F``, ``vertex_normals`` and :meth:`hits`, part frame [m]):
    ``carrier`` (3,) the carrier direction, ``h`` the grid step [m], ``reach`` [m] the margin of
    each chart beyond the faces it owns (the footprint's extent: the contact model sees it whole)."""
    V, F = np.asarray(surf.V, float), np.asarray(surf.F, np.int64)
    areas, normals = face_areas_normals(V, F)
    vn = surf.vertex_normals[F].sum(axis=1)  # the faces' normals turned the way the surface's are
    normals = np.where((np.einsum("ij,ij->i", vn, normals) < 0)[:, None], -normals, normals)
    D, owner = chart_directions(normals, areas)
    centres = V[F].mean(axis=1)
    out = []
    for k, n in enumerate(D):
        own = np.flatnonzero(owner == k)
        if not len(own):
            continue
        facing = np.flatnonzero((owner != k) & (normals @ n > np.cos(MARGIN_FACING)))  # the margin's candidates
        near = cKDTree(centres[own]).query(centres[facing], distance_upper_bound=reach)[0] < np.inf
        faces = np.sort(np.concatenate([own, facing[near]]))
        out.append(_rays(surf, V, F, faces, owner[faces] == k, n, _chart_frame(n, carrier), h))
    return out


def _rays(surf, V, F, faces, owned_face, n, frame, h) -> ChartRays:
    """The nodes of one chart: rays along ``-n`` on ``faces`` (``owned_face`` marks the chart's own)."""
    tri = (V[F[faces]]) @ frame  # (m, 3, 3) in the chart's frame
    lo, hi = tri[..., :2].reshape(-1, 2).min(0), tri[..., :2].reshape(-1, 2).max(0)
    a = np.arange(np.floor(lo[0] / h - 1e-9), np.ceil(hi[0] / h - 1e-9) + 1) * h
    b = np.arange(np.floor(lo[1] / h - 1e-9), np.ceil(hi[1] / h - 1e-9) + 1) * h
    A, B = np.meshgrid(a, b, indexing="ij")
    xy = np.stack([A.ravel(), B.ravel()], -1)
    tree = cKDTree(tri[..., :2].mean(axis=1))
    k = min(CANDIDATES, len(faces))
    P, N = np.empty((len(xy), 3)), np.empty((len(xy), 3))
    hit, owned = np.zeros(len(xy), bool), np.zeros(len(xy), bool)
    for s in range(0, len(xy), CHUNK):  # the top-most hit of each ray, a chunk of rays at a time
        q = xy[s:s + CHUNK]
        cand = tree.query(q, k=k)[1].reshape(len(q), -1)
        T = tri[cand]
        lam, inside = barycentric_xy(q, T[..., :2])
        j = np.argmax(np.where(inside, np.einsum("nkc,nkc->nk", lam, T[..., 2]), -np.inf), axis=1)
        P[s:s + CHUNK], N[s:s + CHUNK], hit[s:s + CHUNK] = surf.hits(faces[cand], lam, inside, j)
        owned[s:s + CHUNK] = owned_face[cand[np.arange(len(q)), j]]
    owned &= hit
    shape = A.shape
    P, N, hit, owned = P.reshape(shape + (3,)), N.reshape(shape + (3,)), hit.reshape(shape), owned.reshape(shape)
    Nc = N @ frame  # normals in the chart's frame
    nz = np.where(hit, np.abs(Nc[..., 2]), 1.0)
    area = np.where(hit, h * h / np.maximum(nz, NZ_FLOOR), 0.0)
    slope = -Nc[..., :2] / np.maximum(nz, NZ_FLOOR)[..., None]
    ta = frame[:, 0] + slope[..., 0, None] * n
    tb = frame[:, 1] + slope[..., 1, None] * n
    P = np.where(hit[..., None], P, np.nan)
    return ChartRays(n, frame, a, b, P, N, hit, owned, area, ta, tb)
