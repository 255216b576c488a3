"""Mesh files through trimesh: reading, units, repair and the queries the surfaces need.

:func:`read_mesh` reads STL, OBJ, PLY, OFF, GLB/glTF and 3MF by the file's extension with
trimesh (a scene's meshes are joined, each at its node's transform), and STEP/IGES through the
optional ``cad`` extra (:mod:`robotpolish.model.cad`: gmsh, tessellated to a chord tolerance).
The triangles are repaired as
trimesh does it: vertices closer than 1e-9 of the file's unit merged (float32 STL carries 7
digits), degenerate faces (zero area, or two equal corners) dropped, unreferenced vertices
removed, and the winding made consistent across each connected piece (a breadth-first walk over
the shared edges, so a patch whose triangles were written half one way and half the other gets one
side). A closed mesh is then turned outward (positive volume). Vertices are sorted lexicographically
so a file gives the same arrays whatever its vertex order.

Queries: :class:`MeshQueries` gives the closest point on the mesh and the smoothed normal there
(proximity, by trimesh's exact point-triangle distance on the faces a k-d tree of face centres
names); vertical rays of a height field are :meth:`robotpolish.model.surfaces.Mesh.raycast`.
trimesh's own ray and proximity engines need rtree or embree, which this package does not depend
on.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order
from scipy.spatial import cKDTree

from robotpolish.cell.parse import MESH_SUFFIXES
from robotpolish.errors import CellError
from robotpolish.model.cad import CAD_CHORD_MM, read_cad
from robotpolish.runtime.heavy import trimesh

#: the most triangles a workpiece or obstacle mesh may have
MAX_TRIANGLES = 2_000_000
#: CAD extensions read through the optional ``cad`` extra; the others of the cell's list, trimesh's
CAD_SUFFIXES = (".step", ".stp", ".iges", ".igs")
TRIMESH_SUFFIXES = tuple(s for s in MESH_SUFFIXES if s not in CAD_SUFFIXES)
#: chord tolerance of a CAD file's tessellation [m] (:mod:`robotpolish.model.cad`)
CAD_CHORD = CAD_CHORD_MM * 1e-3
#: merge tolerance: coordinates are rounded to this many decimals of the file's unit
MERGE_DECIMALS = 9


def read_mesh(path: Path, scale: float = 1.0, chord: float = CAD_CHORD) -> tuple[np.ndarray, np.ndarray]:
    """Read and repair a mesh file: ``(vertices (n, 3) * scale, faces (m, 3) int64)``, read-only
    arrays (the last files read are kept: the stages ask for the part several times).

    Args:
        path: the file; its extension picks the reader (:data:`MESH_SUFFIXES`).
        scale: metres per unit of the file's coordinates (the cell's length unit by default);
            a STEP/IGES file states its own unit, and ``scale`` is not used.
        chord: a STEP/IGES file's chord tolerance [m]: its triangles lie this close to its faces.

    Raises:
        CellError: the file cannot be read, has no triangles, more than :data:`MAX_TRIANGLES`,
            or coordinates that are not finite numbers.
    """
    return _read_cached(Path(path), scale, chord)[:2]


def mesh_groups(path: Path, scale: float = 1.0, chord: float = CAD_CHORD) -> dict[str, np.ndarray]:
    """The file's named groups: ``{name: indices of its faces in read_mesh's faces}``, for an OBJ's
    ``o`` and ``g`` names and a GLB/glTF scene's node and mesh names; empty for other formats."""
    return _read_cached(Path(path), scale, chord)[2]


def _read_cached(path: Path, scale: float, chord: float) -> tuple[np.ndarray, np.ndarray, dict]:
    try:
        st = path.stat()
    except OSError as exc:
        raise CellError(f"cannot read mesh: {exc}", path) from None
    cad = path.suffix.lower() in CAD_SUFFIXES
    key = (str(path.resolve()), st.st_mtime_ns, st.st_size, float(scale), float(chord) if cad else None)
    if key not in _CACHE:
        V, F, groups = _read(path, chord)
        V = V * (1e-3 if cad else scale)  # gmsh gives a CAD file's coordinates in mm
        V.flags.writeable = F.flags.writeable = False
        _CACHE[key] = (V, F, groups)
        while len(_CACHE) > 4:
            _CACHE.pop(next(iter(_CACHE)))
    return _CACHE[key]


_CACHE: dict = {}


def _read(path: Path, chord: float) -> tuple[np.ndarray, np.ndarray, dict]:
    suffix = path.suffix.lower()
    labels: np.ndarray | None = None
    names: dict[str, list[int]] = {}
    if suffix in CAD_SUFFIXES:
        V, F = read_cad(path, chord * 1e3, MAX_TRIANGLES)
    elif suffix in TRIMESH_SUFFIXES:
        V, F, labels, names = _read_trimesh(path)
    else:
        raise CellError(f"unknown mesh format {suffix!r}; expected one of "
                        f"{', '.join(s.lstrip('.') for s in MESH_SUFFIXES)}", path)
    if len(F) == 0:
        raise CellError("the mesh has no triangles", path)
    if len(F) > MAX_TRIANGLES:
        raise CellError(f"the mesh has {len(F):,} triangles; at most {MAX_TRIANGLES:,} (decimate it)", path)
    if not np.all(np.isfinite(V)):
        raise CellError("the mesh has vertices that are not finite numbers (NaN or inf)", path)
    V, F, kept = _repair(V, F)
    if len(F) == 0:
        raise CellError("the mesh has no triangles of non-zero area", path)
    groups: dict[str, np.ndarray] = {}
    if labels is not None and len(names) > 1:  # a file of one piece has no groups to pick
        labels = labels[kept]
        for name, pieces in names.items():
            groups[name] = np.flatnonzero(np.isin(labels, pieces))
    return V, F, groups


def _read_trimesh(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, list[int]]]:
    """The file's triangles, each one's piece (n,) and the pieces of each name of the file."""
    tm = trimesh()
    try:
        loaded = tm.load(str(path), force="scene", process=False, split_objects=True, split_groups=True)
    except ModuleNotFoundError as exc:
        raise CellError(f"reading {path.suffix} files needs the Python package {exc.name!r} "
                        f"(pip install {exc.name})", path) from None
    except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError) as exc:
        raise CellError(f"cannot read mesh: {exc}", path) from None
    Vs: list[np.ndarray] = []
    Fs: list[np.ndarray] = []
    names: dict[str, list[int]] = {}
    n = 0
    for node in loaded.graph.nodes_geometry:  # each mesh at its node's transform, as force="mesh" joins them
        T, gname = loaded.graph[node]
        g = loaded.geometry[gname]
        if not isinstance(g, tm.Trimesh) or not len(g.faces):
            continue
        for name in {str(node), str(gname)}:
            names.setdefault(name, []).append(len(Fs))
        Vs.append(tm.transformations.transform_points(np.asarray(g.vertices, dtype=float), T))
        Fs.append(np.asarray(g.faces, dtype=np.int64).reshape(-1, 3) + n)
        n += len(g.vertices)
    if not Fs:  # an empty scene
        raise CellError("the mesh has no triangles", path)
    labels = np.repeat(np.arange(len(Fs)), [len(f) for f in Fs])
    return np.concatenate(Vs), np.concatenate(Fs), labels, names


def repair(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merged, sorted vertices and the faces with non-zero area, wound consistently (see the
    module docstring); a closed mesh outward. ``V`` in any unit, rounded to :data:`MERGE_DECIMALS`."""
    return _repair(V, F)[:2]


def _repair(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`repair`, and the indices of the faces kept, in their order."""
    tm = trimesh()
    V = np.round(np.asarray(V, dtype=float), MERGE_DECIMALS)
    V, inv = _unique_rows(V)  # merge equal vertices, sorted
    F = inv.reshape(-1)[np.asarray(F, dtype=np.int64).reshape(-1)].reshape(-1, 3)
    m = tm.Trimesh(V, F, process=False, validate=False)
    keep = m.nondegenerate_faces(height=0.0) & (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    F = F[keep]
    used = np.unique(F)
    if len(used) < len(V):
        index = np.full(len(V), -1, dtype=np.int64)
        index[used] = np.arange(len(used))
        V, F = V[used], index[F]
    F = fix_winding(F)
    m = tm.Trimesh(V, F, process=False, validate=False)
    if len(F) and m.is_watertight and m.volume < 0:
        F = F[:, ::-1].copy()
    return V, F, np.flatnonzero(keep)


def _unique_rows(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(V, axis=0, return_inverse=True)`` by a lexicographic sort (~10x faster on
    millions of rows)."""
    order = np.lexsort(V.T[::-1])
    Vs = V[order]
    new = np.ones(len(Vs), dtype=bool)
    new[1:] = np.any(Vs[1:] != Vs[:-1], axis=1)
    inv = np.empty(len(V), dtype=np.int64)
    inv[order] = np.cumsum(new) - 1
    return Vs[new], inv


def fix_winding(F: np.ndarray) -> np.ndarray:
    """Faces ``F`` (m, 3) with each connected piece wound one way, that of most of its faces: a
    breadth-first walk over faces sharing an edge flips a face whose shared edge runs the same way
    as its parent's (as trimesh.repair.fix_winding, without networkx). Faces already consistent
    come back as given."""
    m = len(F)
    if m < 2:
        return F
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])  # directed edges, face i at i, m+i, 2m+i
    face = np.tile(np.arange(m), 3)
    key = np.sort(e, axis=1)
    order = np.lexsort((key[:, 1], key[:, 0]))
    ks = key[order]
    same = np.all(ks[1:] == ks[:-1], axis=1)
    a, b = order[:-1][same], order[1:][same]  # pairs of half-edges on one edge (manifold pairs)
    if not len(a):
        return F
    agree = np.all(e[a] == e[b], axis=1)  # same direction: inconsistent
    if not agree.any():
        return F
    fa, fb = face[a], face[b]
    g = coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(m, m)).tocsr()
    g = g + g.T
    flip_edge = {}
    for i, j, s in zip(fa, fb, agree):
        flip_edge[(int(i), int(j))] = flip_edge[(int(j), int(i))] = bool(s)
    flipped = np.zeros(m, dtype=bool)
    seen = np.zeros(m, dtype=bool)
    for start in range(m):
        if seen[start]:
            continue
        nodes, pred = breadth_first_order(g, start, directed=False, return_predecessors=True)
        seen[nodes] = True
        for v in nodes[1:]:
            p = int(pred[v])
            flipped[v] = flipped[p] ^ flip_edge[(p, int(v))]
        if 2 * flipped[nodes].sum() > len(nodes):  # follow the piece's majority, not its first face
            flipped[nodes] = ~flipped[nodes]
    out = F.copy()
    out[flipped] = out[flipped][:, ::-1]
    return out


def decimate(V: np.ndarray, F: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """At most ``max_faces`` triangles of the mesh ``(V, F)`` by vertex clustering: the vertices
    in each cube of a grid merged into their mean, the faces left with three corners kept (once).
    The cube's edge starts at ``sqrt(2 A / max_faces)`` (``A`` the area: a surface of that many
    right triangles) and grows by 20 % until the count fits. For drawing a large mesh, not for
    checks: a cluster's point is within a cube's diagonal of its vertices."""
    if len(F) <= max_faces:
        return V, F
    tri = V[F]
    area = 0.5 * float(np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())
    cell = max(np.sqrt(2 * area / max_faces), 1e-12)
    while True:
        _, inv = _unique_rows(np.floor((V - V.min(axis=0)) / cell))
        n = int(inv.max()) + 1
        W: np.ndarray = np.stack([np.bincount(inv, V[:, c], minlength=n) for c in range(3)], axis=1)
        W = W / np.bincount(inv, minlength=n)[:, None]
        G = inv[F]
        G = G[(G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])]
        _, first = np.unique(np.sort(G, axis=1), axis=0, return_index=True)
        G = G[np.sort(first)]
        if len(G) <= max_faces:
            return W, G
        cell *= 1.2


def face_areas_normals(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m,) areas and (m, 3) unit normals of the faces ``F`` (m, 3) of the vertices ``V`` (n, 3), by
    their winding (0 for a degenerate face)."""
    tri = np.asarray(V, float)[np.asarray(F, np.int64)]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n = np.linalg.norm(fn, axis=1, keepdims=True)
    return 0.5 * n[:, 0], fn / np.maximum(n, 1e-300)


def face_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(m, 3) unit normals of the faces ``F`` (m, 3) of the vertices ``V`` (n, 3), by their winding
    (0 for a degenerate face)."""
    return face_areas_normals(V, F)[1]


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n, 3) unit vertex normals: the area-weighted mean of the faces' normals about each vertex."""
    tri = V[F]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    idx = F.ravel()
    vn = np.stack([np.bincount(idx, np.repeat(fn[:, c], 3), minlength=len(V)) for c in range(3)], axis=1)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-300)


class MeshQueries:
    """Closest points and ray hits on a triangle mesh ``(V (n, 3), F (m, 3))``, any unit."""

    def __init__(self, V: np.ndarray, F: np.ndarray, k: int = 24):
        self.V, self.F = np.asarray(V, dtype=float), np.asarray(F, dtype=np.int64)
        self.tri = self.V[self.F]
        self.centres = self.tri.mean(axis=1)
        # the largest distance from a face's centre to its corners
        self.radius = float(np.linalg.norm(self.tri - self.centres[:, None], axis=2).max())
        self.tree = cKDTree(self.centres)
        self.k = min(k, len(self.F))
        self.face_normals = face_normals(self.V, self.F)
        self.vertex_normals = vertex_normals(self.V, self.F)

    def closest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Closest points on the mesh (n, 3), their distances (n,) and face indices (n,).

        Exact: the candidates are every face whose centre is within (distance to the nearest
        centre + the largest centre-to-corner distance) of the point, in rounds of ``k``.
        """
        closest_point = trimesh().triangles.closest_point
        P = np.atleast_2d(np.asarray(points, dtype=float))
        d0, _ = self.tree.query(P)
        best = np.full(len(P), np.inf)
        out = np.zeros_like(P)
        face = np.zeros(len(P), dtype=np.int64)
        cands = self.tree.query_ball_point(P, d0 + self.radius)
        for i, c in enumerate(cands):
            c = np.asarray(c, dtype=np.int64)
            q = closest_point(self.tri[c], np.repeat(P[i][None], len(c), axis=0))
            d = np.linalg.norm(q - P[i], axis=1)
            j = int(np.argmin(d))
            best[i], out[i], face[i] = d[j], q[j], c[j]
        return out, best, face

    def normals_at(self, points: np.ndarray, faces: np.ndarray) -> np.ndarray:
        """(n, 3) unit normals at points on faces ``faces``: the vertex normals interpolated by the
        points' barycentric coordinates (smooth across edges)."""
        lam = trimesh().triangles.points_to_barycentric(self.tri[faces], np.atleast_2d(points))
        n = np.einsum("nk,nkd->nd", lam, self.vertex_normals[self.F[faces]])
        return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
