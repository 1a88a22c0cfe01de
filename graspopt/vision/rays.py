"""Ray casting on meshes: the one ray scene (embree through trimesh) of each mesh and its rigid copies.

Every sensor query of the package (the laser's beam and light planes, the camera's lines of sight,
the hand's links as occluders) casts rays here. A mesh's :class:`RayCaster` is built once per mesh
(version) by :func:`ray_caster`; a rigid copy made by :func:`placed_copy` asks its original's scene,
the rays moved into the original's frame.
"""

from __future__ import annotations

import functools
import math
import warnings
import weakref

import numpy as np

from ..errors import GraspError
from ..objects import check_mesh
from .camera import as_pose


class RayCaster:
    """First-hit ray queries on one mesh (trimesh; embreex when installed).

    Holds the mesh arrays once, so that repeated queries skip trimesh's cache checks. Directions
    must be unit vectors.
    Warns (``RuntimeWarning``) when only trimesh's pure-Python backend is available.
    """

    def __init__(self, mesh, _rigid_copy_of=None, _from_arrays: bool = False, _capsules=None):
        vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)
        embree = type(mesh.ray).__module__.endswith("ray_pyembree")
        if _capsules is not None and _from_arrays and embree:
            # Many postures' rays all pass clear of the capsules: the scene, the normals and the
            # corners are made (from copies of the arrays, which later edits of the mesh do not
            # reach) at the first ray that does not.
            self._capsules = _Capsules(*_capsules)
            self._arrays = vertices.copy(), faces.copy()
            self._first = None
            return
        if _rigid_copy_of is not None:
            # A rigid copy (:func:`placed_copy`) asks its original's scene, the rays moved into the
            # original's frame: x_original = R^T (x - t), which is (x - t) @ R row by row.
            original, pose = _rigid_copy_of
            R, t, first = pose[:3, :3], pose[:3, 3], original._first
            self._first = lambda origins, directions: first((origins - t) @ R, directions @ R)
        elif embree:
            # trimesh's embree intersector re-validates its cached scene (a hash of the mesh) on
            # every query; embreex's own scene, built as trimesh builds it, skips that. It keeps no
            # reference to the mesh, so the cache of casters by mesh lets both go together.
            scale = _bounds_diagonal(vertices, faces) if _from_arrays else float(mesh.scale)
            self._first = _EmbreeScene(vertices, faces, scale).first_triangles
        else:
            self._first = mesh.ray.intersects_first
            warnings.warn(
                "ray queries use trimesh's pure-Python backend, about 100x slower: pip install embreex",
                RuntimeWarning,
                stacklevel=3,
            )
        # A rigid copy's and a mesh made from arrays have no normals but their faces' (trimesh
        # computes them from the vertices on first use): computed here without trimesh's caches. A
        # mesh from elsewhere may carry its file's normals: trimesh's.
        if _rigid_copy_of is not None or _from_arrays:
            self.face_normals = _face_normals(vertices, faces)
        else:
            self.face_normals = np.asarray(mesh.face_normals)
        # Each face's first corner: a point of its plane, for the float64 hit distance.
        self.face_corners = vertices[faces[:, 0]]

    @functools.cached_property
    def face_normals(self) -> np.ndarray:
        """Unit normals ``(m, 3)`` of the faces (of a caster with capsules: computed at first use)."""
        return _face_normals(*self._arrays)

    @functools.cached_property
    def face_corners(self) -> np.ndarray:
        """Each face's first corner ``(m, 3)`` (of a caster with capsules: taken at first use)."""
        vertices, faces = self._arrays
        return vertices[faces[:, 0]]

    def first_hits(self, origins, directions, faces: bool = False, within=None):
        """First intersection of each ray with the mesh.

        Parameters
        ----------
        origins, directions : (n, 3) float
            Ray origins and unit directions.
        faces : bool
            Also return the index of the triangle hit (-1 where the ray misses).
        within : (n,) float or float, optional
            See :meth:`first_distances`.

        Returns
        -------
        points : (n, 3) float
            First hit of each ray (NaN rows where it misses).
        distance : (n,) float
            Distance from the origin to the hit (``inf`` where it misses).
        """
        tri, distance = self.first_distances(origins, directions, within)
        points = origins + np.where(tri >= 0, distance, np.nan)[:, None] * directions
        if faces:
            return points, distance, tri
        return points, distance

    def first_distances(self, origins, directions, within=None):
        """Index of the first triangle each ray hits ``(n,) int`` (-1 where it misses) and the distance
        to the hit ``(n,) float`` (``inf`` where it misses).

        ``within`` ``(n,) float`` (or one float), optional: only hits nearer than this matter to the
        caller (a nearer hit on another body is known). A caster with capsules (the hand's links,
        :func:`ray_caster`'s ``capsules``) that has not built its scene yet reports rays that pass
        clear of them up to there as misses without building it; any other caster ignores it.
        """
        if self._first is None and not self._capsules.any_near(origins, directions, within):
            return np.full(len(origins), -1, dtype=np.int32), np.full(len(origins), np.inf)
        # Once built, the scene casts every ray: cheaper than telling the clear ones first.
        return self._cast(origins, directions)

    def _cast(self, origins, directions):
        """:meth:`first_distances` of every ray."""
        if self._first is None:  # a caster with capsules, at its first ray near them
            vertices, faces = self._arrays
            self._first = _EmbreeScene(vertices, faces, _bounds_diagonal(vertices, faces)).first_triangles
        tri = np.asarray(self._first(origins, directions))
        if len(tri) == 1:  # one ray (a beam, a line of sight), the most common query
            return tri, np.array([self._plane_distance(int(tri[0]), origins[0], directions[0])])
        hit = tri >= 0
        if hit.all():  # often so (the object's own lines of sight): no selection
            return tri, self._plane_distances(tri, origins, np.ascontiguousarray(directions))
        hit = np.flatnonzero(hit)
        distance = np.full(len(tri), np.inf)
        if len(hit):
            face = tri[hit]
            distance[hit] = self._plane_distances(face, origins[hit], directions[hit])
        return tri, distance

    def _plane_distance(self, face: int, origin, direction) -> float:
        """:meth:`_plane_distances` of one ray, in Python floats (``inf`` when ``face`` is -1)."""
        if face < 0:
            return math.inf
        (n0, n1, n2), (c0, c1, c2) = self.face_normals[face].tolist(), self.face_corners[face].tolist()
        (o0, o1, o2), (d0, d1, d2) = np.asarray(origin).tolist(), np.asarray(direction).tolist()
        # Summed in np.einsum's order for three terms (the first and the last, then the middle): the
        # same bits as the vectorised distances.
        along = n0 * d0 + n2 * d2 + n1 * d1
        if along == 0.0:  # a ray in the face's plane: numpy's inf or NaN (and its warning)
            rays = np.array([origin], dtype=float), np.array([direction], dtype=float)
            return float(self._plane_distances(np.array([face]), *rays)[0])
        return (n0 * (c0 - o0) + n2 * (c2 - o2) + n1 * (c1 - o1)) / along

    def _plane_distances(self, face, origins, directions):
        """Distances ``(k,)`` along the rays to the planes of the faces ``(k,)`` they hit: the hit in
        float64 (embree works in float32)."""
        normals = self.face_normals[face]
        return np.einsum("ij,ij->i", normals, self.face_corners[face] - origins) / np.einsum(
            "ij,ij->i", normals, directions
        )


class _Capsules:
    """Capsules that hold a mesh's triangles (the hand's links), to tell the rays that pass clear of it.

    The radii are widened by a thousandth of the capsules' size: far more than the float32 rounding
    of the embree scene (about 1e-7 of it), so a ray clear of them misses the scene, and one that is
    clear up to ``within`` can only hit it further on (its hit distance, taken on the hit face's
    float64 plane, could come short of ``within`` only for a face met at under about 1e-4 rad).
    """

    def __init__(self, ends, radii):
        ends = np.asarray(ends, dtype=np.float64).reshape(-1, 2, 3)
        radii = np.asarray(radii, dtype=np.float64)
        self.start = ends[:, 0]  # (g, 3)
        self.axis = ends[:, 1] - self.start  # (g, 3)
        self.axis_sq = (self.axis * self.axis) @ _ONES
        low, high = np.minimum(self.start, ends[:, 1]), np.maximum(self.start, ends[:, 1])
        extent = high.max(axis=0) - low.min(axis=0)
        widest = float(radii.max())
        reach = radii + 1e-3 * (math.sqrt(extent @ extent) + 2.0 * widest)
        self.reach_sq = reach * reach
        # Each capsule's bounding box (g, 3), and a ball that holds them all.
        self.lower, self.upper = low - reach[:, None], high + reach[:, None]
        self.centre = 0.5 * (high.max(axis=0) + low.min(axis=0))
        self.radius = 0.5 * math.sqrt(extent @ extent) + float(reach.max())
        # The same in Python floats, for one ray (a beam, a line of sight: most queries).
        self._rows = list(
            zip(
                self.lower.tolist(),
                self.upper.tolist(),
                self.start.tolist(),
                self.axis.tolist(),
                self.axis_sq.tolist(),
                self.reach_sq.tolist(),
                strict=True,
            )
        )

    def any_near(self, origins, directions, within=None) -> bool:
        """Whether any ray comes near a capsule (:meth:`near`)."""
        if len(origins) == 1:
            return self._near_one(origins[0], directions[0], None if within is None else np.ravel(within)[0])
        return bool(self.near(origins, directions, within).any())

    def _near_one(self, origin, direction, within) -> bool:
        """:meth:`near` of one ray, in Python floats."""
        (o0, o1, o2), (d0, d1, d2) = origin.tolist(), direction.tolist()
        c0, c1, c2 = self.centre.tolist()
        length = math.sqrt((o0 - c0) ** 2 + (o1 - c1) ** 2 + (o2 - c2) ** 2) + self.radius
        if within is not None:
            length = min(length, float(within))
        e0, e1, e2 = o0 + length * d0, o1 + length * d1, o2 + length * d2
        low0, low1, low2 = min(o0, e0), min(o1, e1), min(o2, e2)
        high0, high1, high2 = max(o0, e0), max(o1, e1), max(o2, e2)
        for (l0, l1, l2), (u0, u1, u2), (a0, a1, a2), (v0, v1, v2), vv, reach_sq in self._rows:
            if l0 > high0 or l1 > high1 or l2 > high2 or u0 < low0 or u1 < low1 or u2 < low2:
                continue  # the capsule's box and the segment's are apart
            w0, w1, w2 = o0 - a0, o1 - a1, o2 - a2
            d_v = d0 * v0 + d1 * v1 + d2 * v2
            d_w = d0 * w0 + d1 * w1 + d2 * w2
            v_w = v0 * w0 + v1 * w1 + v2 * w2
            denominator = vv - d_v * d_v
            s = min(max((v_w - d_w * d_v) / denominator, 0.0), 1.0) if denominator > 1e-12 * vv else 0.0
            t = min(max(s * d_v - d_w, 0.0), length)
            s = min(max((v_w + t * d_v) / vv, 0.0), 1.0) if vv > 0.0 else 0.0
            g0, g1, g2 = w0 + t * d0 - s * v0, w1 + t * d1 - s * v1, w2 + t * d2 - s * v2
            if g0 * g0 + g1 * g1 + g2 * g2 < reach_sq:
                return True
        return False

    def near(self, origins, directions, within=None) -> np.ndarray:
        """Whether each ray ``o + t d`` with ``0 <= t <= within`` (``inf`` by default) comes within
        the widened radius of a capsule's axis: ``(n,) bool``.

        Each ray is cut where it leaves the capsules' ball (``t = |o - centre| + radius``), and only
        the capsules whose boxes meet the box of all the segments are tried: the closest points of
        a segment and an axis ``a + s v`` (``0 <= s <= 1``), ``s`` from the lines' closest points
        clamped, then ``t`` from ``s`` and ``s`` from ``t``, each clamped (Ericson, *Real-Time
        Collision Detection*, 5.1.9; parallel lines start from ``s = 0``; a sphere's axis is a
        point). The dot products are matrix products over (ray, capsule) pairs ``(n, k)``.
        """
        offset = origins - self.centre
        length = np.sqrt((offset * offset) @ _ONES) + self.radius
        if within is not None:
            length = np.minimum(length, within)
        tips = origins + length[:, None] * directions
        low = np.minimum(origins, tips).min(axis=0)
        high = np.maximum(origins, tips).max(axis=0)
        tried = np.flatnonzero(((self.lower <= high) & (self.upper >= low)).all(axis=1))
        if not len(tried):
            return np.zeros(len(origins), dtype=bool)
        a, v, vv = self.start[tried], self.axis[tried], self.axis_sq[tried]
        # w = o - a: d.w, v.w and |w|^2 expanded (the gap is compared with radii 1e4 times the
        # rounding of the expansion).
        d_v = directions @ v.T
        d_w = ((origins * directions) @ _ONES)[:, None] - directions @ a.T
        o_a = origins @ a.T
        v_w = origins @ v.T - (a * v) @ _ONES
        w_w = ((origins * origins) @ _ONES)[:, None] - 2.0 * o_a + (a * a) @ _ONES
        denominator = vv - d_v * d_v  # |v|^2 sin^2 of the angle between the ray and the axis
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(denominator > 1e-12 * vv, (v_w - d_w * d_v) / denominator, 0.0)
            s = np.minimum(np.maximum(s, 0.0), 1.0)
            t = np.minimum(np.maximum(s * d_v - d_w, 0.0), length[:, None])
            s = np.minimum(np.maximum(np.where(vv > 0.0, (v_w + t * d_v) / vv, 0.0), 0.0), 1.0)
        # |w + t d - s v|^2
        gap_sq = w_w + t * (t + 2.0 * d_w) + s * (s * vv - 2.0 * v_w - 2.0 * t * d_v)
        return (gap_sq < self.reach_sq[tried]).any(axis=1)


_ONES = np.ones(3)


def _face_normals(vertices, faces) -> np.ndarray:
    """Unit normals ``(m, 3)`` of the faces, as ``trimesh.Trimesh.face_normals`` computes them from the
    vertices (the same operations, so the same bits; zero rows for faces without area)."""
    from trimesh.triangles import normals

    unit, valid = normals(triangles=vertices[faces])
    if valid.all():
        return unit
    padded = np.zeros((len(faces), 3))
    padded[valid] = unit
    return padded


def _bounds_diagonal(vertices, faces) -> float:
    """The diagonal of the bounding box of the vertices that faces use, as ``trimesh.Trimesh.scale``
    computes it (1.0 when there is none or it is below trimesh's zero tolerance)."""
    from trimesh.constants import tol

    referenced = np.zeros(len(vertices), dtype=bool)
    referenced[faces] = True
    used = vertices[referenced]
    if len(used) == 0:
        return 1.0
    extents = np.ptp(np.array([used.min(axis=0), used.max(axis=0)]), axis=0)
    scale = float((extents**2).sum() ** 0.5)
    return 1.0 if scale < tol.zero else scale


@functools.lru_cache(maxsize=1)
def _embree_device():
    """The process's embree device, shared by every :class:`_EmbreeScene`."""
    from embreex import rtcore

    return rtcore.EmbreeDevice()


class _EmbreeScene:
    """embreex's ray scene of a mesh, as :class:`trimesh.ray.ray_pyembree.RayMeshIntersector` builds
    it (float32 vertices re-centred on their minimum and scaled to a box of 100 units, for the
    precision of small meshes), queried through embreex's public API. ``scale``: the mesh's
    ``trimesh.Trimesh.scale``, the diagonal of its bounding box."""

    def __init__(self, vertices, faces, scale: float):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        self.origin = vertices.min(axis=0)
        self.scale = 100.0 / scale
        # One embree device for every scene: embreex makes a device (and its thread pool) per
        # scene otherwise, and a planning session's hundreds of scenes exhausted the process.
        self.scene = rtcore_scene.EmbreeScene(_embree_device())
        TriangleMesh(
            scene=self.scene,
            vertices=((vertices - self.origin) * self.scale).astype(np.float32),
            indices=faces.astype(np.int32),
        )

    def first_triangles(self, origins, directions) -> np.ndarray:
        """Index (n,) of the first triangle each ray hits, -1 where it misses."""
        scaled = (np.asarray(origins, dtype=np.float64) - self.origin) * self.scale
        return self.scene.run(scaled.astype(np.float32), np.asarray(directions).astype(np.float32))


class _ByMesh:
    """Values kept per mesh object, by its identity, each dropped with its mesh: a
    ``weakref.WeakKeyDictionary`` hashes the mesh's data (trimesh hashes its arrays' hashes) at every
    lookup."""

    def __init__(self):
        self._entries = {}

    def get(self, mesh):
        entry = self._entries.get(id(mesh))
        return entry[1] if entry is not None and entry[0]() is mesh else None

    def __setitem__(self, mesh, value):
        key = id(mesh)
        self._entries[key] = (weakref.ref(mesh, lambda _, key=key: self._entries.pop(key, None)), value)


def _data_key(mesh) -> tuple:
    """The version of the mesh data a ray scene is made of: the trimesh hashes of its vertices and
    faces (kept by trimesh until an array changes)."""
    return hash(mesh.vertices), hash(mesh.faces)


_CASTERS = _ByMesh()


def ray_caster(mesh, *, closed: bool = False, capsules=None) -> RayCaster:
    """The :class:`RayCaster` of a mesh, checked (:func:`graspopt.objects.check_mesh`) and built once
    per version of the mesh's data and ray backend, so repeated measurements skip both. A rigid copy
    made by :func:`placed_copy`, unchanged since, queries its original's scene instead.

    ``closed=True`` is for a mesh made from arrays that is closed and finite by construction (the hand's
    occluders, :func:`graspopt.vision.hand_occluders`: a new one for each posture of the fingers): the
    check is skipped and the caster built from its vertices and faces alone, without trimesh's
    caches (the same normals and scene, in a third of the time).

    ``capsules`` ``(ends (g, 2, 3), radii (g,))``, with ``closed``: capsules (axis end points and
    radii) that hold every triangle of the mesh. The scene is built at the first query with a ray
    that comes near them (up to the ``within`` of :meth:`RayCaster.first_distances`: a nearer hit
    already found); until then the queries are answered as misses without casting: most rays at
    the hand's links pass clear of them, and three quarters of the fingers' postures in a plan never
    need their scene. The answers that matter are those of the plain caster, bit for bit."""
    if not hasattr(mesh, "ray"):
        raise GraspError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    key = (_data_key(mesh), id(mesh.ray))
    cached = _CASTERS.get(mesh)
    if cached is not None and cached[0] == key:
        return cached[1]
    original = rigid_original(mesh)
    if original is None:
        if not closed:
            check_mesh(mesh)
        caster = RayCaster(mesh, _from_arrays=closed, _capsules=capsules if closed else None)
    else:
        caster = RayCaster(mesh, _rigid_copy_of=(ray_caster(original[0]), original[1]))
    _CASTERS[mesh] = (key, caster)
    return caster


_RIGID_COPIES = _ByMesh()


def placed_copy(mesh, pose):
    """``mesh`` moved by the rigid ``pose (4, 4)``: a copy that remembers its original, so that the
    structures built for the original (its ray scene, :func:`ray_caster`; its creases,
    :func:`graspopt.vision.crease_distance`) serve it too, the queries moved into the original's
    frame; a planner placing one object in several poses builds them once.

    The original is held by reference: a copy whose data changes, or whose original's data changes,
    is a mesh of its own again.
    """
    pose = as_pose(pose, "pose")
    placed = mesh.copy().apply_transform(pose)
    _RIGID_COPIES[placed] = (mesh, pose, _data_key(mesh), _data_key(placed))
    return placed


def rigid_original(mesh):
    """``(original, pose)`` of a :func:`placed_copy` whose data and original's are unchanged since it
    was made, else None."""
    entry = _RIGID_COPIES.get(mesh)
    if entry is None:
        return None
    original, pose, original_key, key = entry
    if _data_key(mesh) != key or _data_key(original) != original_key:
        return None
    return original, pose


def first_hits_among(casters, origins, directions):
    """The first hit of each ray over several ray casters (the object, the hand's links).

    Parameters
    ----------
    casters : sequence of RayCaster
    origins, directions : (n, 3) float

    Returns
    -------
    points : (n, 3) float
        NaN where no caster is hit.
    distance : (n,) float
        ``inf`` where no caster is hit.
    source : (n,) int
        Which caster the first hit is on (-1: none).
    faces : (n,) int
        The hit face of that caster's mesh (-1: none).
    """
    distance, source, faces = first_distances_among(casters, origins, directions)
    points = origins + np.where(source >= 0, distance, np.nan)[:, None] * directions
    return points, distance, source, faces


def first_distances_among(casters, origins, directions):
    """:func:`first_hits_among` without the points: ``distance (n,)``, ``source (n,)``, ``faces (n,)``."""
    n = len(origins)
    if not len(casters):
        return np.full(n, np.inf), np.full(n, -1), np.full(n, -1)
    faces, distance = casters[0].first_distances(origins, directions)
    source = np.where(faces >= 0, 0, -1)
    for k, caster in enumerate(casters[1:], start=1):
        tri, d = caster.first_distances(origins, directions, within=distance)
        closer = d < distance
        if closer.any():  # often not (the hand's links, off most rays)
            distance[closer], source[closer], faces[closer] = d[closer], k, tri[closer]
    return distance, source, faces
