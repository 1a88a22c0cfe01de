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
    theirs (coal, each pair whose bounding spheres meet). The other fingers' placed geometries are
    kept for the last few postures of theirs: the aiming and the parking move one sensing finger
    about a fixed grasp.
    """
    import coal
    import pinocchio as pin

    clearance = _CLEARANCES.get(hand)
    if clearance is None:
        clearance = _CLEARANCES[hand] = _Clearance(hand)
    side = clearance.sides.get((sensor, bool(other_sensors)))
    if side is None:
        from .errors import GraspError

        raise GraspError(f"unknown sensing finger {sensor!r}; valid: {sorted(hand.sensors)}")
    if not len(side.own_pair):
        return []
    q = np.asarray(q, dtype=float)
    geoms, (kinematics, data) = clearance.geometries, thread_data(hand)
    pin.updateGeometryPlacements(hand.model, kinematics, hand.collision_model, data, q)
    own = clearance.posed(data, side.own)
    key = q[side.other_q].tobytes()
    other = side.posed_others.get(key)
    if other is None:
        other = clearance.posed(data, side.other)
        if len(side.posed_others) >= _POSED_OTHERS:
            side.posed_others.pop(next(iter(side.posed_others)), None)  # another thread may have dropped it
        side.posed_others[key] = other
    # Bounding spheres of the pairs' geometries, then coal on the pairs whose spheres meet.
    gap = own.centres[side.own_pair] - other.centres[side.other_pair]
    near = np.sqrt((gap * gap).sum(axis=1)) <= side.radius_sums
    hits = []
    request = coal.CollisionRequest()
    for k in np.flatnonzero(near).tolist():
        a, b = side.pairs[k]
        own_geometry, other_geometry = geoms[side.own_list[a]], geoms[side.other_list[b]]
        if coal.collide(
            own_geometry.geometry,
            own.transform(a),
            other_geometry.geometry,
            other.transform(b),
            request,
            coal.CollisionResult(),
        ):
            hits.append(f"{own_geometry.name}/{other_geometry.name}")
    return hits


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


# Postures of the other fingers whose placed geometries are kept per sensing finger and option.
_POSED_OTHERS = 32


class _ClearanceSide:
    """One sensing finger against the others (with or without the other sensing fingers): its own
    and the others' geometry indices ``(g,)``, each pair's positions in the two ``(p,)`` and the sum
    of their bounding radii ``(p,)``, the q-indices that move the others' geometries, and the
    others' placements (:class:`_Posed`) per posture of those joints."""

    def __init__(self, hand, pairs, radii):
        self.own, own_pair = np.unique(pairs[:, 0], return_inverse=True)
        self.other, other_pair = np.unique(pairs[:, 1], return_inverse=True)
        self.own_pair, self.other_pair = own_pair.reshape(-1), other_pair.reshape(-1)
        self.radius_sums = radii[pairs[:, 0]] + radii[pairs[:, 1]]
        self.other_q = moving_q(hand, self.other) if len(pairs) else np.zeros(0, dtype=int)
        self.posed_others: dict = {}
        # The same as Python ints, for the per-pair loop.
        self.pairs = list(zip(self.own_pair.tolist(), self.other_pair.tolist(), strict=True))
        self.own_list, self.other_list = self.own.tolist(), self.other.tolist()


class _Clearance:
    """Per hand: each sensing finger's (own geometry, other finger's geometry) pairs, with and
    without the other sensing fingers (:class:`_ClearanceSide`), and every geometry's bounding
    sphere (centre in its own frame, radius). Placed with this thread's
    :func:`graspopt.hand.thread_data`."""

    def __init__(self, hand):
        geoms = [] if hand.collision_model is None else list(hand.collision_model.geometryObjects)
        self.geometries = geoms
        self.centres, self.radii = np.zeros((len(geoms), 3)), np.zeros(len(geoms))
        for k, g in enumerate(geoms):
            g.geometry.computeLocalAABB()
            self.centres[k] = g.geometry.aabb_center
            self.radii[k] = g.geometry.aabb_radius
        owners = {name: carried_geometries(hand, geoms, spec) for name, spec in hand.fingers.items()}
        owners |= {name: carried_geometries(hand, geoms, spec) for name, spec in hand.sensors.items()}
        self.sides = {}
        for name in hand.sensors:
            for sensors in (True, False):
                others = [g for o, g in owners.items() if o != name and (sensors or o in hand.fingers)]
                pairs = [(i, j) for i in sorted(owners[name]) for j in sorted(set().union(*others))]
                pairs = np.array(pairs, dtype=int).reshape(-1, 2)
                self.sides[name, sensors] = _ClearanceSide(hand, pairs, self.radii)

    def posed(self, data, indices) -> _Posed:
        """Geometries ``indices`` ``(g,)`` as placed by ``data`` (Pinocchio geometry data)."""
        placements = np.array([data.oMg[int(i)].homogeneous for i in indices])
        return _Posed(placements, self.centres[indices])


_CLEARANCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
