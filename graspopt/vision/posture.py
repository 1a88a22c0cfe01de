"""Posture of a grasped object from cross-laser measurements (section 4, Fig. 7).

Measured points ``p_i`` (hand frame) lie on the object surface at its unknown pose ``T`` (object to
hand, (4, 4)). Point-to-plane ICP finds the ``T`` that puts them back on the known mesh: with the
current estimate, ``x_i = T^-1 p_i`` in the object frame, ``c_i`` its closest point on the mesh and
``m_i`` that face's outward normal, one Gauss-Newton step solves

.. math::  \\min_{\\omega, t} \\sum_i \\big( m_i \\cdot (x_i - c_i) + ((x_i - \\bar x) \\times m_i)
           \\cdot \\omega + m_i \\cdot t \\big)^2

and moves the points by the rotation ``exp([omega]x)`` about their centroid ``x_bar`` and ``t``.
Measured normals (inward) reject correspondences whose face disagrees with them.

Edge points ``e_j`` (where a stripe leaves a face at a crease, :mod:`graspopt.vision.edges`) lie on
the mesh's creases: each is matched to its nearest crease segment, of direction ``d_j``, and adds
the point-to-line residuals ``n \\cdot (y_j - c_j)`` for the two unit vectors ``n`` across it
(orthogonal to ``d_j``), rows of the same form as a plane's. They fix the pose across an edge that
no measured face constrains (a box held with its top and bottom faces unlit: its height).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._validate import as_count, as_flag, as_float_array, as_hand, as_real, as_vector, unit_rows
from ..collision import sensing_clashes
from ..errors import GraspError
from ..objects import check_mesh
from .camera import Camera, as_camera, as_pose, look_at
from .cross import CrossMeasurement, measure_cross
from .edges import crease_segments, nearest_on_segments, stripe_ends_with_hand

# Budgets on the ICP's iterations (each one a nearest-point query of every point) and on a ring
# scan's rigs (each one a simulated measurement).
_MAX_ICP_ITERATIONS = 10_000
_MAX_RING_RIGS = 10_000


@dataclass(frozen=True)
class PoseEstimate:
    """Result of :func:`estimate_pose`.

    Attributes
    ----------
    pose : (4, 4) float
        Estimated object pose (object frame to the points' frame).
    rms : float
        RMS distance of the used points to the posed mesh surface, metres.
    iterations : int
    converged : bool
        The last step moved less than the tolerances.
    rank : int
        Number of pose directions (of 6) the points constrain at the solution; below 6 the pose is
        not determined along the others (e.g. a sphere's rotation), which keep their initial values.
    n_used : int
        Points whose correspondence was kept.
    free_directions : (6 - rank, 6) float
        The pose directions the points leave free, at the solution, in the points' frame: unit
        rows ``(omega, t)`` of a rotation about the points' centroid (scaled by their RMS spread)
        and a translation; e.g. ``(0, 0, 0, 0, 0, 1)`` when nothing fixes the height.
    n_edges : int
        Edge points matched to a crease (each two residuals).
    """

    pose: np.ndarray
    rms: float
    iterations: int
    converged: bool
    rank: int
    n_used: int
    free_directions: np.ndarray = field(default_factory=lambda: np.empty((0, 6)))
    n_edges: int = 0


def _rotation(omega: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation matrix ``exp([omega]x)``."""
    angle = np.linalg.norm(omega)
    if angle < 1e-15:
        return np.eye(3)
    k = omega / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def estimate_pose(
    mesh,
    points,
    normals=None,
    initial=None,
    *,
    max_iterations: int = 50,
    tol_translation: float = 1e-9,
    tol_rotation: float = 1e-9,
    max_normal_angle_deg: float = 45.0,
    max_distance: float | None = None,
    rank_tol: float = 1e-4,
    edges=None,
    crease_deg: float = 20.0,
) -> PoseEstimate:
    """Estimate an object's pose from surface points by point-to-plane ICP.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object in its own frame.
    points : (n, 3) float
        Measured surface points in the hand frame (n >= 6).
    normals : (n, 3) float, optional
        Measured inward normals; correspondences whose face normal is more than
        ``max_normal_angle_deg`` away are dropped.
    initial : (4, 4) float, optional
        Starting pose (the expected one); identity by default. ICP converges to the nearest local
        optimum, so it must be within the object's basin (a few mm, some degrees).
    max_iterations : int
    tol_translation, tol_rotation : float
        Convergence when a step moves less than these (metres, radians).
    max_normal_angle_deg : float
    max_distance : float, optional
        Drop correspondences farther than this from the mesh (metres).
    rank_tol : float
        A pose direction counts as constrained when its eigenvalue of ``J^T J`` (rotations scaled by
        the points' RMS spread) exceeds ``rank_tol`` times the largest; the others are left alone.
    edges : (k, 3) float, optional
        Measured points on the object's creases (hand frame,
        :func:`graspopt.vision.stripe_ends`), matched to the nearest crease (point-to-line); those
        farther than ``max_distance`` are dropped.
    crease_deg : float
        The mesh edges that are creases: a dihedral angle above this, degrees.

    Returns
    -------
    PoseEstimate
    """
    check_mesh(mesh)
    p, nrm, e = _checked_points(points, normals, edges)
    crease_deg = as_real(crease_deg, "crease_deg", low=0.0, high=180.0)
    segments = crease_segments(mesh, crease_deg) if len(e) else None
    if len(e) and not len(segments):
        raise GraspError(f"edges given, but the mesh has no crease sharper than {crease_deg} deg")
    T = np.eye(4) if initial is None else as_pose(initial, "initial").copy()
    max_iterations = as_count(max_iterations, "max_iterations", low=1, high=_MAX_ICP_ITERATIONS)
    cos_limit = np.cos(np.radians(max_normal_angle_deg))
    face_normals = np.asarray(mesh.face_normals)

    def correspondences(T):
        x = (p - T[:3, 3]) @ T[:3, :3]
        closest, dist, faces = mesh.nearest.on_surface(x)
        m = face_normals[faces]
        keep = np.ones(len(p), dtype=bool)
        if nrm is not None:
            keep &= -np.einsum("ij,ij->i", nrm @ T[:3, :3], m) >= cos_limit
        if max_distance is not None:
            keep &= dist <= max_distance
        return x[keep], closest[keep], m[keep], dist[keep]

    def edge_rows(T):
        """Object-frame edge points, their closest crease points and the two normals across it."""
        y = (e - T[:3, 3]) @ T[:3, :3]
        if not len(y):
            return y, y, np.empty((0, 2, 3))
        closest, dist, index = nearest_on_segments(y, segments)
        keep = dist <= max_distance if max_distance is not None else np.ones(len(y), dtype=bool)
        return y[keep], closest[keep], _across(segments[index[keep]])

    converged, rank, iterations, free = False, 0, 0, np.empty((0, 6))  # free: object frame until the end
    for iterations in range(1, max_iterations + 1):  # noqa: B007 (the count is reported)
        x, closest, m, _ = correspondences(T)
        if len(x) < 6:
            break
        y, on_crease, across = edge_rows(T)
        # Each edge point counts twice, once per direction across its crease, as a plane's point.
        x_all = np.concatenate([x, np.repeat(y, 2, axis=0)])
        m_all = np.concatenate([m, across.reshape(-1, 3)])
        c_all = np.concatenate([closest, np.repeat(on_crease, 2, axis=0)])
        D, rank, free, omega, t = _step(x_all, m_all, c_all, rank_tol)
        T = T @ np.linalg.inv(D)
        if np.linalg.norm(t) < tol_translation and np.linalg.norm(omega) < tol_rotation:
            converged = True
            break
    x, closest, _, dist = correspondences(T)
    rms = float(np.sqrt(np.mean(dist**2))) if len(dist) else np.inf
    free = np.hstack([free[:, :3] @ T[:3, :3].T, free[:, 3:] @ T[:3, :3].T])
    return PoseEstimate(T, rms, iterations, converged, rank, len(x), free, len(edge_rows(T)[0]))


def _step(x, m, closest, rank_tol):
    """One Gauss-Newton step of point-to-plane ICP on the object-frame points ``x`` (n, 3), their
    planes' points ``closest`` and unit normals ``m``.

    Returns the move ``D`` (4, 4) of the points (``T^-1 <- D T^-1``), the rank, the free directions
    (object frame), and the step's rotation and translation.
    """
    centre = x.mean(axis=0)
    length = max(np.sqrt(np.mean(np.sum((x - centre) ** 2, axis=1))), 1e-9)
    # Rotation columns scaled by the points' spread, so rank and damping compare like with like.
    J = np.column_stack([np.cross(x - centre, m) / length, m])
    r = np.einsum("ij,ij->i", m, x - closest)
    # Gauss-Newton step restricted to the directions the points constrain: a symmetric object's
    # free directions (a cylinder's spin) keep their initial value instead of drifting.
    eig, V = np.linalg.eigh(J.T @ J)
    constrained = eig > rank_tol * max(eig.max(), 1e-300)
    free = V[:, ~constrained].T
    step = -V[:, constrained] @ ((V[:, constrained].T @ (J.T @ r)) / eig[constrained])
    omega, t = step[:3] / length, step[3:]
    R = _rotation(omega)
    # x' = R (x - centre) + centre + t applied in the object frame.
    D = np.eye(4)
    D[:3, :3] = R
    D[:3, 3] = centre + t - R @ centre
    return D, int(np.count_nonzero(constrained)), free, omega, t


def _checked_points(points, normals, edges):
    """``estimate_pose``'s points (n, 3), unit normals (n, 3) or None, and edge points (k, 3), checked."""
    p = as_float_array(points, "points")
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 6 or not np.all(np.isfinite(p)):
        raise GraspError(f"points must be finite with shape (n >= 6, 3), got {p.shape}")
    nrm = None
    if normals is not None:
        nrm = as_float_array(normals, "normals")
        if nrm.shape != p.shape or not np.all(np.isfinite(nrm)):
            raise GraspError(f"normals must be finite with the shape of points {p.shape}, got {nrm.shape}")
        nrm, lengths = unit_rows(nrm)
        if (lengths == 0).any():
            raise GraspError(f"normals[{int(np.argmin(lengths))}] is zero")
    e = np.empty((0, 3)) if edges is None else as_float_array(edges, "edges")
    if e.ndim != 2 or e.shape[1] != 3 or not np.all(np.isfinite(e)):
        raise GraspError(f"edges must be finite with shape (k, 3), got {e.shape}")
    return p, nrm, e


def _across(segments: np.ndarray) -> np.ndarray:
    """Two unit vectors (k, 2, 3) orthogonal to each segment (k, 2, 3) and to each other."""
    d = segments[:, 1] - segments[:, 0]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # Any vector not along d: the coordinate axis least aligned with it.
    helper = np.eye(3)[np.argmin(np.abs(d), axis=1)]
    first = np.cross(d, helper)
    first /= np.linalg.norm(first, axis=1, keepdims=True)
    return np.stack([first, np.cross(d, first)], axis=1)


def pose_error(estimated, true) -> tuple[float, float]:
    """Translation (metres) and rotation (radians) between two object poses (4, 4)."""
    A, B = as_pose(estimated, "estimated"), as_pose(true, "true")
    cos_angle = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return float(np.linalg.norm(A[:3, 3] - B[:3, 3])), float(np.arccos(np.clip(cos_angle, -1.0, 1.0)))


def ring_scan(
    mesh,
    center=(0.0, 0.0, 0.0),
    distance: float = 0.1,
    elevations_deg=(-40.0, 0.0, 40.0),
    n_azimuth: int = 12,
    baseline: float = 0.05,
    aim_offsets=(0.0, 0.01),
    camera: Camera | None = None,
    noise_px: float = 0.0,
    rng=None,
) -> list[CrossMeasurement]:
    """Measure an object from a ring of free-standing laser/camera rigs around ``center``.

    The stand-in for the hand's ring-gear sweep when the poses are given directly: at each
    azimuth (``n_azimuth`` around the z axis) and elevation, a laser ``distance`` from ``center``
    aims at ``center`` displaced by each of ``aim_offsets`` (metres, sideways), with the camera
    ``baseline`` from it (see :func:`rig_poses`).

    Returns
    -------
    list of CrossMeasurement
        Every measurement, valid or not, in the order taken.
    """
    center = as_vector(center, "center", 3)
    distance = as_real(distance, "distance", low=0.0, low_open=True)
    baseline = as_real(baseline, "baseline", low=0.0, low_open=True)
    n_azimuth = as_count(n_azimuth, "n_azimuth", low=1, high=_MAX_RING_RIGS)
    elevations_deg = as_float_array(elevations_deg, "elevations_deg")
    aim_offsets = as_float_array(aim_offsets, "aim_offsets")
    for name, values in (("elevations_deg", elevations_deg), ("aim_offsets", aim_offsets)):
        if values.ndim != 1 or not np.isfinite(values).all():
            raise GraspError(f"{name} must be a finite 1-D sequence of numbers, got {values.tolist()}")
    if n_azimuth * elevations_deg.size * aim_offsets.size > _MAX_RING_RIGS:
        raise GraspError(f"ring_scan: at most {_MAX_RING_RIGS} rigs (azimuths x elevations x offsets)")
    gen = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    out = []
    for elev in np.radians(np.asarray(elevations_deg, dtype=float)):
        for az in np.linspace(0.0, 2 * np.pi, n_azimuth, endpoint=False):
            outward = np.array([np.cos(elev) * np.cos(az), np.cos(elev) * np.sin(az), np.sin(elev)])
            sideways = np.array([-np.sin(az), np.cos(az), 0.0])
            for offset in aim_offsets:
                target = center + offset * sideways
                laser = look_at(center + distance * outward, target)
                diagonal = (laser[:3, 0] + laser[:3, 1]) / np.sqrt(2.0)
                cam = look_at(laser[:3, 3] + baseline * diagonal, target)
                out.append(measure_cross(mesh, laser, cam, camera=camera, noise_px=noise_px, rng=gen))
    return out


def _laser_grid(hand, laser_dofs, ring_angles, bends):
    """:func:`scan_with_hand`'s laser ring angles and bends ``(k,)`` each: the given ones checked, else
    24 ring angles over the ring's range and 7 bends around the one at which the laser looks at the
    grasp region."""
    lo, hi = np.asarray(hand.lower)[laser_dofs], np.asarray(hand.upper)[laser_dofs]
    if ring_angles is None:
        ring_angles = np.linspace(lo[0], hi[0], 24, endpoint=not hi[0] - lo[0] >= 2 * np.pi - 1e-9)
    if bends is None:
        bends = np.clip(hand.neutral()[laser_dofs[1]] + np.linspace(-0.3, 0.9, 7), lo[1], hi[1])
    return as_vector(ring_angles, "ring_angles"), as_vector(bends, "bends")


def scan_with_hand(
    hand,
    mesh,
    ring_angles=None,
    bends=None,
    q0=None,
    camera: Camera | None = None,
    noise_px: float | None = None,
    rng=None,
    min_triangulation_deg: float = 10.0,
    margin_px: float = 20.0,
    grazing_deg: float = 75.0,
    *,
    errors=None,
    self_occlusion: bool = True,
) -> list[tuple[np.ndarray, CrossMeasurement]]:
    """Scan a held object by sweeping the laser finger around the hand (Fig. 7).

    The laser finger's ring-gear joint runs through ``ring_angles`` and its bend through ``bends``;
    at each posture whose beam meets the object, the eyed finger is placed (its joint grid, as in
    :func:`aim_sensors`) where it sees the lit spot from the spot's side of the surface with the
    largest angle to both light planes, and the cross is measured through the hand's kinematics
    (:func:`graspopt.vision.measure_with_hand`: the error model, the hand's links at ``q0``
    occluding).

    Parameters
    ----------
    hand : graspopt.Hand
    mesh : trimesh.Trimesh
        The object in the hand frame (its true pose, which the scan is to recover).
    ring_angles, bends : (k,) float, optional
        Laser-finger joint values; by default 24 ring angles over the joint range and 7 bends
        from 0.3 rad below to 0.9 rad above ``q0``'s.
    q0 : (nq,) float, optional
        Configuration of the other joints (the grasp); ``hand.neutral()`` by default.
    camera : Camera, optional
    noise_px : float, optional
        Shorthand for ``errors.stripe_px``.
    rng : numpy.random.Generator or int, optional
    min_triangulation_deg, margin_px, grazing_deg : float
        As in :func:`aim_sensors`.
    errors : SensorErrors, optional
        The error model; :class:`SensorErrors`'s defaults when omitted.
    self_occlusion : bool
        The hand's links block the light and the view.

    Returns
    -------
    list of (q, CrossMeasurement)
        One entry per laser posture whose beam hit the object and for which some camera posture
        sees the spot; invalid measurements included.
    """
    from .aiming import grid_poses, view_scores
    from .cross import measure_with_hand, sensor_frames
    from .rays import ray_caster

    camera = as_camera(camera)
    q0 = hand.neutral() if q0 is None else hand.check_q(q0)
    gen = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    laser_dofs, eye_dofs = np.asarray(hand.finger_dofs("laser")), np.asarray(hand.finger_dofs("eye"))
    ring_angles, bends = _laser_grid(hand, laser_dofs, ring_angles, bends)
    laser_frame, camera_frame = sensor_frames(hand)
    caster = ray_caster(mesh)
    eye_values, eye_poses = grid_poses(hand, camera_frame, eye_dofs, (72, 19))
    face_normals = np.asarray(mesh.face_normals)
    out = []
    for ring in ring_angles:
        for bend in bends:
            q = q0.copy()
            q[laser_dofs[:2]] = ring, bend
            if sensing_clashes(hand, q, "laser", other_sensors=False):
                continue  # the laser finger cannot pass through a grasping finger
            T_L = hand.frame_pose(q, laser_frame)
            spot, _, face = caster.first_hits(T_L[None, :3, 3], T_L[None, :3, 2], faces=True)
            if not np.isfinite(spot[0, 0]):
                continue
            outward = face_normals[face[0]]
            score, why = view_scores(
                T_L, eye_poses, spot[0], camera, margin_px, min_triangulation_deg, -outward, grazing_deg
            )
            if why or not _place_eye(hand, q, eye_dofs, eye_values, score):
                continue
            meas = measure_with_hand(
                hand,
                q,
                mesh,
                noise_px=noise_px,
                rng=gen,
                camera=camera,
                errors=errors,
                self_occlusion=self_occlusion,
                grazing_deg=grazing_deg,
            )
            out.append((q, meas))
    return out


# The default scan of measure_posture: ring angles and bends of the laser finger.
_SCAN_RINGS, _SCAN_BENDS = 32, 19


@dataclass(frozen=True)
class PostureResult:
    """What :func:`measure_posture` found.

    Attributes
    ----------
    pose : (4, 4) float
        The measured object pose (object frame to hand frame).
    error : (float, float) or None
        Translation (metres) and rotation (radians) from the true pose, when it was given.
    estimate : PoseEstimate
        The ICP result (its ``rank`` below 6 means a symmetry the points cannot fix).
    n_scanned, n_valid : int
        Scan postures measured, and measurements valid.
    contacts : graspopt.Contacts
        Where the fingertips touch the object at its measured pose (hand frame).
    solution : ForceSolution
        The grasp's force method re-solved at those contacts under the object's weight.
    """

    pose: np.ndarray
    error: tuple | None
    estimate: PoseEstimate
    n_scanned: int
    n_valid: int
    contacts: object
    solution: object

    @property
    def holds(self) -> bool:
        """The re-solved grasp balances the weight within the friction cones and torque limits."""
        return bool(self.solution.feasible)

    def summary(self) -> str:
        """One line: the points used, the posture error, and whether the grasp still holds."""
        text = f"posture from {self.estimate.n_used} of {self.n_valid} measured points"
        if self.estimate.n_edges:
            text += f" and {self.estimate.n_edges} stripe ends on its edges"
        if self.error is not None:
            t_mm, r_deg = self.error[0] * 1e3, np.degrees(self.error[1])
            text += f": off the true pose by {t_mm:.2f} mm, {r_deg:.2f} deg"
        if self.estimate.rank < 6:
            text += f" ({_free_text(self.estimate.free_directions)} left at the plan's)"
        if self.holds:
            return text + f"; at the measured contacts the grasp holds ({self.solution.method})"
        why = self.solution.reason or self.solution.status
        return text + f"; at the measured contacts the grasp fails: {why}"


def _free_text(free: np.ndarray) -> str:
    """The free directions of a pose estimate in words, e.g. ``"translation along z"``."""
    words = []
    for direction in free:
        turning = np.linalg.norm(direction[:3]) > 0.5
        part, axis = ("rotation", direction[:3]) if turning else ("translation", direction[3:])
        k = int(np.argmax(np.abs(axis)))
        along = "xyz"[k] if abs(axis[k]) > 0.9 * np.linalg.norm(axis) else np.array2string(axis, precision=2)
        words.append(f"{part} {'about' if part == 'rotation' else 'along'} {along}")
    return "the " + " and the ".join(words) + " unobserved"


def _place_eye(hand, q, eye_dofs, eye_values, score, max_tries: int = 12) -> bool:
    """``q``'s eyed-finger joints set, in place, to the best-scoring grid posture (of the first
    ``max_tries``) whose links clear the grasping fingers'; False when none does."""
    for k in np.argsort(-score, kind="stable")[: min(max_tries, int(np.isfinite(score).sum()))]:
        q[eye_dofs[:2]] = eye_values[k]
        if not sensing_clashes(hand, q, "eye", other_sensors=False):
            return True
    return False


def _planned_pose(hand, grasp) -> np.ndarray:
    """The object's planned pose ``(4, 4)`` of a planner's ``grasp``, its ``q`` and contacts checked."""
    if not all(hasattr(grasp, field) for field in ("object_pose", "q", "contacts")):
        raise GraspError(
            f"grasp must be a graspopt.Grasp (an entry of graspopt.plan's result), got {type(grasp).__name__}"
        )
    planned = as_pose(grasp.object_pose, "grasp.object_pose")
    hand.check_q(grasp.q, within_limits=True, name="grasp.q")
    if not hasattr(grasp.contacts, "points"):
        raise GraspError("grasp.contacts must be the grasp's graspopt.Contacts")
    return planned


def measure_posture(
    hand,
    mesh,
    grasp,
    object_pose=None,
    *,
    mass: float = 0.1,
    gravity=(0.0, 0.0, -9.81),
    errors=None,
    rng=None,
    ring_angles=None,
    bends=None,
    edges: bool = True,
) -> PostureResult:
    """Measure a grasped object's posture with the hand's sensing fingers (the paper's Fig. 7).

    With the hand in the grasp's configuration (the grasping fingers on the object, whose links
    occlude), the laser finger sweeps around the object (:func:`scan_with_hand`) and ICP
    (:func:`estimate_pose`, point-to-plane, starting from the planned pose) recovers the pose from
    the measured points and, at each scan posture, the ends of the stripes where they leave a face
    at a crease (:func:`graspopt.vision.stripe_ends_with_hand`; point-to-line). The
    contacts are then where the fingertip spheres touch the object at that pose (the nearest
    surface points to the tip centres, with the inward face normals), and the grasp's force method
    is solved there again under the weight at the measured centre of mass.

    Parameters
    ----------
    hand : graspopt.Hand
    mesh : trimesh.Trimesh
        The object in its own frame.
    grasp : graspopt.Grasp
        The planned grasp (its ``q``, ``object_pose``, ``contacts.mu`` and ``method``).
    object_pose : (4, 4) float, optional
        The object's true pose in the hand frame (e.g. ``HoldResult.settled_pose`` after a MuJoCo
        hold); the planned pose when omitted.
    mass : float
        Object mass, kg.
    gravity : (3,) float
        Hand frame, m/s^2.
    errors : SensorErrors, optional
        The sensor's error model (:class:`SensorErrors`'s defaults when omitted).
    rng : numpy.random.Generator or int, optional
    ring_angles, bends : (k,) float, optional
        The scan's laser postures (:func:`scan_with_hand`); by default 32 ring angles and 19 bends
        from 0.8 rad below to 1.6 rad above the neutral one (about 600 postures, of which a held
        object of 5-9 cm meets 100-200): a thin object's rim, which alone fixes its in-plane
        position, then gets enough points (random/003, 33 mm thick: 0.9 mm worst error over six
        seeded scans with 16 x 13 postures, 0.6 mm with these).
    edges : bool
        Also use the stripes' ends on the object's creases. They fix what no lit face can: the
        paper hand's lasers, level with their bending joints, never light a held box's top or
        bottom face, and its height comes from the ends of the stripes on its sides.

    Returns
    -------
    PostureResult

    Raises
    ------
    GraspError
        Fewer than six valid measurements (nothing to fit).
    """
    as_hand(hand)
    check_mesh(mesh)
    edges = as_flag(edges, "edges")
    mass = as_real(mass, "mass", low=0.0, low_open=True)
    gravity = as_vector(gravity, "gravity", 3)
    planned = _planned_pose(hand, grasp)
    true_pose = planned if object_pose is None else as_pose(object_pose, "object_pose")
    held = mesh.copy()
    held.apply_transform(true_pose)
    ring, bend = hand.finger_dofs("laser")[:2]
    if ring_angles is None:
        lo, hi = hand.lower[ring], hand.upper[ring]
        ring_angles = np.linspace(lo, hi, _SCAN_RINGS, endpoint=hi - lo < 2 * np.pi - 1e-9)
    if bends is None:  # a wide sweep: the held object's faces at every height the laser sees
        sweep = hand.neutral()[bend] + np.linspace(-0.8, 1.6, _SCAN_BENDS)
        bends = np.clip(sweep, hand.lower[bend], hand.upper[bend])
    gen = np.random.default_rng(rng) if not isinstance(rng, np.random.Generator) else rng
    scan = scan_with_hand(hand, held, ring_angles, bends, q0=grasp.q, rng=gen, errors=errors)
    points, normals = measurements_to_arrays(scan)
    if len(points) < 6:
        raise GraspError(
            f"measure_posture: {len(points)} valid measurements of {len(scan)} scan postures; "
            "need 6 to fit a pose"
        )
    ends = None
    if edges:  # after the scan, so that its measurements draw as without the edges
        ends = [stripe_ends_with_hand(hand, q, held, rng=gen, errors=errors) for q, _ in scan]
        ends = np.vstack([np.empty((0, 3)), *ends])
    estimate = estimate_pose(mesh, points, normals, initial=planned, max_distance=0.005, edges=ends)
    pose = estimate.pose
    error = None if object_pose is None else pose_error(pose, true_pose)
    contacts, solution = _resolved(hand, mesh, grasp, pose, mass, gravity)
    n_valid = sum(m.valid for _, m in scan)
    return PostureResult(pose, error, estimate, len(scan), n_valid, contacts, solution)


def _resolved(hand, mesh, grasp, pose, mass, gravity):
    """The grasp's contacts and force solution with the object at ``pose`` (the fingertips stay)."""
    from ..contacts import Contacts
    from ..problem import GraspProblem
    from ..solvers import solve

    measured = mesh.copy()
    measured.apply_transform(pose)
    tips = hand.fingertip_positions(grasp.q)[: len(grasp.contacts.points)]
    closest, _, faces = measured.nearest.on_surface(tips)
    contacts = Contacts(closest, -np.asarray(measured.face_normals)[faces], grasp.contacts.mu)
    com = pose[:3, :3] @ np.asarray(mesh.center_mass, dtype=float) + pose[:3, 3]
    weight = mass * np.asarray(gravity, dtype=float)
    problem = GraspProblem(contacts, np.concatenate([weight, np.cross(com, weight)]), hand=hand, q=grasp.q)
    options = {"objective": "max_margin"} if grasp.method == "socp" else {}
    return contacts, solve(problem, grasp.method, **options)


def measurements_to_arrays(measurements) -> tuple[np.ndarray, np.ndarray]:
    """Points (n, 3) and inward normals (n, 3) of the valid measurements.

    Accepts a list of :class:`CrossMeasurement` or the ``(q, measurement)`` pairs of
    :func:`scan_with_hand`.
    """
    if isinstance(measurements, (str, bytes)) or not hasattr(measurements, "__iter__"):
        raise GraspError(f"measurements must be a list of measurements, not {type(measurements).__name__}")
    taken = [m[1] if isinstance(m, tuple) and len(m) == 2 else m for m in measurements]
    if not all(isinstance(m, CrossMeasurement) for m in taken):
        raise GraspError("measurements must hold CrossMeasurement or (q, CrossMeasurement) pairs")
    valid = [m for m in taken if m.valid]
    if not valid:
        return np.empty((0, 3)), np.empty((0, 3))
    return np.array([m.point for m in valid]), np.array([m.normal for m in valid])
