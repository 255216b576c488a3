"""A free-form mesh surface: any triangle mesh, not only a height field seen from +z.

:class:`FreeformMesh` makes its raster carrier the way ROS-Industrial Noether's plane-slicer
raster does: the passes are the section curves of the mesh by parallel planes (trimesh's
``intersections.mesh_plane``). The planes are normal to ``e = z × d`` (``d`` the carrier
direction), so every pass runs along ``d`` as on the other surfaces, and they are placed so that
their sections lie ``step_over`` apart *on the surface*: along the spine, the section of the mesh
by the plane normal to ``d`` through the centre of its bounding box (its longest piece), measured
by arc length.

Edges (:mod:`robotpolish.model.creases`, ``carrier.crease``): every section is split where the
surface normal turns fast (a blade's leading and trailing edges), each side between edges is its
own set of passes, and the edges are left out (:attr:`FreeformMesh.edges` says how much). Where
the spine itself crosses edges (passes along a blade's span), each side's passes are made on
*stations*, the sections normal to ``d`` every :data:`~robotpolish.model.surfaces.RASTER_SPACING`:
the side's piece of each station followed from the spine's, its middle smoothed along the side,
and a pass the points at the same arc length from those middles, so the passes lie ``step_over``
apart along every station however the side twists. Otherwise the planes normal to ``e`` are
placed along every spine curve that holds a pass, each pass the piece of its section nearest the
plane's point. A section without edges that closes on itself (around a smooth tube) is one pass
around it. The sides are polished one after the other (:func:`order_sides`).

Per pass: the section's segments chained into curves; the curve nearest the spine's point kept;
oriented along ``+d`` (open curves) or counter-clockwise about ``e`` (closed ones, starting at
the point least along ``d``); trimmed by ``margin`` along its length at both ends (open curves);
resampled every :data:`~robotpolish.model.surfaces.RASTER_SPACING`. The passes are then directed
for the shortest link moves (:func:`link_order`): a serpentine over open passes. Normals: the mesh's
area-weighted vertex normals interpolated on each point's face, then smoothed along the pass by a
Gaussian of standard deviation ``max(2 mm, R / 2)`` (``R`` the pattern's half amplitude: the
footprint's reach across). Tool axis ``V = n × t``, tangent to the surface across the pass.

Orientation: a closed mesh outward (trimesh's repair makes it so); an open one as the file winds
it, turned over when its area-weighted mean normal clearly points to ``-z`` (more than a quarter
of its area; a patch is seen from ``+z`` as the height field is, an open tube keeps its winding).
``project`` is the exact closest point on the mesh. :meth:`raycast` casts vertical rays and keeps
the top-most hit; the contact analysis grids the mesh in charts instead, each seen along its own
direction (:mod:`robotpolish.analysis.charts`), so both sides of a blade are analysed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from robotpolish.cell.spec import SurfaceSpec
from robotpolish.errors import CellError
from robotpolish.model.creases import CREASE_ANGLE, CREASE_ARC, EdgeReport, Piece, split
from robotpolish.model.meshes import MeshQueries
from robotpolish.model.surfaces import RASTER_SPACING, CarrierPoints, Mesh, _pass_offsets, _unit, barycentric_xy
from robotpolish.runtime.heavy import ndimage, trimesh

#: the normals' smoothing along a pass: at least this standard deviation [m]
NORMAL_SMOOTHING = 2e-3
#: a pass made on stations smoothed along itself by this standard deviation [stations, 1 mm apart]
STATION_SMOOTHING = 2.0


def is_height_field(V: np.ndarray, F: np.ndarray) -> bool:
    """Whether every face, wound as most of them, faces ``+z`` (or every face ``-z``): the mesh is a
    patch seen from ``+z`` that :class:`~robotpolish.model.surfaces.Mesh` takes."""
    tri = V[F]
    nz = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    return bool((nz > 0).all() or (nz < 0).all())


def chain(segments: np.ndarray, faces: np.ndarray,
          tol: float = 1e-9) -> list[tuple[np.ndarray, np.ndarray, bool]]:
    """Segments (n, 2, 3) of a plane section chained into curves: ``(points (k, 3), face of each
    segment (k - 1,), closed)`` per curve, longest first."""
    if not len(segments):
        return []
    ends = segments.reshape(-1, 3)
    key = np.round(ends / tol).astype(np.int64)
    _, first, node = np.unique(key, axis=0, return_index=True, return_inverse=True)
    xyz = ends[first]  # each node's point
    node = node.reshape(-1, 2)
    adj: dict[int, list[int]] = {}
    for i, (a, b) in enumerate(node):
        adj.setdefault(int(a), []).append(i)
        adj.setdefault(int(b), []).append(i)
    used = np.zeros(len(node), dtype=bool)
    out = []
    order = sorted(adj, key=lambda v: len(adj[v]) != 1)  # open curves start at an end
    for start in order:
        if all(used[i] for i in adj[start]):
            continue
        pts, fs, v = [start], [], start
        while True:
            nxt = next((i for i in adj[v] if not used[i]), None)
            if nxt is None:
                break
            used[nxt] = True
            a, b = node[nxt]
            v = int(b if a == v else a)
            pts.append(v)
            fs.append(int(faces[nxt]))
        if len(pts) < 2:
            continue
        P = xyz[np.array(pts)]
        out.append((P, np.array(fs, dtype=np.int64), pts[0] == pts[-1] and len(pts) > 3))
    out.sort(key=lambda c: -_length(c[0]))
    return out


def link_order(passes: list[CarrierPoints]) -> list[CarrierPoints]:
    """The passes (in their order across the carrier) directed for the shortest link moves: an open
    pass runs backwards when its far end is nearer the previous pass's end (a serpentine; its tool
    axes kept, so the holder stays on its side and the pattern runs mirrored). Loops keep their
    start, the point least along the carrier direction: next to the previous loop's."""
    out = passes[:1]
    for p in passes[1:]:
        end, P = out[-1].points[-1], p.points
        closed = np.linalg.norm(P[0] - P[-1]) < 1.5 * RASTER_SPACING
        if not closed and np.linalg.norm(P[-1] - end) < np.linalg.norm(P[0] - end):
            N = None if p.normals is None else p.normals[::-1].copy()
            p = CarrierPoints(P[::-1].copy(), p.axes[::-1].copy(), N)
        out.append(p)
    return out


def order_sides(groups: list[list[CarrierPoints]]) -> list[CarrierPoints]:
    """The sides' passes one side after the other: the side facing up (part frame ``+z``) first, as
    the height-field raster; each next side entered at its pass nearer the end of the side before
    (its passes in their order across it, or reversed); all directed by :func:`link_order`."""
    groups = sorted(groups, key=lambda g: -float(np.mean([p.normals[:, 2].mean() for p in g
                                                           if p.normals is not None] or [0.0])))
    out = link_order(groups[0]) if groups else []
    for g in groups[1:]:
        end = out[-1].points[-1]
        out = link_order(out + (g if _gap(g[0], end) <= _gap(g[-1], end) else g[::-1]))
    return out


def _gap(p: CarrierPoints, end: np.ndarray) -> float:
    """How far the nearer end of pass ``p`` is from ``end`` [m]."""
    return float(min(np.linalg.norm(p.points[0] - end), np.linalg.norm(p.points[-1] - end)))


@dataclass(frozen=True)
class _Job:
    """What every pass of one raster is made with (lengths [m])."""

    d: np.ndarray  # the carrier direction, horizontal
    e: np.ndarray  # across the carrier: z x d
    step_over: float
    margin: float
    passes: int | None
    R: float  # the pattern's half amplitude
    crease: tuple[float, float]  # (angle [rad], arc [m])
    sigma: float  # the normals' smoothing along a pass [samples]


def _length(P: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=1).sum())


def _arc(P: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(P, axis=0), axis=1))])


class FreeformMesh(Mesh):
    """Any triangle mesh (see the module docstring)."""

    def __init__(self, spec: SurfaceSpec, vertices: np.ndarray, faces: np.ndarray):
        tm = trimesh()
        self.spec = spec
        V, F = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
        m = tm.Trimesh(V, F, process=False, validate=False)
        if not m.is_watertight:  # an open patch: turned to +z when it clearly faces -z (a tube keeps its winding)
            tri = V[F]
            fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            if fn.sum(axis=0)[2] < -0.25 * np.linalg.norm(fn, axis=1).sum():
                F = F[:, ::-1].copy()
        self.V, self.F = V, F
        self.mesh = tm.Trimesh(V, F, process=False, validate=False)
        self.queries = MeshQueries(V, F)
        self.vertex_normals = self.queries.vertex_normals
        self.face_normals = _unit(np.cross(V[F][:, 1] - V[F][:, 0], V[F][:, 2] - V[F][:, 0]))
        self.edges: EdgeReport | None = None  # the raster's edges, once it is made
        tri = V[F]
        self._tri_xy = tri[:, :, :2]
        self._tree = cKDTree(tri[:, :, :2].mean(axis=1))
        self._k = min(32, len(F))

    # ------------------------------------------------------------------ queries

    def raycast(self, xy: np.ndarray):
        """Vertical ray hits at ``xy`` (n, 2), the top-most where a ray meets the mesh more than
        once: points (n, 3), normals (n, 3), hit mask (n,)."""
        xy = np.atleast_2d(xy)
        _, cand = self._tree.query(xy, k=self._k)
        cand = np.atleast_2d(cand.reshape(len(xy), -1))
        T = self.V[self.F[cand]]  # (n, k, 3, 3)
        lam, inside = barycentric_xy(xy, T[..., :2])
        z = lam[..., 0] * T[..., 0, 2] + lam[..., 1] * T[..., 1, 2] + lam[..., 2] * T[..., 2, 2]
        z = np.where(inside, z, -np.inf)  # the top-most hit
        return self.hits(cand, lam, inside, np.argmax(z, axis=1))

    def project(self, points):
        """Closest points on the mesh and the smoothed normals there (n, 3) [m]."""
        C, _, face = self.queries.closest(np.asarray(points, dtype=float))
        return C, self.queries.normals_at(C, face)

    # ------------------------------------------------------------------ carrier

    def _sections(self, normal: np.ndarray, origin: np.ndarray):
        seg, faces = trimesh().intersections.mesh_plane(self.mesh, normal, origin, return_faces=True)
        return chain(np.asarray(seg, dtype=float), np.asarray(faces, dtype=np.int64))

    def raster(self, direction, step_over, margin, passes, half_amplitude, crease=(CREASE_ANGLE, CREASE_ARC)):
        """The plane-slicer raster (module docstring); ``crease``: ``(angle [rad], arc [m])``, the
        edges the sections are split at (:mod:`robotpolish.model.creases`). Sets :attr:`edges`."""
        d = np.asarray(direction, dtype=float)
        z = np.array([0.0, 0.0, 1.0])
        e = np.cross(z, d)
        if np.linalg.norm(e) < 1e-9:
            raise CellError("the carrier direction must not be vertical", key="carrier.direction")
        e = _unit(e)
        d = _unit(np.cross(e, z))  # the carrier direction made horizontal
        centre = 0.5 * (self.V.min(0) + self.V.max(0))
        spines = self._sections(d, centre)
        if not spines:
            raise CellError("the plane across the carrier through the mesh's centre does not cut it",
                            key="workpiece.surface.file")
        job = _Job(d, e, step_over, margin, passes, half_amplitude, crease,
                   max(NORMAL_SMOOTHING, half_amplitude / 2) / RASTER_SPACING)
        cut = [split(P, f, c, self.face_normals, *crease) for P, f, c in spines]
        sides = [p for pieces, _, _ in cut for p in pieces]
        self._lengths = [0.0, 0.0]  # on edges, in all, over the sections cut [m]
        if any(p.cut for p in sides):  # passes along the edges: each side by its stations
            stations = self._stations(centre @ d, job)
            groups = [self._side_passes(p, k, stations, job) for k, p in enumerate(sides)
                      if p.length / 2 - margin - half_amplitude >= 0]
            n_edges = sum(z for _, _, z in cut)
        else:  # the passes' sections split at the edges they cross
            groups = [self._plane_passes(spines[0][0], job, centre, 0)]
            groups += [self._plane_passes(p.points, job, None, k) for k, p in enumerate(sides[1:], 1)
                       if p.length / 2 - margin - half_amplitude >= 0]
            n_edges = 0
        groups = [g for g in groups if g]
        if not groups:
            _pass_offsets(-1.0, step_over, passes, "mesh")  # raises: too narrow
        self.edges = None if not self._lengths[0] else EdgeReport(
            crease[0], crease[1], self._lengths[0] / self._lengths[1], tuple(len(g) for g in groups), n_edges)
        return order_sides(groups)

    @staticmethod
    def _spine_middle(spine: np.ndarray, centre: np.ndarray, e: np.ndarray) -> float:
        s, h = _arc(spine), spine @ e
        if np.all(np.diff(h) > 0):
            return float(np.interp(centre @ e, h, s))
        return float(s[np.argmin(np.abs(h - centre @ e))])

    def _plane_passes(self, spine: np.ndarray, job: _Job, centre: np.ndarray | None, side: int) -> list[CarrierPoints]:
        """One side's passes: the sections by the planes normal to ``e`` placed along ``spine`` (the
        middle where it passes the mesh's ``centre``, or its own middle), each the piece (between
        edges) nearest its plane's point on the spine."""
        if spine[-1] @ job.e < spine[0] @ job.e:
            spine = spine[::-1]
        s_mid = _length(spine) / 2 if centre is None else self._spine_middle(spine, centre, job.e)
        s = _arc(spine)
        half = min(s_mid, s[-1] - s_mid) - job.margin - job.R
        out = []
        for o in _pass_offsets(half, job.step_over, job.passes, "mesh" if not side else f"mesh, side {side}"):
            q = np.array([np.interp(s_mid + o, s, spine[:, k]) for k in range(3)])
            pieces = [p for c in self._sections(job.e, q) for p in self._split(c, job)]
            if not pieces:
                continue
            p = min(pieces, key=lambda c: float(np.min(np.linalg.norm(c.points - q, axis=1))))
            made = self._pass(p.points, p.faces, p.closed, job.d, job.e, job.margin, job.sigma)
            if made is not None:
                out.append(made)
        return out

    def _split(self, curve, job: _Job) -> list:
        P, faces, closed = curve
        pieces, on_edges, _ = split(P, faces, closed, self.face_normals, *job.crease)
        self._lengths[0] += on_edges
        self._lengths[1] += _length(P)
        return pieces

    def _stations(self, c0: float, job: _Job) -> tuple[np.ndarray, list[list[Piece]]]:
        """The sections by the planes normal to ``d`` every RASTER_SPACING from ``d . x = c0``
        across the mesh: their offsets from ``c0`` [m] and pieces (split at the edges)."""
        h = self.V @ job.d
        k = np.arange(np.ceil((h.min() - c0) / RASTER_SPACING + 0.25),
                      np.floor((h.max() - c0) / RASTER_SPACING - 0.25) + 1)
        heights = k * RASTER_SPACING
        lines, to_3d, faces = trimesh().intersections.mesh_multiplane(self.mesh, c0 * job.d, job.d, heights)
        out = []
        for L, T, f in zip(lines, to_3d, faces):
            L = np.asarray(L, dtype=float).reshape(-1, 2)
            xyz = np.c_[L, np.zeros(len(L)), np.ones(len(L))] @ T.T
            curves = chain(xyz[:, :3].reshape(-1, 2, 3), np.asarray(f, dtype=np.int64))
            out.append([p for c in curves for p in self._split(c, job)])
        return heights, out

    def _side_passes(self, side: Piece, k: int, stations, job: _Job) -> list[CarrierPoints]:
        """One side's passes (``side``: its piece of the spine): at every station (a section normal
        to ``d``, 1 mm apart) the side's piece, followed from the spine's; a pass is the points at
        the same arc length from each piece's middle, so the passes lie ``step_over`` apart along
        every station, however the side twists."""
        heights, sections = stations
        if side.points[-1] @ job.e < side.points[0] @ job.e:
            side = Piece(side.points[::-1].copy(), side.faces[::-1].copy(), False, True)
        j0 = int(np.argmin(np.abs(heights)))
        track: dict[int, Piece] = {j0: side}
        for step in (1, -1):
            prev, j = side, j0 + step
            while 0 <= j < len(heights):
                pieces = sections[j]
                mid = prev.at(prev.length / 2)[0]
                near = [(float(np.linalg.norm(p.at(p.length / 2)[0] - mid)), i) for i, p in enumerate(pieces)]
                if not near or min(near)[0] > max(4 * RASTER_SPACING, 0.2 * prev.length):
                    break
                p = pieces[min(near)[1]]
                if (p.points[-1] - p.points[0]) @ (prev.points[-1] - prev.points[0]) < 0:
                    p = Piece(p.points[::-1].copy(), p.faces[::-1].copy(), False, True)
                track[j] = prev = p
                j += step
        half = side.length / 2 - job.margin - job.R
        js = sorted(track)
        L = np.array([track[j].length for j in js])
        # the pieces' middles smoothed along the side (their edges' borders jump as the stations
        # cross the mesh's rows), each station's middle the arc length of its point nearest them
        mids = ndimage().gaussian_filter1d(np.array([track[j].at(track[j].length / 2)[0] for j in js]), job.sigma,
                                 axis=0, mode="nearest")
        at = np.array([track[j].locate(m) for j, m in zip(js, mids)])
        out = []
        for o in _pass_offsets(half, job.step_over, job.passes, f"mesh, side {k}"):
            fits = np.abs(o) <= L / 2 - job.margin - job.R + 1e-9
            lo = hi = js.index(j0)  # the stations about the spine's where the pass fits
            while lo > 0 and fits[lo - 1]:
                lo -= 1
            while hi < len(js) - 1 and fits[hi + 1]:
                hi += 1
            if hi - lo < 1:
                continue
            P = np.array([track[js[i]].at(at[i] + o)[0] for i in range(lo, hi + 1)])
            P = ndimage().gaussian_filter1d(P, STATION_SMOOTHING, axis=0, mode="nearest")  # onto the mesh by _pass
            made = self._pass(P, None, False, job.d, job.e, job.margin, job.sigma)
            if made is not None:
                out.append(made)
        return out

    def _pass(self, P, faces, closed, d, e, margin, sigma) -> CarrierPoints | None:
        """One pass from a chained section: oriented, trimmed, resampled, with smoothed normals."""
        if closed:
            k = int(np.argmin(P[:-1] @ d))  # start where the loop is least along d
            P, faces = np.vstack([P[k:-1], P[:k + 1]]), np.concatenate([faces[k:], faces[:k]])
            x, y = P @ d, P @ np.cross(e, d)  # d x (e x d) = e: counter-clockwise about e is a positive area
            if np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) < 0:
                P, faces = P[::-1].copy(), faces[::-1].copy()
        elif (P[-1] - P[0]) @ d < 0:
            P, faces = P[::-1].copy(), None if faces is None else faces[::-1].copy()
        s = _arc(P)
        lo, hi = (0.0, s[-1]) if closed else (margin, s[-1] - margin)
        if hi - lo < 6 * RASTER_SPACING:
            return None
        si = np.linspace(lo, hi, max(6, int(np.ceil((hi - lo) / RASTER_SPACING)) + 1))
        j = np.clip(np.searchsorted(s, si, side="right") - 1, 0, len(P) - 2)
        w = ((si - s[j]) / np.maximum(s[j + 1] - s[j], 1e-15))[:, None]
        pts = (1 - w) * P[j] + w * P[j + 1]
        if faces is None:  # points between stations: onto the mesh
            pts, _, on = self.queries.closest(pts)
        else:
            on = faces[j]
        N = self.queries.normals_at(pts, on)
        N = _unit(ndimage().gaussian_filter1d(N, sigma, axis=0, mode="wrap" if closed else "nearest"))
        t = _unit(np.gradient(pts, axis=0))
        return CarrierPoints(pts, _unit(np.cross(N, t)), N)
