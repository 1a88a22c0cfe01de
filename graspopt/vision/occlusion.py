"""The hand's own links as occluders of the laser's light and the camera's view.

The hand's collision primitives (Pinocchio geometry model: cylinders, spheres, boxes) are meshed
once per hand in their own frames; at a configuration ``q`` those of the palm and the grasping
fingers are posed and merged into one mesh that blocks both the laser's light and the camera's
view. The sensing fingers' own links are left out: they stand at the rim of the palm and look in
over the grasp, their heads hold the devices the rays start from, and they move while aiming
(the occluder stays the same for every aiming from one posture of the grasping fingers).
"""

from __future__ import annotations

import weakref

import numpy as np

from .._validate import as_hand
from ..errors import GraspError
from ..hand import thread_data

_LOCAL_MESHES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_POSED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Per hand, the q-indices (k,) of the sensing fingers' joints.
_SENSING_Q: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Configurations whose occluder meshes are kept per hand (a planner revisits a few at a time).
_POSED_CACHE = 16


def _primitive_mesh(geometry):
    """A trimesh of a coal Cylinder, Sphere, Box or Capsule in its own frame; None for other shapes."""
    import trimesh

    kind = type(geometry).__name__
    if kind == "Cylinder":
        return trimesh.creation.cylinder(radius=geometry.radius, height=2 * geometry.halfLength, sections=16)
    if kind == "Sphere":
        return trimesh.creation.icosphere(subdivisions=1, radius=geometry.radius)
    if kind == "Box":
        return trimesh.creation.box(extents=2 * np.asarray(geometry.halfSide))
    if kind == "Capsule":
        return trimesh.creation.capsule(height=2 * geometry.halfLength, radius=geometry.radius, count=(8, 8))
    return None


def _core(geometry):
    """``(half length, radius)`` of the capsule along its own z axis that holds a coal Cylinder,
    Sphere, Box or Capsule (and :func:`_primitive_mesh`'s mesh of it); None for other shapes."""
    kind = type(geometry).__name__
    if kind in ("Cylinder", "Capsule"):
        return geometry.halfLength, geometry.radius
    if kind == "Sphere":
        return 0.0, geometry.radius
    if kind == "Box":
        return 0.0, float(np.linalg.norm(geometry.halfSide))
    return None


def _core_ends(half: float) -> list:
    """The end points ``(2, 3)`` of a core's axis of half length ``half``, in its own frame."""
    return [[0.0, 0.0, -half], [0.0, 0.0, half]]


def _local_meshes(hand):
    """The hand's occluding primitives, stacked: ``(vertices (v, 3), faces (f, 3), owner (v,), geometry
    indices (g,), capsule ends (g, 2, 3), capsule radii (g,))``, each vertex in the frame of its
    geometry ``owner`` (an index into the geometry indices), each capsule (:func:`_core`) in its
    geometry's; cached per hand. Links carried by a sensing finger and meshed links (Allegro,
    TriFinger) are left out."""
    cached = _LOCAL_MESHES.get(hand)
    if cached is None:
        model = hand.collision_model
        if model is None:
            raise GraspError(f"hand {hand.name!r} has no collision model: its links cannot occlude")
        sensing = _sensing_joints(hand)
        vertices, faces, owner, indices, ends, radii, offset = [], [], [], [], [], [], 0
        for i, g in enumerate(model.geometryObjects):
            mesh = _primitive_mesh(g.geometry)
            if mesh is None or _moved_by(hand.model, int(g.parentJoint), sensing):
                continue
            half, radius = _core(g.geometry)
            ends.append(_core_ends(half))
            radii.append(radius)
            vertices.append(np.asarray(mesh.vertices))
            faces.append(np.asarray(mesh.faces) + offset)
            owner.append(np.full(len(mesh.vertices), len(indices)))
            indices.append(i)
            offset += len(mesh.vertices)
        if not indices:
            raise GraspError(f"hand {hand.name!r} has no primitive links to occlude with")
        cached = (
            np.concatenate(vertices),
            np.concatenate(faces),
            np.concatenate(owner),
            np.array(indices),
            np.array(ends),
            np.array(radii),
        )
        _LOCAL_MESHES[hand] = cached
    return cached


def _sensing_joints(hand) -> set[int]:
    """Joint ids of the sensing fingers (their links are not occluders)."""
    return {int(hand.model.getJointId(j)) for spec in hand.sensors.values() for j in spec.joints}


def _moved_by(model, joint: int, joints: set[int]) -> bool:
    while joint > 0:
        if joint in joints:
            return True
        joint = int(model.parents[joint])
    return False


def hand_occluders(hand, q):
    """The palm and the grasping fingers at ``q`` as one mesh (hand frame) that blocks light and view.

    Parameters
    ----------
    hand : graspopt.Hand
        A hand with a collision model and ``"laser"`` and ``"eye"`` sensing fingers.
    q : (nq,) float

    Returns
    -------
    trimesh.Trimesh
        Every primitive link not carried by a sensing finger, cached for the last few
        configurations of the grasping fingers, so a planner measuring several contacts from one
        posture of them builds it once.
    """
    import pinocchio as pin
    import trimesh

    from .rays import ray_caster

    q = as_hand(hand).check_q(q)
    sensing_q = _SENSING_Q.get(hand)
    if sensing_q is None:
        sensing_q = np.array([hand.model.idx_qs[j] for j in sorted(_sensing_joints(hand))], dtype=int)
        _SENSING_Q[hand] = sensing_q
    q[sensing_q] = 0.0  # the key ignores the sensing fingers' joints
    per_hand = _POSED.setdefault(hand, {})
    key = q.tobytes()
    if key in per_hand:
        return per_hand[key]
    vertices, faces, owner, indices, local_ends, radii = _local_meshes(hand)
    data, geom_data = thread_data(hand)
    pin.updateGeometryPlacements(hand.model, data, hand.collision_model, geom_data, q)
    placements = np.array([geom_data.oMg[int(i)].homogeneous for i in indices])  # (g, 4, 4)
    R, t = placements[owner, :3, :3], placements[owner, :3, 3]
    posed = np.einsum("vij,vj->vi", R, vertices) + t
    result = trimesh.Trimesh(posed, faces, process=False)
    # Closed primitives at finite placements: its ray caster (every caller casts rays at it) is
    # made without the watertightness check a mesh from elsewhere needs, and knows the capsules
    # that hold the links, so that it skips the rays that pass clear of them.
    ends = np.einsum("gij,gej->gei", placements[:, :3, :3], local_ends) + placements[:, None, :3, 3]
    ray_caster(result, closed=True, capsules=(ends, radii))
    if len(per_hand) >= _POSED_CACHE:
        per_hand.pop(next(iter(per_hand)))
    per_hand[key] = result
    return result


def finger_capsules(hand, q):
    """The primitive links of the grasping fingers at ``q`` as capsules that hold them.

    Returns
    -------
    ends : (g, 2, 3) float
        Each capsule's axis end points, hand frame (a sphere's two coincide; a cylinder's and a
        capsule's are the centres of its end faces; a box's, its centre).
    radii : (g,) float
        Each capsule's radius (a box's, its half diagonal).
    finger : (g,) int
        The index of the finger (in ``hand.grasping_fingers``) that carries it.
    """
    import pinocchio as pin

    indices, local_ends, radii, finger = _finger_cores(hand)
    data, geom_data = thread_data(hand)
    pin.updateGeometryPlacements(hand.model, data, hand.collision_model, geom_data, hand.check_q(q))
    placements = np.array([geom_data.oMg[int(i)].homogeneous for i in indices]).reshape(-1, 4, 4)
    ends = np.einsum("gij,gej->gei", placements[:, :3, :3], local_ends) + placements[:, None, :3, 3]
    return ends, radii, finger


def _finger_cores(hand):
    """The grasping fingers' primitive geometries: their indices ``(g,)``, axis end points in their
    own frames ``(g, 2, 3)``, radii ``(g,)`` and fingers ``(g,)``; cached per hand."""
    from ..collision import carried_geometries

    cached = _CORES.get(hand)
    if cached is None:
        if hand.collision_model is None:
            raise GraspError(f"hand {hand.name!r} has no collision model: its links cannot occlude")
        geometries = list(hand.collision_model.geometryObjects)
        indices, ends, radii, fingers = [], [], [], []
        for f, name in enumerate(hand.grasping_fingers):
            for i in sorted(carried_geometries(hand, geometries, hand.fingers[name])):
                core = _core(geometries[i].geometry)
                if core is None:
                    continue
                half, radius = core
                indices.append(i)
                ends.append(_core_ends(half))
                radii.append(radius)
                fingers.append(f)
        cached = _CORES[hand] = (
            np.array(indices, dtype=int),
            np.array(ends).reshape(-1, 2, 3),
            np.array(radii),
            np.array(fingers, dtype=int),
        )
    return cached


_CORES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def segment_distances(a, b) -> np.ndarray:
    """Distances ``(n, m)`` between segments ``a (n, 2, 3)`` and ``b (m, 2, 3)`` (end points).

    The closest points are ``a0 + s u`` and ``b0 + t v`` with ``s, t`` in ``[0, 1]``: ``s`` from the
    unconstrained minimum clamped, ``t`` from ``s`` and clamped, then ``s`` again from ``t``
    (Ericson, *Real-Time Collision Detection*, 5.1.9); a degenerate segment is a point.
    """
    a, b = np.asarray(a, dtype=float)[:, None], np.asarray(b, dtype=float)[None]
    u, v = a[..., 1, :] - a[..., 0, :], b[..., 1, :] - b[..., 0, :]
    w = a[..., 0, :] - b[..., 0, :]
    uu, vv, uv = (u * u).sum(-1), (v * v).sum(-1), (u * v).sum(-1)
    uw, vw = (u * w).sum(-1), (v * w).sum(-1)
    tiny = 1e-30
    denominator = uu * vv - uv * uv
    s = np.where(
        denominator > tiny * np.maximum(uu * vv, tiny),
        (uv * vw - vv * uw) / np.maximum(denominator, tiny),
        0.0,
    )
    s = np.clip(s, 0.0, 1.0)
    t = np.where(vv > tiny, (uv * s + vw) / np.maximum(vv, tiny), 0.0)
    t = np.clip(t, 0.0, 1.0)
    s = np.clip(np.where(uu > tiny, (uv * t - uw) / np.maximum(uu, tiny), 0.0), 0.0, 1.0)
    gap = w + s[..., None] * u - t[..., None] * v
    return np.linalg.norm(gap, axis=-1)
