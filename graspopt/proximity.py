"""Closest points on a mesh's surface, for the few points at a time that aiming and the fingertips'
penetration (:func:`graspopt.collision.tip_penetration`) ask about.

trimesh's ``mesh.nearest.on_surface`` pays about 1.5 ms a call for an r-tree query and its Python
set-up, whatever the number of points (and its candidate search can miss the closest triangle by a
few micrometres); the sensing fingers' aiming asks about one to thirty points at a time, hundreds
of times a plan. Here each point is first bounded against every triangle at once, through the sphere
about the triangle's centroid ``g`` holding its corners (radius ``r``): the closest distance ``d``
to the triangle satisfies ``|p - g| - r <= d <= |p - g|``, so only the triangles whose lower bound
is within the smallest upper bound can hold the closest point. On those, with corners ``a, b, c``
and edges ``e_1 = b - a``, ``e_2 = c - a``, the closest point is ``a + s e_1 + t e_2`` with ``(s, t)``
from the Voronoi region of the triangle that the point falls in (Ericson, *Real-Time Collision
Detection*, 5.1.5). Meshes beyond ``_LARGE_FACES`` faces go to trimesh.
"""

from __future__ import annotations

import weakref

import numpy as np

# Meshes with more faces go to trimesh's r-tree (a plan's meshes have a few hundred to 50,000).
_LARGE_FACES = 100_000
# Entries of a block of the (points, faces) bounds: a few megabytes of temporaries.
_BLOCK_ENTRIES = 1 << 18


class _Triangles:
    """A mesh's triangles for closest-point queries: per face ``(m, 12)`` its corner ``a``, edges
    ``e_1, e_2`` and their products ``e_1 . e_1, e_1 . e_2, e_2 . e_2`` (one gather per query), and the
    centroids and radii ``(m,)`` of their bounding spheres."""

    def __init__(self, mesh):
        triangles = np.asarray(mesh.triangles, dtype=float)
        a = triangles[:, 0]
        e1 = triangles[:, 1] - a
        e2 = triangles[:, 2] - a
        self.centroid = triangles.mean(axis=1)
        self.radius = np.linalg.norm(triangles - self.centroid[:, None], axis=2).max(axis=1)
        self.cc = np.einsum("ij,ij->i", self.centroid, self.centroid)
        e11, e12, e22 = (np.einsum("ij,ij->i", u, v) for u, v in ((e1, e1), (e1, e2), (e2, e2)))
        self.table = np.column_stack([a, e1, e2, e11, e12, e22])
        area2 = np.linalg.norm(np.cross(e1, e2), axis=1)  # twice the area
        self.flat = area2 <= 1e-12 * np.maximum(e11, 1e-300)
        self.any_flat = bool(self.flat.any())

    def candidates(self, points):
        """Pairs ``(point, face)`` of indices ``(k,)`` each: the faces that may hold each point's
        closest point."""
        pp = np.einsum("ij,ij->i", points, points)[:, None]
        to_centroid = np.sqrt(np.maximum(pp - 2.0 * points @ self.centroid.T + self.cc, 0.0))
        upper = to_centroid.min(axis=1, keepdims=True)
        # 1e-9 m: the rounding of the expanded squares, which cancel near a centroid.
        return np.nonzero(to_centroid - self.radius <= upper + 1e-9)

    def closest_on(self, points, faces):
        """The closest point of each face ``(k,)`` to each point ``(k, 3)`` (pairs), ``(k, 3)``."""
        rows = self.table[faces]
        a, e1, e2 = rows[:, 0:3], rows[:, 3:6], rows[:, 6:9]
        ap = points - a
        d1, d2 = np.einsum("ij,ij->i", e1, ap), np.einsum("ij,ij->i", e2, ap)
        d3, d4 = d1 - rows[:, 9], d2 - rows[:, 10]  # e1 . (p - b), e2 . (p - b)
        d5, d6 = d1 - rows[:, 10], d2 - rows[:, 11]  # e1 . (p - c), e2 . (p - c)
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        bc1, bc2 = d4 - d3, d5 - d6
        with np.errstate(divide="ignore", invalid="ignore"):
            on_ab = d1 / (d1 - d3)
            on_ac = d2 / (d2 - d6)
            on_bc = bc1 / (bc1 + bc2)
            total = va + vb + vc
            s, t = vb / total, vc / total  # inside the face
        # Ericson's regions in his order (the first that holds wins), with their (s, t): corners a,
        # b, edge ab, corner c, edge ac, edge bc; else the face itself. Applied last region first,
        # in place (np.select's values at a fraction of its cost on the few candidates a query has).
        regions = [
            ((d1 <= 0) & (d2 <= 0), 0.0, 0.0),
            ((d3 >= 0) & (d4 <= d3), 1.0, 0.0),
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), on_ab, 0.0),
            ((d6 >= 0) & (d5 <= d6), 0.0, 1.0),
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), 0.0, on_ac),
            ((va <= 0) & (bc1 >= 0) & (bc2 >= 0), 1.0 - on_bc, on_bc),
        ]
        for region, s_in, t_in in reversed(regions):
            np.copyto(s, s_in, where=region)
            np.copyto(t, t_in, where=region)
        closest = a + s[:, None] * e1 + t[:, None] * e2
        # A triangle without area (a segment or a point) breaks the regions' tests: the closest
        # point of its three edges instead.
        if not self.any_flat:
            return closest
        flat = self.flat[faces]
        if flat.any():
            closest[flat] = _closest_on_edges(points[flat], a[flat], a[flat] + e1[flat], a[flat] + e2[flat])
        return closest


def _closest_on_edges(points, a, b, c):
    """The closest point ``(k, 3)`` of the segments ab, bc and ca to each point (pairs, ``(k, 3)`` each)."""
    best, best_gap = None, None
    for start, end in ((a, b), (b, c), (c, a)):
        edge = end - start
        length2 = np.einsum("ij,ij->i", edge, edge)
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.clip(np.einsum("ij,ij->i", points - start, edge) / length2, 0.0, 1.0)
        u = np.where(length2 > 0, u, 0.0)
        on = start + u[:, None] * edge
        gap = np.linalg.norm(points - on, axis=1)
        if best is None:
            best, best_gap = on, gap
        else:
            nearer = gap < best_gap
            best[nearer], best_gap[nearer] = on[nearer], gap[nearer]
    return best


_TRIANGLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def closest_points(mesh, points):
    """The closest point of ``mesh``'s surface to each of ``points``, as ``mesh.nearest.on_surface``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    points : (n, 3) float

    Returns
    -------
    closest : (n, 3) float
    distance : (n,) float
    face : (n,) int
        The triangle each closest point lies on (one of them, where it lies on an edge).
    """
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    n_faces = len(mesh.faces)
    if n_faces > _LARGE_FACES:
        closest, distance, face = mesh.nearest.on_surface(points)
        return np.asarray(closest), np.asarray(distance), np.asarray(face)
    key = hash(mesh)
    cached = _TRIANGLES.get(mesh)
    if cached is None or cached[0] != key:
        cached = _TRIANGLES[mesh] = (key, _Triangles(mesh))
    triangles = cached[1]
    closest, distance = np.empty((len(points), 3)), np.full(len(points), np.inf)
    face = np.zeros(len(points), dtype=int)
    block = max(1, _BLOCK_ENTRIES // max(n_faces, 1))
    for start in range(0, len(points), block):
        chunk = points[start : start + block]
        rows, faces = triangles.candidates(chunk)
        paired = chunk[rows]
        on = triangles.closest_on(paired, faces)
        offset = paired - on
        gap = np.sqrt((offset * offset).sum(axis=1))  # np.linalg.norm's sums, without its checks
        # Each point's nearest candidate: sorted by point, then by distance, the first of each point.
        order = np.lexsort((gap, rows))
        sorted_rows = rows[order]
        first = order[np.concatenate(([True], sorted_rows[1:] != sorted_rows[:-1]))]
        at = start + rows[first]
        closest[at], distance[at], face[at] = on[first], gap[first], faces[first]
    return closest, distance, face
