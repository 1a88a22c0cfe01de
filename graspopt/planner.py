r"""From an object mesh to ranked, verified grasps on a hand.

The pipeline, cheapest filter first:

1. **Placements.** The object's centre of mass is put at the centre of the grasping fingers'
   common workspace (sampled once per hand by forward kinematics), in a few orientations.
2. **Candidates.** Surface points are sampled (trimesh); a point is *reachable* by a finger when
   the fingertip centre it needs, ``r - rho a``, lies near that finger's sampled workspace
   (a k-d tree query). Random triples, one reachable point per finger, are the candidates.
3. **Pruning.** :func:`graspopt.incircle_grasp_batch` scores every triple at once by the smallest
   angular friction margin of its incircle internal forces, using the mesh's face normals.
4. **Per candidate, best first:** fingertip IK within joint limits; the normals measured by the
   simulated cross-laser sensor aimed by the sensing fingers (or the face normals when
   ``use_vision=False``); the force method with the grasp intensity under the torque limits
   and the object's weight; a collision check of the hand's links against the object (coal);
   then quality metrics.
5. **Ranking** by the smallest multiple of the object's weight the grasp holds in any of the six
   axis directions under the torque limits, ties broken by the Ferrari–Canny epsilon.

Frames: everything is expressed in the hand's base frame. Gravity acts along ``-z`` of that
frame by default (``gravity=(0, 0, -9.81)``): for the paper's hand the palm faces up and holds
the object above it.
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .contacts import Contacts, angular_margin
from .errors import GraspError

__all__ = ["PLAN_METHODS", "Grasp", "PlanResult", "plan"]

#: Force methods the planner accepts.
PLAN_METHODS = ("incircle", "socp")

# The objective the SOCP uses when the planner calls it: the most uniform friction margin.
_SOCP_OBJECTIVE = "max_margin"
# Contact points closer than this (beyond the two tip radii) would make the fingertips collide.
_TIP_CLEARANCE = 0.004
# Cosine of the largest angle between a contact normal and the finger's inward direction that the
# candidate sampler prefers (75 degrees).
_FACING_COSINE = 0.26
# Cosine of the largest angle between the fingertip's direction and the contact normal (75 degrees):
# beyond 90 the distal link, as wide as the hemispherical tip, would meet a flat surface first.
_FRONT_COSINE = 0.26
# A placement leaving a finger fewer reachable surface points than this is skipped: its few
# triples repeat the same contacts and rarely survive IK.
_MIN_POINTS_PER_FINGER = 8
# Fingertip penetration allowed by the collision check, metres.
_TIP_PENETRATION_TOL = 5e-4


@dataclass(frozen=True, eq=False)
class Grasp:
    """A planned grasp, all quantities in the hand's base frame.

    Attributes
    ----------
    object_pose : (4, 4) float
        The object's pose in the hand frame (maps object coordinates to hand coordinates).
    q : (nq,) float
        The hand configuration: grasping fingers on their contacts, sensing fingers where they
        took the last measurement.
    contacts : Contacts
        The contacts the plan used (measured normals when vision was used).
    true_normals : (3, 3) float
        The mesh's face normals at the contacts, into the object.
    forces : (3, 3) float
        Forces by the fingers on the object.
    torques : (nv,) float
        Joint torques holding the grasp, gravity included.
    intensity : float or None
        Grasp intensity (incircle method), or the SOCP's for its internal part.
    metrics : dict
        ``friction_margin`` (N), ``angular_margin`` (rad), ``torque_margin`` (1 - worst
        ``|tau|/tau_max``), ``intensity_interval`` (dict), ``weight_multiple`` (dict, per
        direction and ``min``), ``ferrari_canny``.
    method : str
    solution : ForceSolution
    measurements : tuple or None
        The sensor's measurements, one per contact, when vision was used.
    """

    object_pose: np.ndarray
    q: np.ndarray
    contacts: Contacts
    true_normals: np.ndarray
    forces: np.ndarray
    torques: np.ndarray
    intensity: float | None
    metrics: dict
    method: str
    solution: object = field(repr=False)
    measurements: tuple | None = field(default=None, repr=False)

    @property
    def score(self) -> tuple[float, float]:
        """The ranking key: (smallest weight multiple, Ferrari–Canny epsilon)."""
        return (self.metrics["weight_multiple"]["min"], self.metrics["ferrari_canny"])

    def as_dict(self) -> dict:
        """JSON-friendly form."""
        return {
            "method": self.method,
            "object_pose": self.object_pose.tolist(),
            "q": self.q.tolist(),
            "contacts": {
                "points": self.contacts.points.tolist(),
                "normals": self.contacts.normals.tolist(),
                "mu": self.contacts.mu.tolist(),
                "true_normals": self.true_normals.tolist(),
            },
            "forces": self.forces.tolist(),
            "torques": self.torques.tolist(),
            "intensity": self.intensity,
            "metrics": _jsonable(self.metrics),
        }


class PlanResult(Sequence):
    """The grasps found, best first, with why candidates were rejected.

    Attributes
    ----------
    grasps : list of Grasp
    reason : str or None
        Why no grasp was found (None when some were).
    rejections : collections.Counter
        Number of candidates dropped at each stage, by reason.
    stats : dict
        Candidate counts and timings per stage.
    """

    def __init__(self, grasps, reason, rejections, stats):
        self.grasps = list(grasps)
        self.reason = reason
        self.rejections = rejections
        self.stats = stats

    def __getitem__(self, i):
        return self.grasps[i]

    def __len__(self) -> int:
        return len(self.grasps)

    def __repr__(self) -> str:
        if not self.grasps:
            return f"PlanResult(no grasp: {self.reason})"
        return f"PlanResult({len(self.grasps)} grasps, best score {self.grasps[0].score})"

    @property
    def best(self) -> Grasp | None:
        return self.grasps[0] if self.grasps else None


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (float, np.floating)):
        v = float(value)
        return v if math.isfinite(v) else None
    if isinstance(value, np.integer):
        return int(value)
    return value


# ---------------------------------------------------------------------------------------------
# The hand's workspace, sampled once per hand.


@dataclass(frozen=True)
class _Workspace:
    fingers: tuple[str, ...]
    clouds: tuple[np.ndarray, ...]  # (m, 3) fingertip centres per finger
    approach: tuple[np.ndarray, ...]  # (m, 3) unit directions the fingertip points in, per sample
    configs: np.ndarray  # (m, nq) the sampled configurations
    trees: tuple  # scipy cKDTree per finger
    spacing: float  # typical distance between neighbouring cloud points
    centre: np.ndarray  # (3,) centre of the common workspace
    inward: np.ndarray  # (n_fingers, 3) unit directions from each finger's workspace to the centre
    span: float  # largest distance between two fingertips


_WORKSPACES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _workspace(hand, samples: int = 4000) -> _Workspace:
    cached = _WORKSPACES.get(hand)
    if cached is not None:
        return cached
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(12345)
    fingers = tuple(hand.grasping_fingers[:3])
    lo, hi = np.asarray(hand.lower, float), np.asarray(hand.upper, float)
    q0 = hand.neutral()
    qs = np.tile(q0, (samples, 1))
    for name in fingers:
        idx = hand.finger_dofs(name)
        qs[:, idx] = rng.uniform(lo[idx], hi[idx], size=(samples, idx.size))
    import pinocchio as pin

    model = hand.model
    data = model.createData()
    tip_ids = [model.getFrameId(hand.fingers[f].tip_frame) for f in fingers]
    tips = np.empty((samples, len(fingers), 3))
    axes = np.empty_like(tips)
    for s, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        for i, fid in enumerate(tip_ids):
            tip = pin.updateFramePlacement(model, data, fid).translation
            # The fingertip's approach direction: from the joint carrying the tip to the tip.
            axes[s, i] = tip - data.oMi[model.frames[fid].parentJoint].translation
            tips[s, i] = tip
    axes /= np.linalg.norm(axes, axis=2, keepdims=True)
    clouds = tuple(np.ascontiguousarray(tips[:, i]) for i in range(len(fingers)))
    approach = tuple(np.ascontiguousarray(axes[:, i]) for i in range(len(fingers)))
    trees = tuple(cKDTree(c) for c in clouds)
    spacing = float(np.median([t.query(c, k=2)[0][:, 1].mean() for t, c in zip(trees, clouds, strict=True)]))
    centre = np.mean([c.mean(axis=0) for c in clouds], axis=0)
    allpts = np.concatenate(clouds)
    span = float(np.linalg.norm(allpts.max(axis=0) - allpts.min(axis=0)))
    inward = centre - np.array([c.mean(axis=0) for c in clouds])
    inward /= np.linalg.norm(inward, axis=1, keepdims=True)
    ws = _Workspace(fingers, clouds, approach, qs, trees, spacing, centre, inward, span)
    _WORKSPACES[hand] = ws
    return ws


# ---------------------------------------------------------------------------------------------
# Placements and candidates.


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _placements(mesh, ws: _Workspace, count: int) -> list[np.ndarray]:
    """Object poses in ``count`` orientations and heights above the workspace centre.

    The centre of mass goes to the workspace centre raised by a fraction of the object's
    height, so that the object clears the palm and the proximal links while the fingertips
    still reach it; orientations alternate between upright, tipped over and turned about z.
    """
    tilts = [np.eye(3), _rotation("x", math.pi / 2), _rotation("y", math.pi / 2)]
    yaws = [0.0, math.pi / 3]
    lifts = [0.5, 0.25, 0.75, 0.0]
    com = np.asarray(mesh.center_mass, dtype=float)
    poses = []
    for lift, yaw, tilt in itertools.product(lifts, yaws, tilts):
        R = _rotation("z", yaw) @ tilt
        height = float(np.ptp((mesh.vertices - com) @ R.T, axis=0)[2])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = ws.centre + np.array([0.0, 0.0, lift * height]) - R @ com
        poses.append(T)
        if len(poses) == count:
            break
    return poses


def _transform(T, points=None, vectors=None):
    out = []
    if points is not None:
        out.append(np.asarray(points) @ T[:3, :3].T + T[:3, 3])
    if vectors is not None:
        out.append(np.asarray(vectors) @ T[:3, :3].T)
    return out if len(out) > 1 else out[0]


def _candidate_triples(mesh, pose, ws, hand, n_triples, n_surface, rng, placed=None):
    """Random reachable contact triples on the placed mesh.

    Returns points ``(B, 3, 3)``, normals into the object ``(B, 3, 3)``, the index of the workspace
    sample nearest each fingertip target ``(B, 3)`` and None, or three Nones and why there is none.

    Given ``placed`` (the mesh at ``pose``, for vision) only points the laser can plausibly light
    are kept (:func:`graspopt.vision.laser_reachable`), so the sensor is not aimed at hidden
    contacts.
    """
    import trimesh

    pts, faces = trimesh.sample.sample_surface(mesh, n_surface, seed=int(rng.integers(2**31)))
    normals = -np.asarray(mesh.face_normals)[faces]
    pts, normals = _transform(pose, pts, normals)
    if placed is not None:
        from .vision import laser_reachable

        lit = laser_reachable(hand, placed, pts, normals)
        if not lit.any():
            return None, None, None, "no surface point the laser can light in this placement"
        pts, normals = pts[lit], normals[lit]
    reach_tol = max(1.0 * ws.spacing, 0.002)
    reachable, nearest_sample = [], []
    for i, name in enumerate(ws.fingers):
        rho = hand.fingers[name].tip_radius
        dist, nearest = ws.trees[i].query(pts - rho * normals, distance_upper_bound=reach_tol)
        ok = np.isfinite(dist)
        # The contact must lie on the front of the fingertip, where the posture reaching it points
        # the tip, or the distal link touches the object first; and a finger pushes from its own
        # side of the hand.
        axis = ws.approach[i][np.minimum(nearest, len(ws.clouds[i]) - 1)]
        front = np.einsum("ij,ij->i", axis, normals) >= _FRONT_COSINE
        facing = ok & front & (normals @ ws.inward[i] >= _FACING_COSINE)
        # The preferences relax, in that order, where they would leave too few points.
        for choice in (facing, ok & front, ok):
            if choice.sum() >= _MIN_POINTS_PER_FINGER:
                break
        reachable.append(np.flatnonzero(choice))
        nearest_sample.append(nearest)
    if any(r.size < _MIN_POINTS_PER_FINGER for r in reachable):
        few = [ws.fingers[i] for i, r in enumerate(reachable) if r.size < _MIN_POINTS_PER_FINGER]
        return None, None, None, f"fewer than {_MIN_POINTS_PER_FINGER} surface points within reach of {few}"
    idx = np.stack([rng.choice(r, size=n_triples) for r in reachable], axis=1)  # (B, 3)
    P, A = pts[idx], normals[idx]
    # The workspace sample nearest each target: the posture IK starts from.
    S = np.stack([nearest_sample[i][idx[:, i]] for i in range(len(ws.fingers))], axis=1)
    min_gap = 2 * max(hand.fingers[f].tip_radius for f in ws.fingers) + _TIP_CLEARANCE
    gaps = np.linalg.norm(P[:, [0, 1, 2]] - P[:, [1, 2, 0]], axis=2).min(axis=1)
    keep = gaps >= min_gap
    if not keep.any():
        return None, None, None, "every reachable triple puts two fingertips on top of each other"
    return P[keep], A[keep], S[keep], None


# ---------------------------------------------------------------------------------------------
# Collision check with coal.


class _CollisionChecker:
    """Hand links against the placed object: coal BVH of the mesh, pinocchio geometry placements."""

    def __init__(self, hand, mesh, pose, contact_fingers):
        import coal
        import pinocchio as pin

        self._coal, self._pin = coal, pin
        self.hand = hand
        self.geom_model = hand.collision_model
        self.geom_data = self.geom_model.createData() if self.geom_model is not None else None
        bvh = coal.BVHModelOBBRSS()
        vertices = np.asarray(mesh.vertices, dtype=float)
        faces = np.asarray(mesh.faces, dtype=np.int64)
        bvh.beginModel(len(faces), len(vertices))
        bvh.addVertices(vertices)
        bvh.addTriangles(faces)
        bvh.endModel()
        self.object_geometry = bvh
        self.object_placement = coal.Transform3s(pose[:3, :3].copy(), pose[:3, 3].copy())
        geometries = [] if self.geom_model is None else list(self.geom_model.geometryObjects)
        self.skipped = _fingertip_geometries(hand, geometries, contact_fingers)
        # Geometries carried by each sensing finger, which may move out of the way.
        self.sensor_geometries = {}
        for name, spec in hand.sensors.items():
            joints = {hand.model.getJointId(j) for j in spec.joints}
            self.sensor_geometries[name] = {
                i for i, g in enumerate(geometries) if _supported_by(hand.model, g.parentJoint, joints)
            }

    def colliding_links(self, q, only=None) -> list[str]:
        """Names of the hand geometries (fingertip links aside) that intersect the object.

        ``only`` restricts the check to a set of geometry indices.
        """
        if self.geom_model is None:
            return []
        pin, coal = self._pin, self._coal
        pin.updateGeometryPlacements(self.hand.model, self.hand.data, self.geom_model, self.geom_data, q)
        hits = []
        request = coal.CollisionRequest()
        for i, g in enumerate(self.geom_model.geometryObjects):
            if i in self.skipped or (only is not None and i not in only):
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


def _fingertip_geometries(hand, geometries, fingers) -> set[int]:
    """Indices of the geometries that make each finger's contact, exempt from the collision check.

    That is the geometry attached to the fingertip frame itself (the tip sphere of the paper's
    hand and Allegro). A hand whose fingertip is part of one mesh with its distal link (TriFinger)
    exempts that whole link; its penetration is then bounded only by the fingertip-sphere test.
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


def _supported_by(model, joint_id: int, joints: set) -> bool:
    """Whether ``joint_id`` is one of ``joints`` or moves with one of them (a descendant)."""
    while joint_id > 0:
        if joint_id in joints:
            return True
        joint_id = model.parents[joint_id]
    return False


def _clear_sensors(hand, q, checker: _CollisionChecker):
    """Move sensing fingers that hit the object to a collision-free pose; the new q, or None."""
    q = np.array(q, dtype=float)
    for name, geometries in checker.sensor_geometries.items():
        if not geometries or not checker.colliding_links(q, only=geometries):
            continue
        dofs = hand.finger_dofs(name)
        grids = [np.linspace(hand.lower[d], hand.upper[d], 9) for d in dofs]
        current = q[dofs].copy()
        # Poses nearest the current one first, so a sensor moves as little as it must.
        poses = sorted(itertools.product(*grids), key=lambda p: float(np.abs(np.subtract(p, current)).sum()))
        for pose in poses:
            q[dofs] = pose
            if not checker.colliding_links(q, only=geometries):
                break
        else:
            return None
    return q


def _tip_penetration(mesh, pose, tips, radii) -> np.ndarray:
    """How deep each fingertip sphere ``(3,)`` sinks into the placed mesh, metres (>= 0)."""
    import trimesh

    local = (np.asarray(tips) - pose[:3, 3]) @ pose[:3, :3]
    signed = trimesh.proximity.signed_distance(mesh, local)  # positive inside
    return np.maximum(0.0, signed + np.asarray(radii))


# ---------------------------------------------------------------------------------------------
# The planner.


def plan(
    hand,
    mesh,
    mass: float = 0.1,
    method: str = "incircle",
    use_vision: bool = True,
    n_candidates: int = 5000,
    seed: int = 0,
    mu: float = 0.6,
    gravity=(0.0, 0.0, -9.81),
    max_grasps: int = 5,
    max_evaluations: int = 60,
    n_placements: int = 8,
    noise_px: float = 0.2,
    method_options: dict | None = None,
    progress: bool = False,
) -> PlanResult:
    """Plan grasps of ``mesh`` with the grasping fingers of ``hand``.

    Parameters
    ----------
    hand : Hand
        A hand from :func:`graspopt.load_hand` or :meth:`Hand.from_urdf`; its first three grasping
        fingers make the contacts. Vision needs sensing fingers ``"eye"`` and ``"laser"``.
    mesh : trimesh.Trimesh or str
        The object, in its own frame (metres), or a name/path for :func:`graspopt.load_object`.
    mass : float
        Object mass, kg, at the mesh's centre of mass (``mesh.center_mass``).
    method : {"incircle", "socp"}
        The force method (see :func:`graspopt.solve`).
    use_vision : bool
        Measure the contact normals with the simulated cross-laser sensor; otherwise use the
        normal of the face each contact lies on.
    n_candidates : int
        Contact triples generated and pruned in one batch (over all placements).
    seed : int
        Seed of every random choice (surface samples, triples, sensor noise).
    mu : float
        Friction coefficient at every contact.
    gravity : (3,) float
        Gravity in the hand frame, m/s^2.
    max_grasps, max_evaluations : int
        Stop after this many grasps are found or this many candidates are fully evaluated.
    n_placements : int
        Object orientations tried (centre of mass at the workspace centre).
    noise_px : float
        Stripe-centre noise of the sensor, pixels.
    method_options : dict, optional
        Passed to :func:`graspopt.solve`.
    progress : bool
        Show a progress bar (tqdm) over the candidate evaluations.

    Returns
    -------
    PlanResult
        A sequence of :class:`Grasp`, best first; empty with ``.reason`` when none is feasible.
    """
    import time

    from .incircle import incircle_grasp_batch
    from .objects import load_object

    if method not in PLAN_METHODS:
        raise GraspError(f"unknown planning method {method!r}; valid: {PLAN_METHODS}")
    if not (math.isfinite(mass) and mass > 0):
        raise GraspError(f"mass must be finite and > 0, got {mass}")
    if not (math.isfinite(mu) and mu > 0):
        raise GraspError(f"mu must be finite and > 0, got {mu}")
    if n_candidates < 1 or max_grasps < 1:
        raise GraspError("n_candidates and max_grasps must be >= 1")
    gravity = np.asarray(gravity, dtype=float)
    if gravity.shape != (3,) or not np.isfinite(gravity).all():
        raise GraspError(f"gravity must be a finite (3,) vector, got {gravity!r}")
    if isinstance(mesh, str):
        mesh = load_object(mesh)
    if len(hand.grasping_fingers) < 3:
        raise GraspError(f"hand {hand.name!r} has {len(hand.grasping_fingers)} grasping fingers; need 3")
    if use_vision and not {"eye", "laser"} <= set(hand.sensors):
        raise GraspError(
            f"use_vision needs sensing fingers 'eye' and 'laser'; hand {hand.name!r} has "
            f"{sorted(hand.sensors)}: pass use_vision=False"
        )
    rng = np.random.default_rng(seed)
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    ws = _workspace(hand)
    timings["workspace"] = time.perf_counter() - t0
    rejections: Counter = Counter()

    size_reason = _size_check(mesh, ws, hand)
    if size_reason:
        return PlanResult([], size_reason, rejections, {"timings": timings})

    # Candidates over all placements, pruned in one batch.
    t0 = time.perf_counter()
    poses = _placements(mesh, ws, n_placements)
    per_pose = max(1, n_candidates // len(poses))
    batches, last_reason = [], None
    # The placed meshes are made once: each one carries its own ray-casting scene.
    placed_meshes = [mesh.copy().apply_transform(pose) for pose in poses] if use_vision else None
    for k, pose in enumerate(poses):
        placed = placed_meshes[k] if use_vision else None
        P, A, S, why = _candidate_triples(mesh, pose, ws, hand, per_pose, max(1500, per_pose // 2), rng,
                                       placed)
        if P is None:
            last_reason = why
            rejections[f"placement: {why}"] += 1
            continue
        batches.append((k, P, A, S))
    if not batches:
        return PlanResult([], last_reason, rejections, {"timings": timings})
    pose_of = np.concatenate([np.full(len(b[1]), b[0]) for b in batches])
    P = np.concatenate([b[1] for b in batches])
    A = np.concatenate([b[2] for b in batches])
    S = np.concatenate([b[3] for b in batches])
    batch = incircle_grasp_batch(P, A, mu)
    # Rank by the worst angular margin of the incircle forces; infeasible triples (kept for the
    # SOCP, whose forces are not tied to the incircle) sort after every feasible one.
    margin = angular_margin(batch.internal, A, mu).min(axis=1)
    margin[~batch.feasible] -= 2 * math.pi
    # Best first within each placement, the placements taken in turn, so that one placement
    # whose best candidates fail does not use up the evaluation budget.
    order = np.lexsort((-margin, _rank_within(pose_of, margin)))
    if method == "incircle":
        order = order[batch.feasible[order]]
    timings["candidates"] = time.perf_counter() - t0
    stats = {
        "candidates": len(P),
        "incircle_feasible": int(batch.feasible.sum()),
        "placements": len(poses),
        "timings": timings,
    }
    if order.size == 0:
        return PlanResult([], "no candidate triple admits an incircle grasp with the mesh normals",
                          rejections, stats)

    options = dict(method_options or {})
    if method == "socp":
        options.setdefault("objective", _SOCP_OBJECTIVE)
    evaluator = _Evaluator(hand, mesh, poses, placed_meshes, ws, mass, gravity, mu, method, options,
                           noise_px, rng)
    grasps: list[Grasp] = []
    evaluated = 0
    t0 = time.perf_counter()
    candidates = order[:max_evaluations]
    iterator = candidates
    if progress:
        from tqdm.auto import tqdm

        iterator = tqdm(candidates, desc=f"planning ({method})", unit="candidate")
    for b in iterator:
        if len(grasps) >= max_grasps:
            break
        evaluated += 1
        grasp, why = evaluator.evaluate(int(pose_of[b]), P[b], A[b], S[b])
        if grasp is None:
            rejections[why] += 1
        else:
            grasps.append(grasp)
    timings["evaluation"] = time.perf_counter() - t0
    stats["evaluated"] = evaluated
    grasps.sort(key=lambda g: g.score, reverse=True)
    reason = None
    if not grasps:
        top = "; ".join(f"{why} ({count})" for why, count in rejections.most_common(3))
        reason = (
            f"none of {evaluated} evaluated candidates passed; the commonest rejections: {top}"
            if top
            else "no candidate was evaluated"
        )
    return PlanResult(grasps, reason, rejections, stats)


class _Evaluator:
    """The expensive checks of one candidate triple, cheapest first.

    Model-based checks with the mesh's normals come before the sensor is aimed, since aiming and
    measuring cost far more than IK, a collision query or a force solve: a candidate that fails
    with the mesh normals is dropped unmeasured. Each contact point is measured once per
    placement and the measurement reused by every triple that shares it.
    """

    def __init__(self, hand, mesh, poses, placed_meshes, ws, mass, gravity, mu, method, options,
                 noise_px, rng):
        from . import metrics
        from .incircle import incircle_grasp
        from .problem import GraspProblem
        from .solvers import solve

        self._metrics, self._incircle_grasp = metrics, incircle_grasp
        self._problem, self._solve = GraspProblem, solve
        self.hand, self.mesh, self.poses, self.placed_meshes, self.ws = hand, mesh, poses, placed_meshes, ws
        self.mass, self.gravity, self.mu = mass, gravity, mu
        self.method, self.options = method, options
        self.noise_px, self.rng = noise_px, rng
        self.radii = [hand.fingers[f].tip_radius for f in ws.fingers]
        self._checkers: dict[int, _CollisionChecker] = {}
        self._measured: dict[tuple, object] = {}

    def _checker(self, k: int) -> _CollisionChecker:
        if k not in self._checkers:
            self._checkers[k] = _CollisionChecker(self.hand, self.mesh, self.poses[k], self.ws.fingers)
        return self._checkers[k]

    def _wrench(self, k: int):
        pose = self.poses[k]
        com = pose[:3, :3] @ np.asarray(self.mesh.center_mass, dtype=float) + pose[:3, 3]
        weight = self.mass * self.gravity
        return com, np.concatenate([weight, np.cross(com, weight)])

    def _place(self, k: int, points, normals, q0=None):
        """IK, sensing fingers parked clear, collision and fingertip checks: (q, None) or (None, why)."""
        hand = self.hand
        q, ok, _ = hand.solve_ik(points, normals, q0=q0)
        if not ok:
            return None, "fingertip IK failed"
        checker = self._checker(k)
        q = _clear_sensors(hand, q, checker)
        if q is None:
            return None, "collision: no sensing-finger pose clears the object"
        hits = checker.colliding_links(q)
        if hits:
            return None, f"collision: {hits[0]}"
        tips = hand.fingertip_positions(q)[: len(self.radii)]
        if _tip_penetration(self.mesh, self.poses[k], tips, self.radii).max() > _TIP_PENETRATION_TOL:
            return None, "fingertip sinks into the object"
        return q, None

    def _forces(self, q, contacts, wrench):
        problem = self._problem(contacts, wrench, hand=self.hand, q=q)
        solution = self._solve(problem, self.method, **self.options)
        if not solution.feasible:
            return None, f"{self.method}: {solution.reason or solution.status}"
        return solution, None

    def _measure(self, k: int, q, points):
        """The sensor's measurement of each contact: (measurements, q with the sensors, None) or why."""
        from .vision import aim_sensors, measure_with_hand

        placed = self.placed_meshes[k]
        q_sense = np.array(q, dtype=float)
        measurements = []
        for i, target in enumerate(points):
            key = (k, *np.round(target, 12))
            cached = self._measured.get(key)
            if cached is None:
                q_sense, ok, why = aim_sensors(self.hand, target, mesh=placed, q0=q_sense)
                if ok:
                    m = measure_with_hand(self.hand, q_sense, placed, noise_px=self.noise_px, rng=self.rng)
                    why = m.reason
                cached = self._measured[key] = (
                    (m, q_sense.copy()) if ok and m.valid else f"vision at contact {i}: {why}"
                )
            if isinstance(cached, str):
                return None, None, cached
            measurements.append(cached[0])
            q_sense = cached[1]
        return tuple(measurements), q_sense, None

    def evaluate(self, k: int, points, true_normals, samples):
        """A verified :class:`Grasp` for the candidate, or (None, why it was rejected).

        ``samples`` (3,) index the workspace postures nearest each fingertip target: IK starts
        there, on the branch (elbow, twist) that reaches the target with the tip facing it.
        """
        hand, mu = self.hand, self.mu
        com, wrench = self._wrench(k)
        q0 = hand.neutral()
        for name, sample in zip(self.ws.fingers, samples, strict=True):
            idx = hand.finger_dofs(name)
            q0[idx] = self.ws.configs[sample, idx]
        q, why = self._place(k, points, true_normals, q0=q0)
        if why:
            return None, why
        measurements = None
        used_points, used_normals = points, true_normals
        if self.placed_meshes is not None:
            # The plan with the mesh's normals must work before the sensor is aimed.
            _, why = self._forces(q, Contacts(points, true_normals, mu), wrench)
            if why:
                return None, why
            measurements, q_sense, why = self._measure(k, q, points)
            if why:
                return None, why
            used_points = np.array([m.point for m in measurements])
            used_normals = np.array([m.normal for m in measurements])
            q, why = self._place(k, used_points, used_normals, q0=_merge_sensing(hand, q, q_sense))
            if why:
                return None, f"{why} at the measured contacts"
        contacts = Contacts(used_points, used_normals, mu)
        solution, why = self._forces(q, contacts, wrench)
        if why:
            return None, why
        metrics = self._metrics
        reference = self._incircle_grasp(contacts)
        interval = solution.interval
        if interval is None:
            interval = hand.intensity_interval(q, contacts.points, reference.forces(wrench, 0.0),
                                               reference.internal, contacts.normals, contacts.mu)
        grasp_metrics = {
            "friction_margin": float(contacts.friction_margin(solution.forces).min()),
            "angular_margin": float(contacts.angular_margin(solution.forces).min()),
            "torque_margin": metrics.torque_margin(solution.torques, hand.torque_limits),
            "intensity_interval": interval.as_dict(),
            "weight_multiple": metrics.weight_multiple(
                contacts, self.mass, com, gravity=float(np.linalg.norm(self.gravity)), hand=hand, q=q
            ),
            "ferrari_canny": metrics.ferrari_canny(contacts, origin=com),
            "normal_error_deg": _angles_deg(used_normals, true_normals),
        }
        grasp = Grasp(
            object_pose=self.poses[k],
            q=q,
            contacts=contacts,
            true_normals=true_normals,
            forces=solution.forces,
            torques=solution.torques,
            intensity=solution.intensity,
            metrics=grasp_metrics,
            method=self.method,
            solution=solution,
            measurements=measurements,
        )
        return grasp, None


def _rank_within(groups: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Rank (0 = best, by descending score) of each entry within its group."""
    order = np.lexsort((-score, groups))
    ranks = np.empty(len(order), dtype=int)
    start = 0
    sorted_groups = groups[order]
    for end in [*np.flatnonzero(np.diff(sorted_groups)).tolist(), len(order) - 1]:
        ranks[order[start : end + 1]] = np.arange(end + 1 - start)
        start = end + 1
    return ranks


def _angles_deg(a, b) -> list[float]:
    cos = np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)
    return np.degrees(np.arccos(cos)).tolist()


def _size_check(mesh, ws: _Workspace, hand) -> str | None:
    """Why the object cannot be grasped by this hand at all, judged by its size, or None."""
    extents = np.sort(np.asarray(mesh.bounding_box_oriented.primitive.extents, dtype=float))
    rho = max(hand.fingers[f].tip_radius for f in ws.fingers)
    if extents[0] > ws.span:
        return (
            f"object too large: its smallest width {extents[0] * 1e3:.0f} mm exceeds the "
            f"{ws.span * 1e3:.0f} mm the fingertips of {hand.name!r} span"
        )
    if extents[-1] < 2 * rho + _TIP_CLEARANCE:
        return (
            f"object too small: {extents[-1] * 1e3:.1f} mm across, less than the "
            f"{(2 * rho + _TIP_CLEARANCE) * 1e3:.0f} mm two fingertips need"
        )
    return None


def _merge_sensing(hand, q_grasp, q_sensing):
    """Grasping-finger joints from ``q_grasp``, sensing-finger joints from ``q_sensing``."""
    q = np.array(q_grasp, dtype=float)
    for name in hand.sensors:
        idx = hand.finger_dofs(name)
        q[idx] = q_sensing[idx]
    return q
