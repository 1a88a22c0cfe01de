"""Pinhole camera with OpenCV axes, and rigid-transform helpers shared by the vision modules.

Camera frame (OpenCV): ``x`` to the right of the image, ``y`` down, ``z`` the optical axis, forward.
A point ``p_c = (x, y, z)`` in the camera frame with ``z > 0`` projects to the pixel

.. math::  u = f_x x / z + c_x, \\qquad v = f_y y / z + c_y,

with pixel centres at integer coordinates, so the image spans ``-0.5 <= u < width - 0.5``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .._validate import as_count, as_float_array, as_real, as_vector, unit_rows
from ..errors import GraspError


def as_pose(pose, field: str = "pose") -> np.ndarray:
    """Validate a rigid transform: (4, 4) finite, orthonormal rotation with det +1, last row 0 0 0 1."""
    T = as_float_array(pose, field)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise GraspError(f"{field} must be a finite (4, 4) transform, got shape {T.shape}")
    # In Python floats: a pose is checked per measurement, and numpy's per-call cost dominates 3 x 3.
    (a, b, c, _), (d, e, f, _), (g, h, i, _), last = T.tolist()
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    gram_error = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
    )
    if not (det > 0 and gram_error < 1e-6) or last != [0.0, 0.0, 0.0, 1.0]:
        raise GraspError(f"{field} is not a rigid transform (rotation not orthonormal or bad last row)")
    return T


_EYE3 = np.eye(3)
_EYE3.setflags(write=False)


def twisted_pose(T, twist) -> np.ndarray:
    """``T`` (4, 4) moved by the world-frame twist ``(v, omega)`` (6,) about its own origin: rotated by
    ``exp([omega]x)`` (Rodrigues) and translated by ``v`` (a sensor pose's calibration error)."""
    w = np.asarray(twist[3:], dtype=float)
    angle = math.sqrt(w @ w)
    R = _EYE3
    if angle > 0:  # Rodrigues
        kx, ky, kz = (w / angle).tolist()
        K = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
        R = R + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K
    out = T.copy()
    out[:3, :3] = R @ T[:3, :3]
    out[:3, 3] = T[:3, 3] + twist[:3]
    return out


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Pose (4, 4) at ``eye`` whose +z axis points at ``target``, x axis horizontal w.r.t. ``up``.

    With OpenCV camera axes the image ``y`` (down) is then as close to ``-up`` as possible.
    """
    eye = as_vector(eye, "eye", 3)
    (z,), (dist,) = unit_rows((as_vector(target, "target", 3) - eye)[None])
    if not 0.0 < dist < math.inf:
        raise GraspError(f"look_at: eye and target must be apart and finite, got {dist} m")
    up = as_vector(up, "up", 3)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking along up: any perpendicular x will do
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x = -x / np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


@dataclass(frozen=True)
class Camera:
    """Pinhole camera intrinsics (no distortion), OpenCV axes.

    Parameters
    ----------
    fx, fy : float
        Focal lengths in pixels.
    cx, cy : float
        Principal point in pixels.
    width, height : int
        Image size in pixels.

    Notes
    -----
    The defaults describe a micro-camera: 640 x 480 pixels, ``fx = fy = 500`` px (a 65 x 51 degree
    field of view), principal point at the image centre.
    """

    fx: float = 500.0
    fy: float = 500.0
    cx: float = 319.5
    cy: float = 239.5
    width: int = 640
    height: int = 480

    def __post_init__(self):
        for field in ("fx", "fy", "cx", "cy"):
            as_real(getattr(self, field), f"Camera.{field}", low=0.0, low_open=field in ("fx", "fy"))
        for field in ("width", "height"):
            as_count(getattr(self, field), f"Camera.{field}", low=1)

    @classmethod
    def default(cls) -> Camera:
        """The default micro-camera (640 x 480, f = 500 px)."""
        return cls()

    @property
    def K(self) -> np.ndarray:
        """(3, 3) intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def project(self, points_cam) -> tuple[np.ndarray, np.ndarray]:
        """Project camera-frame points to pixels.

        Parameters
        ----------
        points_cam : (n, 3) float
            Points in the camera frame.

        Returns
        -------
        pixels : (n, 2) float
            ``(u, v)``; NaN for points with ``z <= 0`` (behind the camera).
        depth : (n,) float
            ``z`` of each point.
        """
        p = np.atleast_2d(np.asarray(points_cam, dtype=float))
        z = p[:, 2]
        if (z > 0).all():  # the usual case, without the masking
            pixels = np.empty((len(p), 2))  # (f_x x / z + c_x, f_y y / z + c_y), in place
            for j, f, c in ((0, self.fx, self.cx), (1, self.fy, self.cy)):
                np.multiply(f, p[:, j], out=pixels[:, j])
                pixels[:, j] /= z
                pixels[:, j] += c
            return pixels, z
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.where(z > 0, self.fx * p[:, 0] / z + self.cx, np.nan)
            v = np.where(z > 0, self.fy * p[:, 1] / z + self.cy, np.nan)
        return np.column_stack([u, v]), z

    def back_project(self, pixels, depth=None) -> np.ndarray:
        """Rays (or points) through pixels, in the camera frame.

        Parameters
        ----------
        pixels : (n, 2) float
        depth : (n,) float, optional
            Camera-frame ``z`` of each point.

        Returns
        -------
        (n, 3) float
            Without ``depth``, the ray directions ``((u - c_x)/f_x, (v - c_y)/f_y, 1)`` (``z = 1``, not
            unit); with it, the points at that depth.
        """
        px = np.atleast_2d(np.asarray(pixels, dtype=float))
        rays = np.empty((len(px), 3))  # ((u - c_x) / f_x, (v - c_y) / f_y, 1), in place
        np.subtract(px[:, 0], self.cx, out=rays[:, 0])
        np.subtract(px[:, 1], self.cy, out=rays[:, 1])
        rays[:, 0] /= self.fx
        rays[:, 1] /= self.fy
        rays[:, 2] = 1.0
        if depth is None:
            return rays
        return rays * np.asarray(depth, dtype=float).reshape(-1, 1)

    def in_image(self, pixels, margin: float = 0.0) -> np.ndarray:
        """(n,) bool: pixel inside the image, at least ``margin`` pixels from its border."""
        px = np.atleast_2d(np.asarray(pixels, dtype=float))
        return (  # a NaN pixel (behind the camera) compares False, without a warning
            (px[:, 0] >= -0.5 + margin)
            & (px[:, 0] <= self.width - 0.5 - margin)
            & (px[:, 1] >= -0.5 + margin)
            & (px[:, 1] <= self.height - 0.5 - margin)
        )


def as_camera(camera) -> Camera:
    """``camera``, or :meth:`Camera.default` when it is None; a :class:`GraspError` when it is not a
    :class:`Camera`."""
    if camera is None:
        return _DEFAULT_CAMERA
    if not isinstance(camera, Camera):
        raise GraspError(f"camera must be a graspopt.Camera, got {type(camera).__name__}")
    return camera


# Camera.default(), made once (a Camera is immutable; validating one per measurement was measurable).
_DEFAULT_CAMERA = Camera.default()


def rig_poses(target, direction, distance: float, baseline: float, roll: float = 0.0):
    """Laser and camera poses of a free-standing cross-laser rig aimed at ``target``.

    The laser sits at ``target - distance * direction`` with its beam along ``direction``, rolled by
    ``roll`` (radians) about the beam; the camera sits ``baseline`` metres away along the diagonal
    ``(x_L + y_L)/sqrt(2)`` (45 degrees from both light planes, so both stripes triangulate equally)
    and looks at the target.

    Parameters
    ----------
    target : (3,) float
    direction : (3,) float
        Beam direction (normalised here).
    distance, baseline : float
        Laser-to-target range and laser-to-camera baseline, metres.
    roll : float

    Returns
    -------
    laser_pose, camera_pose : (4, 4) float
    """
    target = as_vector(target, "target", 3)
    (unit,), (norm,) = unit_rows(as_vector(direction, "direction", 3)[None])
    if norm == 0:
        raise GraspError("rig_poses: direction must be non-zero")
    distance = as_real(distance, "distance", low=0.0, low_open=True)
    baseline = as_real(baseline, "baseline", low=0.0, low_open=True)
    roll = as_real(roll, "roll")
    origin = target - distance * unit
    laser = look_at(origin, target)
    c, s = np.cos(roll), np.sin(roll)
    laser[:3, :2] = laser[:3, :2] @ np.array([[c, -s], [s, c]])
    diagonal = (laser[:3, 0] + laser[:3, 1]) / np.sqrt(2.0)
    return laser, look_at(origin + baseline * diagonal, target)
