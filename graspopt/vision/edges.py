"""Stripe ends: where the cross-laser's light planes leave a face at one of the object's creases.

A stripe on a face runs to the face's border and ends there: beyond a crease the light plane lights
another face at another depth, lands far behind, or goes into the air. The camera sees where the
stripe stops, and that end point lies on the crease. A crease point fixes the object's pose across
the crease (a horizontal top edge: the height), which the face points of a scan may leave free
(:func:`graspopt.vision.estimate_pose`'s ``edges``).

Simulation
----------
For each light plane the whole fan is lit from the actual laser pose, about one ray per image pixel
(``f`` rays per radian), and imaged from the actual camera pose, as the stripes of
:func:`graspopt.vision.measure_cross`: a sample is detected where it lies on the object, in the
image, in the camera's sight and bright enough (``albedo cos(incidence) >= min_contrast``). From
the crossing, the stripe is followed outward on each side while consecutive samples are detected
and lie on one surface (no crease between them, no depth jump). Where it stops, the end counts
when the light plane truly leaves the face at a crease of the mesh there: the next ray misses the
object or lands across a crease or a depth step, the hand does not block it, and a crease sharper
than ``crease_deg`` passes within a ray spacing of the last sample. Stripes that run out of the
fan, into a shadow of the hand, out of the image or out of the camera's sight give nothing.

The end's pixel is the last detected sample's stripe centre moved on by half a sample along the
stripe (the end lies somewhere within the last pixel's step), with the stripe-detection noise of
:class:`~graspopt.vision.SensorErrors` (``stripe_px / sqrt(contrast)``, both image axes), and it is
triangulated on the believed light plane from the believed poses; the actual poses differ from them
by the devices' calibration error and, on the hand, the sensing fingers' encoder error, drawn as
:func:`graspopt.vision.measure_with_hand` draws them.
"""

from __future__ import annotations

import math

import numpy as np

from .._validate import as_count, as_real
from ..errors import GraspError
from .camera import Camera, as_camera, as_pose, twisted_pose
from .cross import actual_sensor_poses, sensor_frames
from .rays import first_hits_among, ray_caster
from .sensor_errors import SensorErrors, as_sensor_errors

# Most rays per side of the crossing in each light plane's fan.
_MAX_FAN_RAYS = 1000


def stripe_ends(
    mesh,
    laser_pose,
    camera_pose,
    camera: Camera | None = None,
    rng=None,
    *,
    errors: SensorErrors | None = None,
    occluders=None,
    actual_poses=None,
    fan_deg: float = 30.0,
    crease_deg: float = 20.0,
    min_triangulation_deg: float = 5.0,
) -> np.ndarray:
    """The measured end points of the cross's stripes where they leave a face at a crease.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object, in the frame of the poses.
    laser_pose, camera_pose : (4, 4) float
        The believed laser frame (beam ``+z``, light planes x-z and y-z) and camera frame (OpenCV).
    camera : Camera, optional
        Intrinsics; :meth:`Camera.default` when omitted.
    rng : numpy.random.Generator or int, optional
    errors : SensorErrors, optional
        The error model (exact without it): stripe noise, the devices' calibration error (drawn
        once per call, as in :func:`graspopt.vision.measure_cross`) and dropout.
    occluders : trimesh.Trimesh, optional
        Other bodies (the hand's links) that block light and view.
    actual_poses : ((4, 4), (4, 4)) float, optional
        The true laser and camera poses before the calibration error (the believed ones when
        omitted); :func:`stripe_ends_with_hand` passes the poses at the encoders' true angles.
    fan_deg : float
        Half-angle of each light plane's fan, degrees, in (0, 60).
    crease_deg : float
        Sharpest dihedral angle (degrees) that is not a crease.
    min_triangulation_deg : float
        Smallest angle between the camera's line of sight and the light plane at a detected sample.

    Returns
    -------
    (k, 3) float
        End points (0 to 4: each stripe on each side of the crossing), believed frame.
    """
    from .aiming import crease_distance

    caster = ray_caster(mesh)
    T_L, T_C = as_pose(laser_pose, "laser_pose"), as_pose(camera_pose, "camera_pose")
    camera, errors = _checked_options(camera, errors, fan_deg, crease_deg, min_triangulation_deg)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    act_L, act_C = (T_L, T_C) if actual_poses is None else (as_pose(p, "actual_poses") for p in actual_poses)
    if errors.calibration_mm + errors.calibration_deg > 0:  # one draw per exposure, laser then camera
        draw = gen.normal(size=(2, 6)) * errors.calibration_sigma()
        act_L, act_C = twisted_pose(act_L, draw[0]), twisted_pose(act_C, draw[1])
    scene = (caster,) if occluders is None else (caster, ray_caster(occluders))

    per_side, dirs, lit, source, normals = _light_fans(scene, act_L, fan_deg, camera)
    n, cos_crease = 2 * per_side + 1, math.cos(math.radians(crease_deg))
    walks = []  # (stripe, step, its samples from the crossing to the last before the break, spacing)
    for k in (0, 1):
        stripe = slice(k * n, (k + 1) * n)
        for step in (1, -1):
            found = _follow(lit[stripe], normals[stripe], source[stripe], per_side, step, cos_crease)
            if found is not None:
                walks.append((k, step, k * n + np.arange(per_side, found[0] + step, step), found[1]))
    if not walks:
        return np.empty((0, 3))
    # Only the walked samples need imaging: each must be detected for its stripe to reach the break.
    imaged = np.zeros(len(dirs), dtype=bool)
    imaged[np.concatenate([samples for _, _, samples, _ in walks])] = True
    detected, pixels, contrast = _detect(lit, imaged, normals, dirs, act_C, scene, camera, errors)
    if min_triangulation_deg > 0:
        detected &= _triangulation_sines(pixels, T_L, T_C, camera, per_side) >= math.sin(
            math.radians(min_triangulation_deg)
        )
    ends = []
    for k, step, samples, spacing in walks:
        i = samples[-1]
        if not detected[samples].all():
            continue  # the stripe goes on unseen (a shadow, out of the image or out of sight)
        if crease_distance(mesh, lit[i][None], crease_deg)[0] > spacing + 3e-4:
            continue  # a smooth silhouette, not a crease
        # The end lies within the last sample's step: half a step on along the stripe's image.
        end = pixels[i] + 0.5 * (pixels[i] - pixels[i - step])
        noise = errors.stripe_px / math.sqrt(max(contrast[i], 1e-3))
        ends.append((k, end + noise * gen.normal(size=2)))
    if not ends:
        return np.empty((0, 3))
    which = np.array([k for k, _ in ends])
    return _triangulate(np.array([p for _, p in ends]), which, T_L, T_C, camera)


def _checked_options(camera, errors, fan_deg, crease_deg, min_triangulation_deg):
    """:func:`stripe_ends`'s camera and error model (defaults filled in), its angles checked."""
    camera = as_camera(camera)
    errors = as_sensor_errors(errors, SensorErrors.exact())
    if not (0 < as_real(fan_deg, "fan_deg") < 60):
        raise GraspError(f"fan_deg must be in (0, 60), got {fan_deg!r}")
    as_real(crease_deg, "crease_deg", low=0.0, high=180.0)
    as_real(min_triangulation_deg, "min_triangulation_deg", low=0.0, high=90.0)
    return camera, errors


def _light_fans(scene, T_L, fan_deg, camera):
    """Both light planes' fans from the laser pose ``T_L``, about one ray per pixel (``f`` per radian).

    Returns the rays per side of the crossing ``p``, the ray directions ``(2 (2 p + 1), 3)`` (stripe x,
    then stripe y, each from ``-fan`` to ``+fan``), their first hits, which body each hit (0: the
    object, -1: none) and the object's outward face normals there (NaN elsewhere).
    """
    half_tan = math.tan(math.radians(fan_deg))
    per_side = int(min(math.ceil(half_tan * max(camera.fx, camera.fy)), _MAX_FAN_RAYS))
    t = np.linspace(-half_tan, half_tan, 2 * per_side + 1)[:, None]
    ex, ey, ez = T_L[:3, :3].T
    dirs = np.concatenate([ez + t * ex, ez + t * ey])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lit, _, source, faces = first_hits_among(scene, np.broadcast_to(T_L[:3, 3], dirs.shape).copy(), dirs)
    normals = np.full(dirs.shape, np.nan)
    normals[source == 0] = scene[0].face_normals[faces[source == 0]]
    return per_side, dirs, lit, source, normals


def _detect(lit, imaged, normals, dirs, act_C, scene, camera, errors):
    """Which of the ``imaged`` lit samples (object points) the camera detects; the actual pixels (n, 2)
    and the contrast (n,) of every sample."""
    contrast = errors.albedo * np.abs(np.einsum("ij,ij->i", dirs, np.nan_to_num(normals)))
    detected = imaged & (contrast >= errors.min_contrast)
    sight = lit - act_C[:3, 3]
    with np.errstate(invalid="ignore"):
        pixels, depth = camera.project(np.nan_to_num(sight) @ act_C[:3, :3])
        detected &= camera.in_image(pixels) & (depth > 0)
    idx = np.flatnonzero(detected)
    dist = np.linalg.norm(sight[idx], axis=1)
    _, first, _, _ = first_hits_among(
        scene, np.broadcast_to(act_C[:3, 3], (len(idx), 3)).copy(), sight[idx] / dist[:, None]
    )
    detected[idx] = first >= dist - (1e-6 + 1e-5 * dist)
    return detected, pixels, contrast


def _triangulation_sines(pixels, T_L, T_C, camera, per_side):
    """Sine (n,) of the angle between each pixel's believed line of sight and its light plane."""
    d = camera.back_project(np.nan_to_num(pixels)) @ T_C[:3, :3].T
    n_plane = np.repeat([T_L[:3, 1], T_L[:3, 0]], 2 * per_side + 1, axis=0)
    return np.abs(np.einsum("ij,ij->i", d, n_plane)) / np.linalg.norm(d, axis=1)


def _follow(points, normals, source, centre, step, cos_crease):
    """Follow one stripe's light from its crossing ``centre`` by ``step`` (+1 or -1) over one surface:
    consecutive samples on the object with no crease between them and no depth jump (a spacing over
    three times the one before).

    Returns ``(last, spacing)``, the last sample before a break where the light truly leaves the
    surface (the next ray misses the object, or meets it across a crease or a depth step, and the
    hand does not block it), and the distance between the last two samples; None otherwise (the
    stripe running out of the fan or into a shadow of the hand, or breaking at the crossing).
    """
    walk = np.arange(centre, len(points) if step > 0 else -1, step)
    if source[centre] != 0 or len(walk) < 3:
        return None
    previous, following = walk[:-1], walk[1:]
    on_object = source[following] == 0
    spacing = np.full(len(following), np.inf)
    spacing[on_object] = np.linalg.norm(points[following[on_object]] - points[previous[on_object]], axis=1)
    smooth = np.einsum("ij,ij->i", np.nan_to_num(normals[following]), normals[previous]) >= cos_crease
    steady = spacing <= 3.0 * np.concatenate([spacing[:1], spacing[:-1]]) + 1e-9
    same = on_object & smooth & steady
    stop = np.flatnonzero(~same)
    if not len(stop):
        return None  # out of the fan
    k = stop[0]
    if k == 0 or source[following[k]] > 0:
        return None  # no stripe to speak of, or a shadow of the hand
    return int(previous[k]), float(spacing[k - 1])


def _triangulate(pixels, which, T_L, T_C, camera):
    """Points (k, 3) where the believed lines of sight through ``pixels`` (k, 2) meet the believed light
    planes (stripe ``which`` 0: the x-z plane, normal ``y_L``; 1: the y-z plane, normal ``x_L``)."""
    d = camera.back_project(pixels) @ T_C[:3, :3].T
    n_plane = np.where((which == 0)[:, None], T_L[:3, 1], T_L[:3, 0])
    scale = (n_plane @ (T_L[:3, 3] - T_C[:3, 3])) / np.einsum("ij,ij->i", d, n_plane)
    return T_C[:3, 3] + scale[:, None] * d


def stripe_ends_with_hand(
    hand,
    q,
    mesh,
    camera: Camera | None = None,
    rng=None,
    *,
    errors: SensorErrors | None = None,
    self_occlusion: bool = True,
    **options,
) -> np.ndarray:
    """:func:`stripe_ends` with the sensor poses from the hand's forward kinematics.

    As :func:`graspopt.vision.measure_with_hand`: the believed poses are those at ``q``, the actual
    ones at ``q`` plus the encoder error of the four sensing-finger joints (``errors.encoder_deg``,
    drawn per call), and the hand's links at ``q`` block light and view.

    Parameters
    ----------
    hand : graspopt.Hand
    q : (nq,) float
    mesh : trimesh.Trimesh
        The object in the hand frame.
    camera, rng, **options
        As in :func:`stripe_ends`.
    errors : SensorErrors, optional
        :class:`SensorErrors`'s defaults when omitted.
    self_occlusion : bool

    Returns
    -------
    (k, 3) float
        End points in the hand frame.
    """
    from .occlusion import hand_occluders

    laser_frame, camera_frame = sensor_frames(hand)
    errors = SensorErrors() if errors is None else errors
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    q = hand.check_q(q)
    believed = hand.frame_pose(q, laser_frame), hand.frame_pose(q, camera_frame)
    actual = actual_sensor_poses(hand, q, errors, gen)
    return stripe_ends(
        mesh,
        *believed,
        camera=camera,
        rng=gen,
        errors=errors,
        occluders=hand_occluders(hand, q) if self_occlusion else None,
        actual_poses=actual,
        **options,
    )


def crease_segments(mesh, crease_deg: float = 20.0) -> np.ndarray:
    """The mesh's creases: edges (m, 2, 3) between faces whose normals differ by more than ``crease_deg``."""
    as_real(crease_deg, "crease_deg", low=0.0, high=180.0)
    sharp = np.asarray(mesh.face_adjacency_angles) > math.radians(crease_deg)
    return np.asarray(mesh.vertices)[np.asarray(mesh.face_adjacency_edges)[sharp]]


def nearest_on_segments(points, segments, chunk: int = 256) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points on a set of segments.

    Parameters
    ----------
    points : (n, 3) float
    segments : (m >= 1, 2, 3) float

    Returns
    -------
    closest : (n, 3) float
    distance : (n,) float
    index : (n,) int
        The segment of each closest point.
    """
    chunk = as_count(chunk, "chunk", low=1)
    points = np.asarray(points, dtype=float)
    a, ab = segments[:, 0], segments[:, 1] - segments[:, 0]
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    index = np.empty(len(points), dtype=int)
    for start in range(0, len(points), chunk):
        p = points[start : start + chunk, None, :]
        s = np.clip(np.einsum("kmj,mj->km", p - a, ab) / length2, 0.0, 1.0)
        gap = p - (a + s[..., None] * ab)
        index[start : start + chunk] = np.argmin(np.einsum("kmj,kmj->km", gap, gap), axis=1)
    s = np.clip(np.einsum("ij,ij->i", points - a[index], ab[index]) / length2[index], 0.0, 1.0)
    closest = a[index] + s[:, None] * ab[index]
    return closest, np.linalg.norm(points - closest, axis=1), index
