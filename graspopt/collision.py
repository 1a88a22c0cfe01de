"""A hand against an object: link collisions (coal), the fingertip exemption and tip penetration;
and the hand against itself: the sensing fingers' links clear of the other fingers'
(:func:`sensing_clashes`).

The geometry that makes a finger's contact (the tip sphere of the paper's hand and Allegro) touches
the object by design and is *exempt* from the collision check (:func:`fingertip_geometries`); how
deep it sinks is bounded by :func:`tip_penetration` instead, against
:data:`TIP_PENETRATION_TOL`. Every other link of the hand must clear the object.

The planner and the benchmark's test set both judge a hand configuration with these functions.
"""

from __future__ import annotations

import collections
import weakref

import numpy as np

from .hand import thread_data
from .proximity import closest_points

__all__ = [
    "TIP_CLEARANCE",
    "TIP_PENETRATION_TOL",
    "CollisionChecker",
    "carried_geometries",
    "fingertip_geometries",
    "min_tip_gap",
    "moving_q",
    "object_geometry",
    "sensing_clashes",
    "tip_penetration",
]

#: Fingertip penetration into the object that a valid grasp may have, metres.
TIP_PENETRATION_TOL = 5e-4
#: Contact points closer than this beyond two tip radii would make the fingertips collide, metres.
TIP_CLEARANCE = 0.004


def min_tip_gap(hand, fingers) -> float:
    """Smallest distance between two contact points of ``fingers``: two of the largest tip radius
    and :data:`TIP_CLEARANCE`, metres."""
    return 2 * max(hand.fingers[f].tip_radius for f in fingers) + TIP_CLEARANCE


def object_geometry(mesh):
    """The mesh as a coal bounding-volume hierarchy (OBB-RSS) in its own frame, to place anywhere."""
    import coal

    bvh = coal.BVHModelOBBRSS()
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    bvh.beginModel(len(faces), len(vertices))
    bvh.addVertices(vertices)
    bvh.addTriangles(faces)
    bvh.endModel()
    return bvh


def fingertip_geometries(hand, geometries, fingers) -> set[int]:
    """Indices of the geometries that make each finger's contact, exempt from the collision check.

    That is the geometry attached to the fingertip frame itself (the tip sphere of the paper's
    hand and Allegro). A hand whose fingertip is part of one mesh with its distal link (TriFinger)
    exempts that whole link; its penetration is then bounded only by :func:`tip_penetration`.

    Parameters
    ----------
    hand : Hand
    geometries : sequence of pinocchio.GeometryObject
        The hand's collision geometries, in the model's order.
    fingers : sequence of str
    """
    model = hand.model
    skipped = set()
    for name in fingers:
        fid = model.getFrameId(hand.fingers[name].tip_frame)
        own = {i for i, g in enumerate(geometries) if g.parentFrame == fid}
        if not own:
            joint = model.frames[fid].parentJoint
            own = {i for i, g in enumerate(geometries) if g.parentJoint == joint}
        skipped |= own
    return skipped


def carried_geometries(hand, geometries, spec) -> set[int]:
    """Indices of the geometries that the joints of finger ``spec`` (a FingerSpec) move."""
    joints = {hand.model.getJointId(j) for j in spec.joints}
    return {i for i, g in enumerate(geometries) if _supported_by(hand.model, g.parentJoint, joints)}


def _supported_by(model, joint_id: int, joints: set) -> bool:
    """Whether ``joint_id`` is one of ``joints`` or moves with one of them (a descendant)."""
    while joint_id > 0:
        if joint_id in joints:
            return True
        joint_id = model.parents[joint_id]
    return False


class CollisionChecker:
    """The hand's links against one placement of an object: coal, Pinocchio geometry placements.

    Parameters
    ----------
    hand : Hand
    geometry : coal.CollisionGeometry or trimesh.Trimesh
        The object in its own frame: :func:`object_geometry` (build it once and share it between
        placements), or a mesh to build it from.
    pose : (4, 4) float
        The object's pose in the hand frame.
    contact_fingers : sequence of str
        The fingers making contact: their fingertip geometries are exempt
        (:func:`fingertip_geometries`).

    Attributes
    ----------
    exempt : set of int
        The exempt geometries' indices.
    sensor_geometries : dict
        Per sensing finger, the geometries it carries (it may move out of the way).
    finger_geometries : dict
        Per contact finger, the geometries it carries, its fingertip aside: they meet the object or
        not whatever the other fingers do.
    other_geometries : set of int
        The rest (the palm and the sensing fingers): the same for every grasp of a placement.
    """

    def __init__(self, hand, geometry, pose, contact_fingers):
        import coal
        import pinocchio as pin

        self._coal, self._pin = coal, pin
        self.hand = hand
        self.geom_model = hand.collision_model
        self.geom_data = self.geom_model.createData() if self.geom_model is not None else None
        if not isinstance(geometry, coal.CollisionGeometry):
            geometry = object_geometry(geometry)
        self.object_geometry = geometry
        self.object_placement = coal.Transform3s(pose[:3, :3].copy(), pose[:3, 3].copy())
        geometries = [] if self.geom_model is None else list(self.geom_model.geometryObjects)
        self.exempt = fingertip_geometries(hand, geometries, contact_fingers)
        self.sensor_geometries = {
            name: carried_geometries(hand, geometries, spec) for name, spec in hand.sensors.items()
        }
        self.finger_geometries = {
            name: carried_geometries(hand, geometries, hand.fingers[name]) - self.exempt
            for name in contact_fingers
        }
        self.other_geometries = (
            set(range(len(geometries))) - self.exempt - set().union(*self.finger_geometries.values())
        )

    def colliding_links(self, q, only=None) -> list[str]:
        """Names of the hand geometries (the exempt ones aside) that intersect the object at ``q``,
        in the model's order.

        ``only`` restricts the check to a set of geometry indices.
        """
        if self.geom_model is None:
            return []
        pin, coal = self._pin, self._coal
        pin.updateGeometryPlacements(self.hand.model, self.hand.data, self.geom_model, self.geom_data, q)
        hits = []
        request = coal.CollisionRequest()
        for i, g in enumerate(self.geom_model.geometryObjects):
            if i in self.exempt or (only is not None and i not in only):
                continue
            M = self.geom_data.oMg[i]
            result = coal.CollisionResult()
            if coal.collide(
                g.geometry,
                coal.Transform3s(M.rotation, M.translation),
                self.object_geometry,
                self.object_placement,
                request,
                result,
            ):
                hits.append(g.name)
        return hits


def tip_penetration(mesh, pose, tips, radii) -> np.ndarray:
    """How deep each fingertip sphere sinks into the placed mesh, metres (>= 0).

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object in its own frame.
    pose : (4, 4) float
        The object's pose in the hand frame.
    tips : (k, 3) float
        Fingertip-sphere centres, hand frame.
    radii : (k,) float
        Their radii.

    Returns
    -------
    (k,) float
        ``max(0, d + rho)`` with ``d`` the signed distance of the centre (positive inside; trimesh's
        signs, on the closest points of :func:`graspopt.proximity.closest_points`).
    """
    local = (np.asarray(tips) - pose[:3, 3]) @ pose[:3, :3]
    return np.maximum(0.0, _signed_distance(mesh, local) + np.asarray(radii))


def _signed_distance(mesh, points) -> np.ndarray:
    """The distance ``(n,) float`` of each of ``points`` ``(n, 3)`` from ``mesh``'s surface, positive
    inside: ``trimesh.proximity.signed_distance``'s signs on the exact closest points.

    trimesh's closest points (an r-tree's candidate triangles, with a Python loop per point) cost
    three times :func:`graspopt.proximity.closest_points` and can miss the closest triangle
    (by up to 1.3 micrometres, points 6 mm about a torus of 576 faces). As trimesh, the sign is the
    closest triangle's normal's where the point projects onto that triangle, else the ray test of
    ``mesh.contains``.
    """
    from trimesh import tol
    from trimesh.triangles import points_to_barycentric

    points = np.asarray(points, dtype=np.float64)
    closest, distance, face = closest_points(mesh, points)
    off = np.flatnonzero(distance > tol.merge)
    if not len(off):
        return distance
    normals = np.asarray(mesh.face_normals)[face[off]]
    height = np.einsum("ij,ij->i", points[off] - closest[off], normals)
    projection = points[off] - normals * height[:, None]
    barycentric = points_to_barycentric(np.asarray(mesh.triangles)[face[off]], projection)
    on_face = ~((barycentric < -tol.merge) | (barycentric > 1 + tol.merge)).any(axis=1)
    facing = np.einsum("ij,ij->i", normals[on_face], points[off[on_face]] - projection[on_face])
    distance[off[on_face]] *= -np.sign(facing)
    if not on_face.all():
        inside = mesh.ray.contains_points(points[off[~on_face]])
        distance[off[~on_face]] *= inside.astype(int) * 2 - 1.0
    return distance


def sensing_clashes(hand, q, sensor: str, other_sensors: bool = True) -> list[str]:
    """The links that sensing finger ``sensor``'s links pass through at ``q``: every other finger's
    (the grasping fingers', and the other sensing fingers' unless ``other_sensors`` is False), as
    ``"own link/other link"`` names, in the model's order; empty when clear.

    A sensing finger rides its ring around the palm and bends over the grasp, among the grasping
    fingers and the other sensing finger; where it aims or parks, none of its links may be inside
    theirs (coal, each pair whose bounding spheres meet). Each finger's placed geometries are kept
    for the last few postures of its own joints (:class:`_FingerGeometries`): the aiming and the
    parking move one sensing finger about a fixed grasp, and come back to the same postures.
    """
    import coal

    clearance = _CLEARANCES.get(hand)
    if clearance is None:
        clearance = _CLEARANCES[hand] = _Clearance(hand)
    side = clearance.sides.get((sensor, bool(other_sensors)))
    if side is None:
        from .errors import GraspError

        raise GraspError(f"unknown sensing finger {sensor!r}; valid: {sorted(hand.sensors)}")
    if not side.pairs:
        return []
    q = np.asarray(q, dtype=float)
    placed = []  # this thread's geometry data once placed at q (only when a finger's posture is new)
    own = side.own.posed(hand, q, placed)
    others = [fingers.posed(hand, q, placed) for fingers in side.others]
    other_centres = others[0].centres if len(others) == 1 else np.concatenate([o.centres for o in others])
    # Bounding spheres of every (own, other) pair, then coal on the pairs whose spheres meet.
    gap = (own.centres[:, None, :] - other_centres[None, :, :]).reshape(-1, 3)
    near = np.sqrt(np.add.reduce(gap * gap, axis=1)) <= side.radius_sums
    hits = []
    request = coal.CollisionRequest()
    for k in near.nonzero()[0].tolist():
        a, group, b, own_geometry, other_geometry, name, rank = side.pairs[k]
        if coal.collide(
            own_geometry,
            own.transform(a),
            other_geometry,
            others[group].transform(b),
            request,
            coal.CollisionResult(),
        ):
            hits.append((rank, name))
    hits.sort()  # the model's order (the others' geometries are concatenated finger by finger)
    return [name for _, name in hits]


def moving_q(hand, geometries) -> np.ndarray:
    """The q-indices ``(k,) int`` of the joints that move any of ``geometries`` (indices into
    ``hand.collision_model``'s geometries): each one's parent joint and the joints it hangs from."""
    model, objects, joints = hand.model, hand.collision_model.geometryObjects, set()
    for i in geometries:
        joint = int(objects[int(i)].parentJoint)
        while joint > 0:
            joints.add(joint)
            joint = int(model.parents[joint])
    return np.array(
        sorted(k for j in joints for k in range(model.idx_qs[j], model.idx_qs[j] + model.nqs[j])), dtype=int
    )


class _Posed:
    """Placed geometries: their placements ``(g, 4, 4)``, bounding-sphere centres ``(g, 3)`` and
    coal transforms (made when a pair first needs one)."""

    def __init__(self, placements, local_centres):
        self.placements = placements
        self.centres = (placements[:, :3, :3] @ local_centres[:, :, None])[:, :, 0] + placements[:, :3, 3]
        self._transforms = [None] * len(placements)

    def transform(self, k: int):
        """Geometry ``k``'s placement as a ``coal.Transform3s``."""
        if self._transforms[k] is None:
            import coal

            M = self.placements[k]
            self._transforms[k] = coal.Transform3s(M[:3, :3], M[:3, 3])
        return self._transforms[k]


# Postures of a finger's joints whose placed geometries are kept, per finger.
_POSTURES_KEPT = 32


class _FingerGeometries:
    """The geometries one finger carries: their indices ``(g,)`` into the collision model, the
    q-indices that move them, and their placements (:class:`_Posed`) per posture of those joints
    (which fix them, bit for bit, whatever the other joints do)."""

    def __init__(self, hand, indices, centres):
        self.indices = sorted(indices)
        self.local_centres = centres[self.indices]
        q_indices = moving_q(hand, self.indices) if self.indices else np.zeros(0, dtype=int)
        # A run of consecutive q-indices (a finger's joints) as a slice: a view, not a gather.
        contiguous = len(q_indices) and np.array_equal(q_indices, np.arange(q_indices[0], q_indices[-1] + 1))
        self.q_indices = slice(int(q_indices[0]), int(q_indices[-1]) + 1) if contiguous else q_indices
        self.postures: collections.OrderedDict = collections.OrderedDict()

    def posed(self, hand, q, placed: list) -> _Posed:
        """The geometries placed at ``q`` (nq,): kept, or placed with this thread's Pinocchio data
        (``placed`` holds it once :func:`pinocchio.updateGeometryPlacements` has run at ``q``)."""
        key = q[self.q_indices].tobytes()
        posed = self.postures.get(key)
        if posed is None:
            if not placed:
                import pinocchio as pin

                kinematics, data = thread_data(hand)
                pin.updateGeometryPlacements(hand.model, kinematics, hand.collision_model, data, q)
                placed.append(data)
            placed_geometries = placed[0].oMg
            placements = np.array([placed_geometries[i].homogeneous for i in self.indices])
            posed = _Posed(placements, self.local_centres)
            if len(self.postures) >= _POSTURES_KEPT:
                try:
                    self.postures.popitem(last=False)
                except KeyError:  # another thread emptied it
                    pass
            self.postures[key] = posed
        return posed


class _ClearanceSide:
    """One sensing finger against the others (with or without the other sensing fingers): its own
    geometries and the others' (:class:`_FingerGeometries`, their geometries concatenated), the sums
    of the bounding radii of every (own, other) pair ``(p,)`` own-major (``-inf`` for a geometry two
    other fingers carry, paired once), and for the per-pair loop each pair's positions as Python ints
    ``(own position, other finger, position in it)`` with its two coal geometries, its name and its
    rank in the model's order."""

    def __init__(self, own, others, geometries, radii):
        self.own, self.others = own, others
        concatenated = [(g, b, j) for g, fingers in enumerate(others) for b, j in enumerate(fingers.indices)]
        first = {}
        for g, b, j in concatenated:
            first.setdefault(j, (g, b))
        ranks = {j: r for r, j in enumerate(sorted(first))}
        own_radii = radii[own.indices] if own.indices else np.zeros(0)
        other_radii = np.array([radii[j] if first[j] == (g, b) else -np.inf for g, b, j in concatenated])
        self.radius_sums = (own_radii[:, None] + other_radii[None, :]).reshape(-1)
        self.pairs = []
        for a, i in enumerate(own.indices):
            for g, b, j in concatenated:
                mine, theirs = geometries[i], geometries[j]
                name = f"{mine.name}/{theirs.name}"
                self.pairs.append((a, g, b, mine.geometry, theirs.geometry, name, (a, ranks[j])))


class _Clearance:
    """Per hand: each finger's geometries (:class:`_FingerGeometries`), every geometry's bounding
    sphere (centre in its own frame, radius), and each sensing finger against the others, with and
    without the other sensing fingers (:class:`_ClearanceSide`). Placed with this thread's
    :func:`graspopt.hand.thread_data`."""

    def __init__(self, hand):
        geoms = [] if hand.collision_model is None else list(hand.collision_model.geometryObjects)
        self.geometries = geoms
        centres, radii = np.zeros((len(geoms), 3)), np.zeros(len(geoms))
        for k, g in enumerate(geoms):
            g.geometry.computeLocalAABB()
            centres[k] = g.geometry.aabb_center
            radii[k] = g.geometry.aabb_radius
        fingers = {**hand.fingers, **hand.sensors}
        self.fingers = {
            name: _FingerGeometries(hand, carried_geometries(hand, geoms, spec), centres)
            for name, spec in fingers.items()
        }
        self.sides = {}
        for name in hand.sensors:
            for sensors in (True, False):
                others = [
                    f
                    for other, f in self.fingers.items()
                    if other != name and f.indices and (sensors or other in hand.fingers)
                ]
                others.sort(key=lambda f: f.indices[0])  # the model's order
                self.sides[name, sensors] = _ClearanceSide(self.fingers[name], others, geoms, radii)


_CLEARANCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
