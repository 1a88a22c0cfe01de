"""Aiming the sensing fingers: the laser's cross centre on a target point, seen by the camera.

Each sensing finger has two joints (a ring-gear rotation about the palm axis and a bend), so it can
point its frame's ``+z`` axis through a target ``p``: two conditions for two unknowns. With the
frame at ``o(theta)`` with axis ``z(theta)``, the residual is the part of ``d = p - o`` off the axis,

.. math::  e(\\theta) = (I - z z^T) d, \\qquad
           \\frac{\\partial e}{\\partial \\theta_j} = -(I - z z^T) \\frac{\\partial o}{\\partial \\theta_j}
           - \\dot z_j (z \\cdot d) - z (\\dot z_j \\cdot d), \\quad \\dot z_j = \\omega_j \\times z,

with ``(v_j, omega_j)`` the columns of the world-aligned frame Jacobian. The solutions are those
with ``e = 0`` and ``z . d > 0`` within the joint limits (:func:`point_finger`). On a pan-tilt finger
(the paper hand's: the axis perpendicular to the bend's and meeting it) they are the closed form's
(:meth:`graspopt.vision.chain.SensorChain.pointing_roots`: at most two, found for many targets at
once); otherwise, and for the closest miss when no root is admissible, Levenberg-Marquardt
clipped to the joint limits (two unknowns: a few iterations, no solver overhead) from several
starts. The laser aims its beam that way; the eyed finger is placed by a search over its joint grid
instead (see :func:`aim_sensors`).
"""

from __future__ import annotations

import weakref

import numpy as np

from .._validate import as_count, as_hand, as_real, as_rows, as_vector
from ..collision import sensing_clashes
from ..errors import GraspError
from ..ik import frame_pose_table, joint_grid, move_tip
from ..proximity import closest_points
from .camera import Camera, as_camera
from .chain import sensor_chain
from .cross import measure_cross, measure_with_hand, sensor_frames
from .rays import ray_caster, rigid_original
from .sensor_errors import SensorErrors, as_sensor_errors


def _axis_residual(hand, q, frame, dofs, target):
    T = hand.frame_pose(q, frame)
    o, z = T[:3, 3], T[:3, 2]
    d = target - o
    e = d - z * (z @ d)
    J = hand.frame_jacobian(q, frame)[:, dofs]
    dz = np.cross(J[3:].T, z).T  # (3, k): omega_j x z
    P = np.eye(3) - np.outer(z, z)
    de = -P @ J[:3] - dz * (z @ d) - np.outer(z, d @ dz)
    return e, de, z @ d


# Largest miss distance (m) of the laser's axis at an accepted pointing (:func:`point_finger`'s ``tol``).
_POINTING_TOL = 1e-7


def point_finger(hand, q0, finger: str, target, n_starts: int = 4, tol: float = _POINTING_TOL):
    """Joint solutions that point a sensing finger's frame ``+z`` axis through ``target``.

    Parameters
    ----------
    hand : graspopt.Hand
    q0 : (nq,) float
        Configuration whose other joints stay fixed.
    finger : str
        ``"laser"`` or ``"eye"`` (a key of ``hand.sensors``).
    target : (3,) float
        Point in the hand frame.
    n_starts : int
        The iterative search's starts besides ``q0``: the best-pointing postures of a (ring, bend)
        grid, at distinct ring angles.
    tol : float
        Largest accepted miss distance of the axis, metres.

    Returns
    -------
    list of (nq,) float
        Distinct solutions within the joint limits with the target in front of the frame: a
        pan-tilt finger's closed-form roots nearest ``q0`` first (the sum of the joints' turns),
        else the iterative search's in the order of its starts.
    float
        The smallest miss distance reached (metres), for the failure message.
    """
    hand = as_hand(hand)
    if finger not in hand.sensors:
        raise GraspError(f"unknown sensing finger {finger!r}; valid: {sorted(hand.sensors)}")
    spec = hand.sensors[finger]
    dofs = np.asarray(hand.finger_dofs(finger))
    if hand.nq != hand.nv:
        raise GraspError("aiming needs a hand whose configuration is its joint angles (nq == nv)")
    lo, hi = np.asarray(hand.lower)[dofs], np.asarray(hand.upper)[dofs]
    # A joint with a full turn of range (a ring gear) is solved unbounded and wrapped back, so a
    # solution at +-pi is not lost at the bound.
    full_turn = hi - lo >= 2 * np.pi - 1e-9
    lo_solve, hi_solve = np.where(full_turn, -np.inf, lo), np.where(full_turn, np.inf, hi)
    target = as_vector(target, "target", 3)
    q = np.array(hand.check_q(q0), dtype=float)

    def with_joints(theta):
        qq = q.copy()
        qq[dofs] = theta
        return qq

    chain = sensor_chain(hand, spec.tip_frame, dofs)
    if chain is not None and chain.pan_tilt:
        roots, admissible, miss = _pointing_solutions(chain, target[None], lo, hi, full_turn, tol)
        found = roots[0, admissible[0]]
        if len(found):
            # Nearest the current posture first (the sum of the joints' turns, a ring's modulo a turn).
            turns = np.where(full_turn, np.angle(np.exp(1j * (found - q[dofs]))), found - q[dofs])
            found = found[np.argsort(np.abs(turns).sum(axis=1), kind="stable")]
            same = _same_angles(found, full_turn)
            kept = [i for i in range(len(found)) if not any(same[i][j] for j in range(i))]
            return [with_joints(theta) for theta in found[kept]], float(miss[0, admissible[0]].min())
        # No root within the limits in front: the iterative search below reports the closest miss.
    if chain is not None:

        def residuals(theta):
            return chain.axis_residuals(theta, target)

    else:

        def residuals(theta):
            rows = [_axis_residual(hand, with_joints(t), spec.tip_frame, dofs, target) for t in theta]
            return tuple(np.array([row[i] for row in rows]) for i in range(3))

    starts = np.vstack([q[dofs], _grid_starts(hand, q, spec.tip_frame, dofs, target, n_starts)])
    x, miss, along = _solve_pointing(residuals, np.clip(starts, lo, hi), lo_solve, hi_solve, tol)
    thetas = np.where(full_turn, lo + np.mod(x - lo, 2 * np.pi), x)
    # z . d again where a ring angle was wrapped by a turn (elsewhere the wrap only rounds it).
    wrapped = np.flatnonzero((np.abs(thetas - x) > 1.0).any(axis=1))
    if len(wrapped):
        along[wrapped] = residuals(thetas[wrapped])[2]
    in_front = along > 0
    best = miss[in_front].min(initial=np.inf)
    found = thetas[(miss <= tol) & in_front]
    same = _same_angles(found, full_turn)
    kept = []
    for i in range(len(found)):
        if not any(same[i][j] for j in kept):
            kept.append(i)
    return [with_joints(theta) for theta in found[kept]], best


def _pointing_solutions(chain, targets, lo, hi, full_turn, tol):
    """A pan-tilt chain's closed-form pointing roots (:meth:`SensorChain.pointing_roots`) at
    ``targets (n, 3)``, wrapped into the joint limits ``lo, hi (2,)`` (a ``full_turn`` joint modulo a
    turn, the other by the turns that bring it nearest the middle of its range).

    Returns
    -------
    roots : (n, 4, 2) float
    admissible : (n, 4) bool
        Within the limits, the target in front of the frame and the axis within ``tol`` of it.
    miss : (n, 4) float
        Distance from each target to the axis at each root (metres; inf where there is no root).
    """
    roots = chain.pointing_roots(targets)
    turn = 2 * np.pi
    turns = np.where(full_turn, np.floor((roots - lo) / turn), np.round((roots - (lo + hi) / 2) / turn))
    roots = roots - turn * turns
    exists = np.isfinite(roots).all(axis=2)
    admissible = exists & ((lo <= roots) & (roots <= hi)).all(axis=2)
    miss = np.full(exists.shape, np.inf)
    if admissible.any():
        rows = np.nonzero(admissible)
        e, _, along = chain.axis_residuals(roots[rows], targets[rows[0]])
        miss[rows] = np.linalg.norm(e, axis=1)
        admissible[rows] = (along > 0) & (miss[rows] <= tol)
    return roots, admissible, miss


def _solve_pointing(residuals, theta, lo, hi, tol, iterations: int = 40):
    """Levenberg-Marquardt on ``e(theta) = 0`` from each start ``theta (s, k)`` at once, within the
    bounds ``lo, hi (k,)`` (damping ``||e||^2``, as in the IK); ``residuals`` gives ``e (s, 3)``, its
    derivative ``(s, 3, k)`` and ``z . d (s,)``. Returns the joint values ``(s, k)``, the misses
    ``||e|| (s,)`` and ``z . d (s,)`` there; a start stops when within ``0.1 tol`` or when its step
    neither moves it nor helps."""
    theta = np.array(theta, dtype=float)
    e, de, along = residuals(theta)
    squared = (e * e).sum(axis=1)
    active = np.ones(len(theta), dtype=bool)
    eye = np.eye(theta.shape[1])
    for _ in range(iterations):
        active &= squared > (0.1 * tol) ** 2
        idx = np.flatnonzero(active)
        if not len(idx):
            break
        rows = slice(None) if len(idx) == len(theta) else idx  # a view while every start is active
        J, e_now, theta_now, squared_now = de[rows], e[rows], theta[rows], squared[rows]
        J_t = J.transpose(0, 2, 1)
        A = J_t @ J + (squared_now + 1e-12)[:, None, None] * eye
        step = _solve_small(A, (J_t @ e_now[..., None])[..., 0])
        trial = np.minimum(np.maximum(theta_now - step, lo), hi)
        e_trial, de_trial, along_trial = residuals(trial)
        squared_trial = (e_trial * e_trial).sum(axis=1)
        stuck = (squared_trial >= squared_now) & (np.abs(trial - theta_now).max(axis=1) < 1e-12)
        active[idx[stuck]] = False
        go = ~stuck
        moved = idx[go]
        theta[moved], e[moved], de[moved] = trial[go], e_trial[go], de_trial[go]
        squared[moved], along[moved] = squared_trial[go], along_trial[go]
    return theta, np.sqrt(squared), along


def _solve_small(A, b):
    """``x (s, k)`` with ``A x = b`` for ``A (s, k, k)`` symmetric positive definite: Cramer's rule for
    two unknowns (a LAPACK call costs more than the arithmetic), else ``numpy.linalg.solve``."""
    if A.shape[1] != 2:
        return np.linalg.solve(A, b[..., None])[..., 0]
    a, c, d = A[:, 0, 0], A[:, 0, 1], A[:, 1, 1]
    x = np.empty_like(b)
    x[:, 0], x[:, 1] = d * b[:, 0] - c * b[:, 1], a * b[:, 1] - c * b[:, 0]
    return x / (a * d - c * c)[:, None]


# Shortest distance from a sensor frame to the surface it measures, metres: the frame is at the
# centre of a housing 16 mm deep, and the housing must stay clear of the surface.
_HOUSING_STANDOFF = 0.015
# Grid starts of the laser's aiming besides the current posture: its beam passes through its bending
# joint, so it reaches a target from the target's side of the palm or across it, often by more than
# one branch; two starts missed a third of the solutions (random 000-007's planned contacts: 64 % of
# them aimed and measured with two, 71 % with four or six).
_LASER_STARTS = 4
# When the hand's links block every aiming, the fingertips are backed off this many times further
# and the aiming tried once more (the fingers open wider before the grasp): 71 % -> 73 % of those
# contacts, 75 % -> 80 % with measure_contact's re-aiming.
_FURTHER = 3.5


def grid_poses(hand, frame: str, dofs, grid, inner: bool = False):
    """The joint values ``(m, 2)`` of a sensing finger's (ring, bend) grid and its frame's poses
    ``(m, 4, 4)`` there, cached per hand, frame and grid (an aiming looks them up many times).

    The poses are :func:`graspopt.ik.frame_pose_table`'s own array (no copy); the cache here saves
    building the grid's values (a Python loop for the inner grid) and the table's key (the values'
    bytes) on every look-up.

    The grid is :func:`graspopt.ik.joint_grid`'s; with ``inner`` its bends leave out the two limits
    (``grid[1]`` bends strictly inside them).
    """
    dofs = np.asarray(dofs)
    lo, hi = np.asarray(hand.lower)[dofs[:2]], np.asarray(hand.upper)[dofs[:2]]
    key = (frame, tuple(int(d) for d in dofs), tuple(grid), bool(inner), lo.tobytes(), hi.tobytes())
    tables = _GRID_POSES.setdefault(hand, {})
    if key not in tables:
        if inner:
            lo_g = np.where(np.isfinite(lo), lo, -np.pi)
            hi_g = np.where(np.isfinite(hi), hi, np.pi)
            rings = np.linspace(lo_g[0], hi_g[0], grid[0], endpoint=hi_g[0] - lo_g[0] < 2 * np.pi - 1e-9)
            bends = np.linspace(lo_g[1], hi_g[1], grid[1] + 2)[1:-1]
            values = np.array([(ring, bend) for ring in rings for bend in bends])
        else:
            values = joint_grid(hand, dofs, grid)
        tables[key] = (values, frame_pose_table(hand, frame, dofs, values))
    return tables[key]


_GRID_POSES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _grid_starts(hand, q, frame, dofs, target, n_starts, grid=(36, 9)):
    """Starting joint values ``(m, k)``: the grid postures whose axis passes closest to ``target`` in
    front, at ring angles more than 20 degrees apart (the other joints at ``q``'s)."""
    values, poses = grid_poses(hand, frame, dofs, grid, inner=True)
    ring_of, far = _ring_separation(hand, values)
    d = target - poses[:, :3, 3]
    axis = poses[:, :3, 2]
    along = (axis * d).sum(axis=1)
    miss = np.linalg.norm(d - along[:, None] * axis, axis=1)
    front = np.flatnonzero(along > 0)
    rows, rings = [], []
    for row in front[np.lexsort((values[front, 1], values[front, 0], miss[front]))].tolist():
        ring = ring_of[row]
        if all(far[ring][other] for other in rings):
            rows.append(row)
            rings.append(ring)
        if len(rows) == n_starts:
            break
    return np.hstack([values[rows], np.broadcast_to(q[dofs[2:]], (len(rows), len(dofs) - 2))])


def _ring_separation(hand, values):
    """For a grid's joint values ``(m, 2)``: the index of each row's ring angle among the grid's rings
    (a list), and whether two rings are more than 20 degrees apart (a list of lists of bool, by index),
    cached per grid (the aiming's start search asks it for every pair it considers)."""
    tables = _RING_SEPARATION.setdefault(hand, {})
    entry = tables.get(id(values))
    if entry is None or entry[0] is not values:
        rings, ring_of = np.unique(values[:, 0], return_inverse=True)
        far = [[bool(abs(np.angle(np.exp(1j * (a - b)))) > np.radians(20)) for b in rings] for a in rings]
        entry = tables[id(values)] = (values, ring_of.tolist(), far)
    return entry[1], entry[2]


_RING_SEPARATION: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _same_angles(thetas, full_turn, atol=1e-4):
    """Whether joint values ``thetas (m, k)`` are pairwise within ``atol`` (``(m, m)`` bool), a
    full-turn joint's angles compared modulo a turn."""
    diff = thetas[:, None] - thetas[None]
    diff = np.where(full_turn, np.angle(np.exp(1j * diff)), diff)
    return np.all(np.abs(diff) <= atol, axis=2).tolist()


def aim_sensors(
    hand,
    target,
    mesh=None,
    q0=None,
    *,
    camera: Camera | None = None,
    errors: SensorErrors | None = None,
    self_occlusion: bool = True,
    standoff: float = 0.02,
    min_range: float | None = None,
    margin_px: float = 20.0,
    grazing_deg: float = 75.0,
    min_triangulation_deg: float = 10.0,
    eye_grid: tuple[int, int] = (72, 19),
    max_checks: int = 12,
):
    """Aim the laser's cross centre at ``target`` with the camera seeing it.

    (Over 100 lines, most of them the docstring of its options, which :func:`aimings` shares.)

    The laser finger solves ``e(theta) = 0`` exactly (module docstring). The eyed finger needs only
    to see the target: pointing its optical axis at it too would, on a hand whose sensing fingers
    share one geometry, put the camera in one of the laser's light planes (no triangulation), so
    its two joints are chosen on a grid over their limits (``eye_grid``) for the largest angle
    between the line of sight and both light planes, with the target inside the image and the
    camera on the lit side of the surface, on either side of the laser; the best ``max_checks`` are
    checked in turn against the mesh (occlusion by the object and the hand, grazing, a measurement
    with the error model's dropout but no noise).

    Before the grasp the grasping fingers must not hide the contacts: a fingertip touching the
    object in ``q0`` is first backed off ``standoff`` from its contact (:func:`back_off_fingers`),
    its finger's links out of the beams of the laser postures that can light the target (the
    laser's pointing does not depend on the grasping fingers, so it is found first), and the
    returned ``q`` keeps it there; when the hand's links still block every aiming, the fingertips
    are backed off ``3.5 * standoff`` and the aiming tried again.

    Parameters
    ----------
    hand : graspopt.Hand
        A hand with ``"laser"`` and ``"eye"`` sensing fingers.
    target : (3,) float
        The point to measure, hand frame (on the object surface when ``mesh`` is given).
    mesh : trimesh.Trimesh, optional
        The object in the hand frame. When given, the laser beam and the camera's line of sight
        must reach ``target`` unobstructed, neither may graze the surface, and a noise-free
        :func:`measure_cross` at the solution must be valid.
    q0 : (nq,) float, optional
        Configuration for the other joints (and the first start); ``hand.neutral()`` by default.
    camera : Camera, optional
        Intrinsics; :meth:`Camera.default` when omitted.
    errors : SensorErrors, optional
        The error model whose dropout (``min_contrast``, ``albedo``) the check applies;
        :class:`SensorErrors`'s defaults when omitted.
    self_occlusion : bool
        The hand's links block the light and the view (:func:`graspopt.vision.hand_occluders`).
    standoff : float
        How far a fingertip touching the object is backed off before measuring, metres.
    min_range : float, optional
        Shortest distance from the laser and from the camera to the target, metres;
        ``_HOUSING_STANDOFF`` (15 mm) by default: nearer, the sensor housing (16 mm deep, centred
        on the frame) would touch the surface.
    margin_px : float
        The target must be this far inside the image border.
    grazing_deg : float
        Largest angle between the surface normal and the beam or the line of sight.
    min_triangulation_deg : float
        Smallest angle between the camera's line of sight and either light plane.
    eye_grid : (int, int)
        Grid of the eyed finger's (ring, bend) joint values searched.
    max_checks : int
        Best-scoring camera postures checked against the mesh per laser solution.

    Returns
    -------
    q : (nq,) float
        The aimed configuration (``q0`` with the sensing fingers' joints changed and touching
        fingertips backed off); ``q0`` on failure.
    ok : bool
    reason : str
        ``""`` on success, else why not (``unreachable``, ``outside_image``, ``no_baseline``,
        ``occluded``, ``grazing``, ``too_close`` or the failed measurement's reason).
    """
    q0 = as_hand(hand).neutral() if q0 is None else as_hand(hand).check_q(q0)
    as_real(standoff, "standoff", low=0.0)
    if mesh is not None and not hasattr(mesh, "ray"):
        raise GraspError(f"mesh must be a trimesh.Trimesh or None, got {type(mesh).__name__}")
    options = dict(
        camera=camera,
        errors=errors,
        self_occlusion=self_occlusion,
        standoff=standoff,
        min_range=min_range,
        margin_px=margin_px,
        grazing_deg=grazing_deg,
        min_triangulation_deg=min_triangulation_deg,
        eye_grid=eye_grid,
        max_checks=max_checks,
    )
    why, memo = "", {}
    # A grasping fingertip backed off into the beam or the view is backed off further, once (what
    # does not depend on the grasping fingers found once for both, :func:`aimings`' ``_memo``).
    for backed_off in (standoff, _FURTHER * standoff):
        q, why = next(aimings(hand, target, mesh, q0, **dict(options, standoff=backed_off, _memo=memo)))
        if q is not None:
            return q, True, ""
        if "by the hand" not in why or standoff <= 0 or mesh is None:
            break
    return q0, False, why


def aimings(
    hand,
    target,
    mesh,
    q0,
    *,
    camera=None,
    errors=None,
    self_occlusion=True,
    standoff=0.02,
    min_range=None,
    margin_px=20.0,
    grazing_deg=75.0,
    min_triangulation_deg=10.0,
    eye_grid=(72, 19),
    max_checks=12,
    verify=True,
    _memo=None,
):
    """The aimings :func:`aim_sensors` accepts, best first: yields ``(q, "")`` for each, then
    ``(None, why the last one failed)`` once they run out (the furthest-reaching failure).

    (Over 100 lines: the eye's and the laser's searches share the target's
    geometry.)

    A caller whose noisy measurement fails at one aiming re-aims at the next
    (:func:`measure_contact`). The options are :func:`aim_sensors`'; ``verify=False`` skips the
    noise-free trial measurement (for a caller that measures each aiming anyway). ``_memo``, a dict,
    keeps what does not depend on the grasping fingers for another call at the same target with the
    same options (the retry with the fingertips backed off further): the laser's pointing solutions
    (by its joint values), the target's normal, each laser posture's view scores.
    """
    memo = {} if _memo is None else _memo
    camera = as_camera(camera)
    errors = as_sensor_errors(errors, SensorErrors())
    min_range = _HOUSING_STANDOFF if min_range is None else as_real(min_range, "min_range", low=0.0)
    standoff = as_real(standoff, "standoff", low=0.0)
    margin_px = as_real(margin_px, "margin_px", low=0.0)
    grazing_deg = as_real(grazing_deg, "grazing_deg", low=0.0, high=90.0)
    min_triangulation_deg = as_real(min_triangulation_deg, "min_triangulation_deg", low=0.0, high=90.0)
    max_checks = as_count(max_checks, "max_checks", low=1)
    if not isinstance(eye_grid, (tuple, list)) or len(eye_grid) != 2:
        raise GraspError(f"eye_grid must be two counts (ring, bend), got {eye_grid!r}")
    eye_grid = tuple(as_count(k, "eye_grid", low=1) for k in eye_grid)
    target = as_vector(target, "target", 3)
    _, camera_frame = sensor_frames(hand)
    angles, miss, normal = _laser_roots(hand, q0, target, mesh, memo)
    postures = _laser_postures(hand, q0, target, normal, angles, memo, grazing_deg, min_range)
    if mesh is not None:
        beams = [[T_L[:3, 3], target] for T_L, why in postures if not why]
        q0 = back_off_fingers(hand, q0, mesh, standoff, clear_of=np.array(beams) if beams else None)
    laser_dofs = hand.finger_dofs("laser")
    lasers = [q0.copy() for _ in angles]
    for q_laser, theta in zip(lasers, angles, strict=True):
        q_laser[laser_dofs] = theta
    if not lasers:
        detail = f"closest miss {miss * 1e3:.2f} mm" if np.isfinite(miss) else "it is always behind the laser"
        yield None, f"unreachable: the laser cannot point at the target within its limits ({detail})"
        return
    eye_dofs = np.asarray(hand.finger_dofs("eye"))
    eye_values, eye_poses = grid_poses(hand, camera_frame, eye_dofs, eye_grid)
    caster = ray_caster(mesh) if mesh is not None else None
    occluders = hand_caster = None
    if mesh is not None and self_occlusion:
        from .occlusion import hand_occluders

        occluders = hand_occluders(hand, q0)  # the sensing fingers' own heads are left out of these
        hand_caster = ray_caster(occluders)
    check_errors = errors.only("contrast") if verify else None
    # The failure reported is the one that got furthest: (stage, reason), highest stage wins.
    failure = (0, "occluded: the laser reaches the target only through the object or grazing it")
    for q_laser, (T_L, why) in zip(lasers, postures, strict=True):
        if why == _GRAZING:
            continue
        if why:
            failure = max(failure, (1, why))
            continue
        why = _check_beam(T_L, target, caster, hand_caster) or _clash_text(hand, q_laser, "laser")
        if why:
            failure = max(failure, (4, why))
            continue
        key = ("scores", T_L.tobytes())
        if key not in memo:
            far = np.linalg.norm(target - eye_poses[:, :3, 3], axis=1) >= min_range
            score, why = view_scores(
                T_L, eye_poses, target, camera, margin_px, min_triangulation_deg, normal, grazing_deg
            )
            memo[key] = np.where(far, score, -np.inf), why
        score, why = memo[key]
        if why or not np.isfinite(score).any():
            why = why or (
                f"too_close: every camera posture that sees the target is within "
                f"{min_range * 1e3:.0f} mm of it"
            )
            stage = {"occluded": 1, "too_close": 1, "outside_image": 2, "no_baseline": 3}[why.split(":")[0]]
            failure = max(failure, (stage, why))
            continue
        for k in np.argsort(-score)[: min(max_checks, int(np.isfinite(score).sum()))]:
            T_C = eye_poses[k]
            why = ""
            if caster is not None:
                why = _check_sight(T_C, target, grazing_deg, normal, caster, hand_caster)
            q = q_laser.copy()
            q[eye_dofs[:2]] = eye_values[k]
            why = why or _clash_text(hand, q, "eye")
            stage = 4
            if not why and mesh is not None and verify:
                why = measure_cross(
                    mesh,
                    T_L,
                    T_C,
                    camera=camera,
                    errors=check_errors,
                    occluders=occluders,
                    grazing_deg=grazing_deg,
                ).reason
                stage = 5
            if not why:
                yield q, ""
                continue
            failure = max(failure, (stage, why))
    yield None, failure[1]


def _laser_roots(hand, q0, target, mesh, memo):
    """The laser's joint values at its pointing solutions, the closest miss, and the target's inward
    normal (None without a mesh), kept in ``memo`` for another aiming at the same target.

    The laser's pointing does not move the grasping fingers nor depend on them: found before they
    back off, so that they back off out of its way. Its search has starts besides the current
    posture: the laser's axis passes through its bending joint, so it points at a target from the
    target's side of the palm or across it.
    """
    laser_dofs = hand.finger_dofs("laser")
    key = ("laser", q0[laser_dofs].tobytes())
    if key not in memo:
        lasers, miss = point_finger(hand, q0, "laser", target, n_starts=_LASER_STARTS)
        memo[key] = ([q_laser[laser_dofs] for q_laser in lasers], miss)
    if mesh is not None and "normal" not in memo:
        _, _, face = closest_points(mesh, target[None])
        memo["normal"] = -np.asarray(mesh.face_normals)[face[0]]  # inward
    return (*memo[key], memo.get("normal"))


def _laser_postures(hand, q0, target, normal, angles, memo, grazing_deg, min_range):
    """The laser's pose ``(4, 4)`` at each of its postures ``angles`` and why it cannot light
    ``target`` from there: ``""`` when it can, ``_GRAZING`` when its beam meets the surface beyond
    ``grazing_deg`` from the ``normal`` (None: not checked), else that it is nearer than ``min_range``.
    Kept in ``memo``: the grasping fingers back off out of the beams of the postures that can light
    it (:func:`back_off_fingers`'s ``clear_of``), and the aiming then tries those."""
    laser_dofs = hand.finger_dofs("laser")
    key = ("postures", q0[laser_dofs].tobytes(), float(grazing_deg), float(min_range))
    if key not in memo:
        laser_frame, _ = sensor_frames(hand)
        cos_grazing = np.cos(np.radians(grazing_deg))
        postures = []
        for theta in angles:
            q_laser = q0.copy()
            q_laser[laser_dofs] = theta
            T_L = hand.frame_pose(q_laser, laser_frame)
            beam = target - T_L[:3, 3]
            why = ""
            if normal is not None and beam @ normal < cos_grazing * np.linalg.norm(beam):
                why = _GRAZING
            elif np.linalg.norm(beam) < min_range:
                why = (
                    f"too_close: the laser is {np.linalg.norm(beam) * 1e3:.1f} mm from the target; its "
                    f"housing needs {min_range * 1e3:.0f} mm"
                )
            postures.append((T_L, why))
        memo[key] = postures
    return memo[key]


# :func:`_laser_postures`' verdict on a posture whose beam grazes the surface (skipped unreported).
_GRAZING = "grazing"


def measure_contact(
    hand,
    target,
    mesh,
    q0=None,
    *,
    errors: SensorErrors | None = None,
    rng=None,
    attempts: int = 3,
    camera: Camera | None = None,
    normal=None,
    **aim_options,
):
    """Aim at ``target`` and measure it, re-aiming after a failed (noisy) measurement.

    Up to ``attempts`` of the aimings :func:`aim_sensors` accepts are measured in turn with the
    full error model (:func:`measure_with_hand`); the first valid measurement is returned. As in
    :func:`aim_sensors`, a failure by the hand's links is retried with the fingertips backed off
    further.

    ``normal`` ``(3,) float``, optional: the surface's inward unit normal at ``target`` when the
    caller knows it (a planner's sampled contact); else the normal of the mesh's nearest face.

    Returns
    -------
    measurement : CrossMeasurement or None
    q : (nq,) float
        The configuration it was taken in (``q0`` when none was).
    reason : str
        ``""`` on success; else the last failure (aiming's, or the measurement's).
    """
    q0 = hand.neutral() if q0 is None else hand.check_q(q0)
    errors = as_sensor_errors(errors, SensorErrors())
    standoff = aim_options.pop("standoff", 0.02)
    why, tried, memo = "", 0, {}
    if normal is not None:
        normal = as_vector(normal, "normal", 3)
        if abs(np.linalg.norm(normal) - 1.0) > 1e-6:
            raise GraspError(f"normal must be a unit vector, got one of length {np.linalg.norm(normal):.6g}")
        memo["normal"] = normal
    # A grasping fingertip backed off into the beam or the view is backed off further, once (what
    # does not depend on the grasping fingers found once for both, ``memo``).
    for backed_off in (standoff, _FURTHER * standoff):
        options = dict(aim_options, camera=camera, errors=errors, verify=False, standoff=backed_off)
        options["_memo"] = memo
        for q, why in aimings(hand, target, mesh, q0, **options):
            if q is None:
                break
            m = measure_with_hand(
                hand,
                q,
                mesh,
                rng=rng,
                camera=camera,
                errors=errors,
                self_occlusion=aim_options.get("self_occlusion", True),
            )
            if m.valid:
                return m, q, ""
            why = m.reason
            tried += 1
            if tried >= attempts:
                return None, q0, why
        if "by the hand" not in why or standoff <= 0:
            break
    return None, q0, why


def back_off_fingers(hand, q, mesh, standoff: float = 0.02, clear_of=None) -> np.ndarray:
    """``q`` with each grasping fingertip that touches ``mesh`` backed off, out of the sensors' view.

    A fingertip touches when its sphere is within 1 mm of the surface. Its centre then moves
    ``standoff`` metres away from the surface and down towards the palm (45 degrees between its
    contact normal and the palm's; to 1 mm, by a local damped-least-squares move of its joints): the
    sensing fingers look in from above the grasp, and a tip backed off along the normal alone
    would sit on their line of sight. Where that is out of the finger's reach (or leaves the tip
    within ``0.4 * standoff`` of the surface) it tries straight down, along the normal, and down and
    to either side, then all at half the distance. A finger that can do none (one stretched to its
    joint limits under the object: 22 % of the touching fingers of random 000-019's vision plans)
    turns the one joint, by up to ``_TURN``, that takes its tip furthest from the surface, when that
    leaves it ``0.4 * standoff`` off; else it stays (and may hide its contact). Fingers clear of the
    object keep their joints, so backing off twice changes nothing.

    ``clear_of`` ``(s, 2, 3) float``, optional: segments (the laser's beams to its target, start and
    end; :func:`_laser_postures`) that the grasping fingers' links should keep out of. A finger whose
    links, backed off, still come within ``_BEAM_CLEARANCE`` of one (the links as the capsules that
    hold them, :func:`graspopt.vision.occlusion.finger_capsules`) turns one joint from there by the
    smallest of ``_TURNS`` that clears them all and leaves its tip off the surface; where none does
    it keeps its first back-off.
    """
    q = hand.check_q(q)
    if standoff <= 0:
        return q
    out = _backed_off(hand, q, mesh, standoff)
    if clear_of is None:
        return out
    from .occlusion import finger_capsules, segment_distances

    segments = np.asarray(clear_of, dtype=float).reshape(-1, 2, 3)
    n_fingers = len(hand.grasping_fingers)

    def beam_gaps(q_fingers):
        """The gap ``(n_fingers,)`` between each finger's links at ``q_fingers`` and the segments."""
        ends, radii, finger = finger_capsules(hand, q_fingers)
        gaps = np.full(n_fingers, np.inf)
        np.minimum.at(gaps, finger, segment_distances(ends, segments).min(axis=1) - radii)
        return gaps

    for f in np.flatnonzero(beam_gaps(out) < _BEAM_CLEARANCE):
        name = hand.grasping_fingers[f]
        dofs = np.asarray(hand.finger_dofs(name))
        tries, tips = _joint_turns(hand, out, name, _TURNS)
        if not tries:
            continue
        off_surface = closest_points(mesh, tips)[1] >= hand.fingers[name].tip_radius + 0.2 * standoff
        for q_try in (t for t, ok in zip(tries, off_surface, strict=True) if ok):
            if beam_gaps(q_try)[f] >= _BEAM_CLEARANCE:
                out[dofs] = q_try[dofs]
                break
    return out


# How far a finger's links must stay from the laser beams :func:`back_off_fingers` is asked to keep
# them out of (metres), and the joint turns it tries for that, smallest first (radians).
_BEAM_CLEARANCE = 1e-3
_TURNS = (0.3, -0.3, 0.6, -0.6, 0.9, -0.9)


def _backed_off(hand, q, mesh, standoff: float) -> np.ndarray:
    """:func:`back_off_fingers` without ``clear_of``."""
    # Each finger's back-off depends on the hand, its own joints and the mesh only: cached per mesh
    # and hand, so the fingers a planner places on the same contacts again are not solved again.
    cache = _BACKED_OFF.setdefault(mesh, weakref.WeakKeyDictionary()).setdefault(hand, {})
    fingers = hand.grasping_fingers
    keys = [(name, float(standoff), q[hand.finger_dofs(name)].tobytes()) for name in fingers]
    out = q.copy()
    todo = []  # the fingers not backed off from these joint values before
    for i, (name, key) in enumerate(zip(fingers, keys, strict=True)):
        if key in cache:
            out[hand.finger_dofs(name)] = cache[key]
        else:
            todo.append(i)
    if not todo:
        return out
    tips = hand.fingertip_positions(q)[todo]
    radii = np.array([hand.fingers[fingers[i]].tip_radius for i in todo])
    closest, dist, _ = closest_points(mesh, tips)
    touching = np.flatnonzero(dist < radii + 1e-3)
    if len(touching):
        goals, steps = _back_off_goals(tips[touching], closest[touching], standoff)
        # One query for every candidate goal of every touching finger.
        gaps = closest_points(mesh, goals.reshape(-1, 3))[1].reshape(goals.shape[:2])
        for t, finger_goals, gap in zip(touching, goals, gaps, strict=True):
            name = fingers[todo[t]]
            q_try = _reach_first(hand, q, name, finger_goals, steps, gap, radii[t])
            if q_try is None:
                q_try = _turn_away(hand, q, mesh, name, radii[t] + 0.4 * standoff)
            if q_try is not None:
                out[hand.finger_dofs(name)] = q_try[hand.finger_dofs(name)]
    if len(cache) >= _MAX_BACKED_OFF:  # started afresh: a verdict depends on its key alone
        cache.clear()
    for name, key in zip(fingers, keys, strict=True):
        cache[key] = out[hand.finger_dofs(name)].copy()
    return out


def _back_off_goals(tips, closest, standoff: float):
    """The goals ``(t, 10, 3)`` of :func:`back_off_fingers` for tips ``(t, 3)`` touching the surface
    at ``closest`` ``(t, 3)``, in the order tried, and the step ``(10,)`` of each."""
    outward = tips - closest
    outward /= np.maximum(np.linalg.norm(outward, axis=1, keepdims=True), 1e-12)
    down = outward - np.array([0.0, 0.0, 1.0])
    down /= np.maximum(np.linalg.norm(down, axis=1, keepdims=True), 1e-12)
    palm_down = np.broadcast_to([0.0, 0.0, -1.0], outward.shape)
    sideways = np.cross([0.0, 0.0, 1.0], outward)
    sideways /= np.maximum(np.linalg.norm(sideways, axis=1, keepdims=True), 1e-12)
    slanted = [
        (down + side) / np.maximum(np.linalg.norm(down + side, axis=1, keepdims=True), 1e-12)
        for side in (sideways, -sideways)
    ]
    directions = np.stack([down, palm_down, outward, *slanted] * 2, axis=1)  # (t, 10, 3)
    steps = np.repeat([standoff, standoff / 2], 5)
    return tips[:, None] + steps[:, None] * directions, steps


def _reach_first(hand, q, name: str, goals, steps, gaps, radius: float):
    """``q`` with finger ``name``'s tip moved to the first of ``goals`` ``(k, 3)`` it reaches whose
    surface clearance ``gaps`` ``(k,)`` leaves the tip off the surface (the tip must leave it, not
    slide along it nor into the object); None when it reaches none."""
    for goal, step, gap in zip(goals, steps, gaps, strict=True):
        if gap < radius + 0.4 * step:
            continue
        q_try = move_tip(hand, q, name, goal)
        if q_try is not None:
            return q_try
    return None


def _turn_away(hand, q, mesh, name: str, clearance: float):
    """``q`` with one joint of finger ``name`` turned by up to ``_TURN`` radians (within its limits),
    the turn that takes its tip furthest from ``mesh``, when that leaves it ``clearance`` metres
    from the surface; else None. The fallback of a finger whose tip cannot move back along any of
    :func:`back_off_fingers`'s directions (a finger stretched to its limits under the object)."""
    tries, tips = _joint_turns(hand, q, name, (-_TURN, _TURN))
    if not tries:
        return None
    gaps = closest_points(mesh, tips)[1]
    best = int(np.argmax(gaps))
    return tries[best] if gaps[best] >= clearance else None


def _joint_turns(hand, q, name: str, turns):
    """``q`` with one joint of finger ``name`` turned by each of ``turns`` (radians) in turn, every
    joint for each turn, clipped to the joint's limits (a turn that clipping cancels left out); and
    the finger's tip centre ``(k, 3)`` in each."""
    dofs = np.asarray(hand.finger_dofs(name))
    lo, hi = np.asarray(hand.lower)[dofs], np.asarray(hand.upper)[dofs]
    tries = []
    for turn in turns:
        for j in range(len(dofs)):
            q_try = q.copy()
            q_try[dofs[j]] = min(max(q[dofs[j]] + turn, lo[j]), hi[j])
            if q_try[dofs[j]] != q[dofs[j]]:
                tries.append(q_try)
    finger = hand.grasping_fingers.index(name)
    return tries, np.array([hand.fingertip_positions(q_try)[finger] for q_try in tries]).reshape(-1, 3)


# The largest turn of a joint when a fingertip backs off in joint space (:func:`_turn_away`), radians.
_TURN = 0.4


_BACKED_OFF: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Finger back-offs kept per mesh (one per finger and joint values) before the cache starts afresh.
_MAX_BACKED_OFF = 4096


def view_scores(
    T_L, camera_poses, target, camera, margin_px, min_triangulation_deg, inward=None, grazing_deg=90.0
):
    """Score candidate camera poses for seeing the laser's cross at ``target``; vectorised.

    Parameters
    ----------
    T_L : (4, 4) float
        Laser pose.
    camera_poses : (m, 4, 4) float
    target : (3,) float
    camera : Camera
    margin_px, min_triangulation_deg : float
    inward : (3,) float, optional
        Inward surface normal at the target; with it, cameras behind the surface or seeing it
        more than ``grazing_deg`` from its normal are excluded.

    Returns
    -------
    score : (m,) float
        The smaller of the angles (radians) between the line of sight and the two light planes
        (and, given ``inward``, the margin to grazing), less a small penalty for the target's
        distance from the image centre; ``-inf`` where excluded.
    why : str
        Why the best-excluded candidates fail (``outside_image`` or ``no_baseline``; ``occluded``
        when every camera is behind the surface), ``""`` when some candidate passes.
    """
    centres = camera_poses[:, :3, 3]
    sight = target - centres
    dist = np.linalg.norm(sight, axis=1)
    sight_unit = sight / dist[:, None]
    local = np.einsum("mij,mi->mj", camera_poses[:, :3, :3], sight)
    px, depth = camera.project(local)
    in_image = camera.in_image(px, margin_px) & (depth > 0)
    angle = np.arcsin(np.minimum(np.abs(sight_unit @ T_L[:3, 1]), np.abs(sight_unit @ T_L[:3, 0])))
    score = angle.copy()
    facing = np.ones(len(score), dtype=bool)
    if inward is not None:
        # Elevation of the camera above the tangent plane, less the smallest accepted.
        view_margin = np.arcsin(np.clip(sight_unit @ inward, -1.0, 1.0)) - (
            np.pi / 2 - np.radians(grazing_deg)
        )
        facing = view_margin > 0
        score = np.minimum(score, view_margin)
    offset = np.hypot((px[:, 0] - camera.cx) / camera.width, (px[:, 1] - camera.cy) / camera.height)
    ok = facing & in_image & (angle >= np.radians(min_triangulation_deg))
    score = np.where(ok, score - 0.1 * np.nan_to_num(offset), -np.inf)
    if ok.any():
        return score, ""
    if not facing.any():
        return score, "occluded: no eyed-finger posture faces the lit side of the surface"
    if not (facing & in_image).any():
        return score, f"outside_image: no eyed-finger posture has the target {margin_px} px inside its image"
    return (
        score,
        f"no_baseline: the camera sees the target within {min_triangulation_deg} deg of a light plane",
    )


def _first_hit_before(caster, origin, target) -> bool:
    """Whether a ray from ``origin`` meets ``caster``'s mesh before reaching ``target`` (0.1 mm)."""
    length = np.linalg.norm(target - origin)
    _, distance = caster.first_distances(origin[None], ((target - origin) / length)[None], within=length)
    return bool(distance[0] < length - 1e-4)


def _clash_text(hand, q, sensor: str, other_sensors: bool = False) -> str:
    """Why sensing finger ``sensor`` cannot be at ``q`` (a link of it inside a grasping finger's), or "".

    The sensing fingers are not checked against each other: the paper hand's two rings carry them at
    one radius, where their carriages and masts could never pass (a model to fix, not a constraint).
    """
    clashes = sensing_clashes(hand, q, sensor, other_sensors)
    if not clashes:
        return ""
    own, other = clashes[0].split("/")
    finger = "laser" if sensor == "laser" else "eyed"
    return f"blocked by the hand: the {finger} finger's {own} would pass through {other}"


def _check_beam(T_L, target, caster, hand_caster):
    """Why the laser beam cannot reach ``target``: the object or the hand's links in its way (``""``
    when neither; either caster may be None). The central ray of :func:`measure_cross`'s verdicts,
    checked once per laser posture before any camera posture is."""
    o = T_L[:3, 3]
    if caster is not None and _first_hit_before(caster, o, target):
        return "occluded: the laser beam meets the object before the target"
    if hand_caster is not None and _first_hit_before(hand_caster, o, target):
        return "occluded: the laser beam is blocked by the hand before it reaches the object"
    return ""


def _check_sight(T_C, target, grazing_deg, normal, caster, hand_caster):
    """Why the camera cannot see ``target``: the object or the hand in the way, or a grazing view
    (``""`` when it can)."""
    c = T_C[:3, 3]
    if _first_hit_before(caster, c, target):
        return "occluded: the camera's line of sight meets the object before the target"
    sight = (target - c) / np.linalg.norm(target - c)
    if sight @ normal < np.cos(np.radians(grazing_deg)):
        return f"grazing: the camera sees the surface more than {grazing_deg} deg from its normal"
    if hand_caster is not None and _first_hit_before(hand_caster, c, target):
        return "occluded: the crossing point is hidden from the camera by the hand"
    return ""


def laser_reachable(
    hand,
    mesh,
    points,
    normals,
    grazing_deg: float = 75.0,
    max_miss_deg: float = 15.0,
    grid: tuple[int, int] = (36, 12),
    min_range: float = 0.0,
    crease_deg: float = 20.0,
    crease_clearance: float = 3.5e-3,
) -> np.ndarray:
    """Which surface points the laser can plausibly light: a cheap screen before :func:`aim_sensors`.

    For each point, the laser posture on a joint grid whose beam passes nearest the point (by
    angle) is taken; the point passes when that angle is below ``max_miss_deg``, that posture is at
    least ``min_range`` from it, the beam meets the surface at less than ``grazing_deg`` from the
    normal, a ray from the laser to the point hits nothing first, and no crease sharper than
    ``crease_deg`` lies within ``crease_clearance`` of it (there the stripes' fit sees an edge and
    :func:`measure_cross` rejects the measurement). A necessary-condition screen
    on the grid's resolution, vectorised over the points, so a planner can drop contacts the sensor
    cannot measure before aiming at them one by one. The tests run cheapest first (creases, the
    beam search, the ray cast), each on the points the ones before passed.

    Parameters
    ----------
    hand : graspopt.Hand
        A hand with a ``"laser"`` sensing finger.
    mesh : trimesh.Trimesh
        The object in the hand frame.
    points, normals : (n, 3) float
        Surface points and their inward unit normals, hand frame.
    min_range : float
        Shortest accepted distance from the laser to the point, metres; never less than the
        housing's ``_HOUSING_STANDOFF`` (:func:`aim_sensors`'s ``min_range``).
    crease_deg, crease_clearance : float
        Creases (dihedral angle, degrees) and how far from them (metres) a point must be: the
        measurement's fitting window (3 mm) and a margin.

    Returns
    -------
    (n,) bool
    """
    if not hasattr(mesh, "ray"):
        raise GraspError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    points = as_rows(points, "points")
    normals = as_rows(normals, "normals", len(points))
    min_range = max(min_range, _HOUSING_STANDOFF)
    laser_frame, _ = sensor_frames(hand)
    origins, axes, products = _grid_beams(hand, laser_frame, np.asarray(hand.finger_dofs("laser")), grid)
    ok = np.ones(len(points), dtype=bool)
    if crease_clearance > 0:
        # Asked only whether a crease lies within the clearance (a bounded search), with slack so
        # that a distance just below it is found.
        near = crease_distance(mesh, points, crease_deg, within=crease_clearance * (1 + 1e-6))
        ok = near >= crease_clearance
    idx = np.flatnonzero(ok)
    min_cos = np.cos(np.radians(max_miss_deg))
    best, best_cos, best_dist = _nearest_beams(
        points[idx], normals[idx], origins, axes, grazing_deg, max_miss_deg, products
    )
    aimed = (best_cos >= min_cos) & (best_dist >= min_range)
    ok[idx[~aimed]] = False
    idx, best, best_dist = idx[aimed], best[aimed], best_dist[aimed]
    if len(idx):
        start = origins[best]
        _, hit_distance = ray_caster(mesh).first_distances(start, (points[idx] - start) / best_dist[:, None])
        ok[idx] = np.abs(hit_distance - best_dist) <= 1e-3
    return ok


def _grid_beams(hand, frame: str, dofs, grid):
    """The origins ``o`` and directions ``a`` ``(m, 3)`` of the laser's beams on :func:`grid_poses`'s
    grid, as contiguous arrays (a matrix product with the poses' strided columns is several times
    slower), and their products ``(o . o, o . a)``, ``(2, m)`` (:func:`_nearest_beams`), cached with the
    poses."""
    _, poses = grid_poses(hand, frame, dofs, grid)
    tables = _GRID_BEAMS.setdefault(hand, {})
    cached = tables.get(id(poses))
    if cached is None or cached[0] is not poses:
        origins, axes = np.ascontiguousarray(poses[:, :3, 3]), np.ascontiguousarray(poses[:, :3, 2])
        cached = tables[id(poses)] = (poses, origins, axes, _beam_products(origins, axes))
    return cached[1:]


def _beam_products(origins, axes) -> np.ndarray:
    """``(o . o, o . a)`` of each beam, ``(2, m)``."""
    return np.stack([(origins**2).sum(axis=1), (origins * axes).sum(axis=1)])


_GRID_BEAMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


# Points per block of :func:`_nearest_beams` at most: its (block, beams kept) temporaries stay within
# the CPU's cache (under 1 MB) instead of streaming megabytes per product, and the blocks are few (each
# costs a dozen NumPy calls): the screen's calls, ~130 points past the crease test, are one block (256
# was 3 % faster than 128 over the planner's screens on random 000-019, 512 and more no faster).
_BEAM_BLOCK = 256


def _nearest_beams(points, normals, origins, axes, grazing_deg, max_miss_deg=180.0, products=None):
    """For each point ``(n, 3)``, the laser posture (of ``origins, axes (m, 3)``) whose beam passes
    nearest it by angle, among those lighting it from its lit side within ``grazing_deg``.

    Only the beams that pass within ``max_miss_deg`` of a point are ranked for it: the points go in
    compact blocks (:func:`_point_blocks`), and a beam is left out of a block when its angle to the
    block's bounding sphere (centre ``c``, radius ``r``) exceeds ``max_miss_deg + asin(r / |c - o|)``,
    which bounds its angle to every point of the block. Where the nearest beam misses by less than
    ``max_miss_deg`` the answer is the full search's (the same products, element by element, on the
    beams kept, in their order); elsewhere its cosine is below ``cos(max_miss_deg)``.

    ``products`` are the beams' :func:`_beam_products` (computed here when not given).

    Returns ``best (n,) int``, the cosine of that angle ``(n,)`` (``-inf`` where no posture ranked
    lights the point) and the distance from that posture ``(n,)``.
    """
    n = len(points)
    best, best_cos, best_dist = np.zeros(n, dtype=int), np.full(n, -np.inf), np.zeros(n)
    blocks = _point_blocks(points, _BEAM_BLOCK)
    if not blocks:
        return best, best_cos, best_dist
    o2, oa = _beam_products(origins, axes) if products is None else products
    cos_grazing = np.cos(np.radians(grazing_deg))
    ranked = _beams_within(points, blocks, origins, axes, o2, oa, np.radians(max_miss_deg))
    for block, kept in zip(blocks, ranked, strict=True):
        beams = np.flatnonzero(kept)
        if beams.size == 0:
            continue
        p, nrm, o, a = points[block], normals[block], origins[beams], axes[beams]
        # The (k, m) products of d = p - o with the axes, the normals and itself, as matrix products.
        # In place where a temporary would do (the same operations in the same order).
        dist = (p**2).sum(axis=1)[:, None] + o2[beams][None]
        dist -= 2.0 * p @ o.T
        np.sqrt(np.maximum(dist, 0.0, out=dist), out=dist)
        cos_miss = p @ a.T
        cos_miss -= oa[beams][None]
        cos_miss /= np.maximum(dist, 1e-12)
        # Only postures from which the beam meets the surface on its lit side, off grazing, count.
        into = nrm @ o.T
        np.subtract((p * nrm).sum(axis=1)[:, None], into, out=into)
        np.copyto(cos_miss, -np.inf, where=into < cos_grazing * dist)
        k = np.argmax(cos_miss, axis=1)
        rows = np.arange(len(p))
        best[block], best_cos[block], best_dist[block] = beams[k], cos_miss[rows, k], dist[rows, k]
    return best, best_cos, best_dist


def _point_blocks(points, size: int) -> list[np.ndarray]:
    """Indices of ``points`` ``(n, 3)`` in spatially compact blocks of at most ``size``: halved at
    the median along their widest extent until small enough."""
    pending, blocks = [np.arange(len(points))] if len(points) else [], []
    while pending:
        idx = pending.pop()
        if len(idx) <= size:
            blocks.append(idx)
            continue
        along = points[idx]
        order = idx[np.argsort(along[:, np.argmax(np.ptp(along, axis=0))], kind="stable")]
        pending += [order[len(order) // 2 :], order[: len(order) // 2]]
    return blocks


def _beams_within(points, blocks, origins, axes, o2, oa, half_angle: float) -> np.ndarray:
    """``(n_blocks, m) bool``: for each block of :func:`_nearest_beams`, the beams that may pass
    within ``half_angle`` (radians) of one of its points.

    A point ``p`` within ``r`` of the block's centre ``c`` is seen from the beam's origin ``o`` at
    most ``beta = asin(r / |c - o|)`` from ``c``, so a beam whose axis lies more than
    ``half_angle + beta`` from ``c - o`` misses every point by more than ``half_angle``. Kept: the
    beams with ``cos(c - o, axis) >= cos(half_angle + beta)`` (less a rounding margin), and all of
    them where ``half_angle + beta`` reaches 90 degrees (the cosine's bound no longer monotonic).
    """
    if len(blocks) == 1:  # the screen's usual call: no grouping
        centres = 0.5 * (points.min(axis=0) + points.max(axis=0))[None]
        radii_sq = ((points - centres) ** 2).sum(axis=1).max()[None]
    else:
        sizes = np.array([len(b) for b in blocks])
        starts = np.cumsum(sizes) - sizes
        grouped = points[np.concatenate(blocks)]
        centres = 0.5 * (np.minimum.reduceat(grouped, starts) + np.maximum.reduceat(grouped, starts))
        radii_sq = np.maximum.reduceat(
            ((grouped - np.repeat(centres, sizes, axis=0)) ** 2).sum(axis=1), starts
        )
    radii_sq = radii_sq[:, None]
    # (blocks, m): with L = |c - o| and r the radius, cos(c - o, axis) >= cos(half_angle + beta) is
    # (c - o) . axis >= cos(half_angle) sqrt(L^2 - r^2) - sin(half_angle) r, and the bound's 90
    # degrees is r >= cos(half_angle) L.
    reach_sq = (centres**2).sum(axis=1)[:, None] + o2 - 2.0 * centres @ origins.T
    along = centres @ axes.T - oa
    cos_half, sin_half = np.cos(min(half_angle, np.pi / 2)), np.sin(min(half_angle, np.pi / 2))
    bound = cos_half * np.sqrt(np.maximum(reach_sq - radii_sq, 0.0)) - sin_half * np.sqrt(radii_sq)
    return (along >= bound - 1e-9) | (radii_sq >= cos_half**2 * reach_sq)


_CREASES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def crease_distance(mesh, points, crease_deg: float = 20.0, within: float = np.inf) -> np.ndarray:
    """Distance (n,) from each point to the nearest mesh edge whose dihedral angle exceeds ``crease_deg``.

    The creases are sampled every 0.5 mm into a k-d tree, once per mesh (version) and angle, so the
    answer is within 0.25 mm; ``inf`` for a mesh without such creases, and where the nearest is
    ``within`` or farther (a bounded search, faster when only near creases matter). A rigid copy
    (:func:`graspopt.vision.placed_copy`) asks its original's tree, the points moved into its frame.
    """
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=float)
    original = rigid_original(mesh)
    if original is not None:
        mesh, pose = original
        points = (points - pose[:3, 3]) @ pose[:3, :3]
    key = (hash(mesh), float(crease_deg))
    cached = _CREASES.get(mesh)
    if cached is None or cached[0] != key:
        sharp = np.asarray(mesh.face_adjacency_angles) > np.radians(crease_deg)
        ends = np.asarray(mesh.vertices)[np.asarray(mesh.face_adjacency_edges)[sharp]]  # (m, 2, 3)
        samples = [ends[:, 0]]
        if len(ends):
            length = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
            steps = np.maximum(np.ceil(length / 5e-4).astype(int), 1)
            edge = np.repeat(np.arange(len(ends)), steps + 1)
            first = np.repeat(np.cumsum(steps + 1) - (steps + 1), steps + 1)
            t = (np.arange(len(edge)) - first) / steps[edge]
            samples = [ends[edge, 0] + t[:, None] * (ends[edge, 1] - ends[edge, 0])]
        # A sliding-midpoint tree with larger leaves: built in half the time of the median-split one
        # and queried faster on these dense samples; the distances are the same.
        tree = (
            cKDTree(samples[0], leafsize=32, balanced_tree=False, compact_nodes=False)
            if len(samples[0])
            else None
        )
        cached = _CREASES[mesh] = (key, tree)
    tree = cached[1]
    if tree is None:
        return np.full(len(points), np.inf)
    return tree.query(points, distance_upper_bound=within)[0]
