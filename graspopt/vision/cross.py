"""Cross-laser range finder: simulated stripes on a trimesh object and the paper's range/normal algorithm.

Geometry
--------
The laser frame ``L`` (pose ``T_L``, (4, 4)) emits along its ``+z`` axis two orthogonal light planes:
stripe ``"x"`` lies in its x-z plane (plane normal ``y_L``) and stripe ``"y"`` in its y-z plane (plane
normal ``x_L``). They cross on the laser axis ``o_L + r z_L``. A pinhole camera with pose ``T_C``
(OpenCV axes) sees the lit points.

Simulation
----------
1. Rays fanned within each light plane hit the mesh (first hit only; trimesh ray queries, with
   embreex when installed).
2. A lit point is seen when it projects inside the image, in front of the camera, and the ray from
   the camera centre to it meets the mesh no earlier than the point itself.
3. Its sub-pixel stripe centre gets isotropic Gaussian noise of ``noise_px`` pixels.
4. Triangulation: the camera ray through the noisy pixel meets the known light plane,
   ``P = c + s d`` with ``s = n . (o_L - c) / (n . d)``.

Measurement (the paper's algorithm, section 4)
----------------------------------------------
In each light plane the stripe is a curve ``w = h(u)`` with ``u`` the in-plane lateral coordinate
(``x_L`` or ``y_L``) and ``w`` the coordinate along the beam. A quadratic least-squares fit
``w = c_0 + c_1 u + c_2 u^2`` over the points within ``|u| <= window`` of the crossing, refitted in
its own tangent frame (which removes the curvature bias of a tilted surface, see
:func:`_stripe_fit`), gives the range ``c_0`` (both stripes estimate it) and the stripe's slope
``c_1`` at the crossing. The two stripe
tangents ``x_L + a_1 z_L`` and ``y_L + b_1 z_L`` span the tangent plane; their cross product gives the
surface normal, which, pointing INTO the object (away from the sensor, along the beam's side), is

.. math::  a = R_L (-a_1, -b_1, 1) / \\lVert (-a_1, -b_1, 1) \\rVert .

A result is valid only when the crossing is lit and seen, each stripe has enough points on both
sides of the crossing on one smooth surface (fit residual consistent with the pixel noise, which
rejects sharp edges and depth steps), both stripes agree on the range, and neither the beam nor the
camera meets the surface at a grazing angle.
"""

from __future__ import annotations

import math
import warnings
import weakref
from dataclasses import dataclass, field

import numpy as np

from ..errors import GraspError
from ..objects import check_mesh
from .camera import Camera, as_pose

# Most rays simulated on each side of the crossing, per stripe (about one per image pixel).
MAX_RAYS_PER_SIDE = 60

# The first word of CrossMeasurement.reason, one per way a measurement can fail.
REASONS = (
    "missed",
    "outside_image",
    "occluded",
    "no_baseline",
    "too_few_points",
    "edge",
    "grazing",
    "uncertain",
)


@dataclass(frozen=True)
class CrossMeasurement:
    """One cross-laser measurement, in the frame of the poses (the hand frame).

    Attributes
    ----------
    valid : bool
        True when every check passed; otherwise ``reason`` says why and the measured fields are NaN.
    reason : str
        ``""`` when valid; else starts with one of :data:`REASONS` followed by ``":"`` and details.
    point : (3,) float
        The crossing point ``o_L + range z_L`` on the surface, metres.
    normal : (3,) float
        Unit surface normal at the point, pointing INTO the object.
    range : float
        Distance along the laser axis from the emitter to the crossing point, metres.
    range_std : float
        Standard deviation of ``range`` from the fits' covariance (metres).
    angle_std : float
        First-order angular standard deviation of ``normal`` (radians).
    rms : float
        RMS residual of the two stripe fits (metres).
    incidence : float
        Angle between the laser beam and the inward normal (radians); 0 is head-on.
    view_angle : float
        Angle between the camera's line of sight and the inward normal (radians).
    n_points : tuple of int
        Stripe points used in the ``x`` and ``y`` fits.
    stripes : tuple of (k, 3) float
        Triangulated points of stripe ``x`` and stripe ``y`` near the crossing (for plots), metres.
    """

    valid: bool
    reason: str
    point: np.ndarray
    normal: np.ndarray
    range: float
    range_std: float = np.nan
    angle_std: float = np.nan
    rms: float = np.nan
    incidence: float = np.nan
    view_angle: float = np.nan
    n_points: tuple = (0, 0)
    stripes: tuple = field(default=(np.empty((0, 3)), np.empty((0, 3))), repr=False)


def _invalid(reason: str, stripes=None, **known) -> CrossMeasurement:
    nan3 = np.full(3, np.nan)
    empty = (np.empty((0, 3)), np.empty((0, 3)))
    return CrossMeasurement(False, reason, nan3, nan3, np.nan, stripes=stripes or empty, **known)


class RayCaster:
    """First-hit ray queries on one mesh (trimesh; embreex when installed).

    Holds the mesh arrays once, so that repeated queries skip trimesh's cache checks. Directions
    must be unit vectors.
    Warns (``RuntimeWarning``) when only trimesh's pure-Python backend is available.
    """

    def __init__(self, mesh):
        self.intersector = mesh.ray
        self._first = self.intersector.intersects_first
        if type(self.intersector).__module__.endswith("ray_pyembree"):
            # trimesh's embree wrapper re-validates its cached scene on every query; holding the
            # scene's own entry point (same call, float64 origins re-centred before the float32
            # cast) saves that per-call overhead.
            scene = getattr(self.intersector, "_scene", None)
            if callable(getattr(scene, "run", None)):
                self._first = scene.run
        else:
            warnings.warn(
                "ray queries use trimesh's pure-Python backend, about 100x slower: pip install embreex",
                RuntimeWarning,
                stacklevel=3,
            )
        self.face_normals = np.asarray(mesh.face_normals)
        self.vertices = np.asarray(mesh.vertices)
        self.first_corner = np.asarray(mesh.faces)[:, 0]

    def first_hits(self, origins, directions) -> tuple[np.ndarray, np.ndarray]:
        """First intersection of each ray with the mesh.

        Parameters
        ----------
        origins, directions : (n, 3) float
            Ray origins and unit directions.

        Returns
        -------
        points : (n, 3) float
            First hit of each ray (NaN rows where it misses).
        distance : (n,) float
            Distance from the origin to the hit (``inf`` where it misses).
        """
        points = np.full(origins.shape, np.nan)
        distance = np.full(len(origins), np.inf)
        tri = np.asarray(self._first(origins, directions))
        hit = np.flatnonzero(tri >= 0)
        if len(hit):
            # The hit, recomputed in float64 on the triangle's plane (embree works in float32).
            normals = self.face_normals[tri[hit]]
            corner = self.vertices[self.first_corner[tri[hit]]]
            o, d = origins[hit], directions[hit]
            t = np.einsum("ij,ij->i", normals, corner - o) / np.einsum("ij,ij->i", normals, d)
            points[hit] = o + t[:, None] * d
            distance[hit] = t
        return points, distance


_CASTERS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def ray_caster(mesh) -> RayCaster:
    """The :class:`RayCaster` of a mesh, checked (:func:`graspopt.objects.check_mesh`) and built once
    per version of the mesh's data and ray backend, so repeated measurements skip both."""
    key = (hash(mesh), id(mesh.ray))
    cached = _CASTERS.get(mesh)
    if cached is not None and cached[0] == key:
        return cached[1]
    check_mesh(mesh)
    caster = RayCaster(mesh)
    _CASTERS[mesh] = (key, caster)
    return caster


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _quadratic_fit(x, y, window):
    """Least-squares ``y = e0 + e1 x + e2 x^2``.

    Returns the coefficients ``[e0, e1, e2]``, the residuals (k,) and the diagonal of
    ``(A^T A)^-1`` (the coefficient variances per unit residual variance). The normal equations
    are formed from power sums of ``s = x / window`` (well conditioned) and inverted in closed form:
    the arrays are small, so this is several times faster than generic linear algebra.
    """
    s = x / window
    s2 = s * s
    n, s1, m2, m3, m4 = float(len(s)), float(s.sum()), float(s @ s), float(s2 @ s), float(s2 @ s2)
    t0, t1, t2 = float(y.sum()), float(s @ y), float(s2 @ y)
    # Adjugate of the symmetric matrix [[n, s1, m2], [s1, m2, m3], [m2, m3, m4]].
    a00, a01, a02 = m2 * m4 - m3 * m3, m2 * m3 - s1 * m4, s1 * m3 - m2 * m2
    a11, a12, a22 = n * m4 - m2 * m2, s1 * m2 - n * m3, n * m2 - s1 * s1
    det = n * a00 + s1 * a01 + m2 * a02
    e0 = (a00 * t0 + a01 * t1 + a02 * t2) / det
    e1 = (a01 * t0 + a11 * t1 + a12 * t2) / det
    e2 = (a02 * t0 + a12 * t1 + a22 * t2) / det
    res = y - (e0 + e1 * s + e2 * s2)
    return [e0, e1 / window, e2 / window**2], res, (a00 / det, a11 / det / window**2)


def _stripe_fit(u, w, sens, noise_px, window, abs_tol, min_points, grazing):
    """Range and slope of one stripe at the crossing, from a local quadratic fit in its tangent frame.

    The stripe is the curve ``w(u)`` in its light plane (``u`` lateral, ``w`` along the beam; the
    crossing is at ``u = 0``). Pass 1 fits ``w = c0 + c1 u + c2 u^2`` over ``|u| <= window``. Fitting
    ``w(u)`` on a tilted surface has a curvature bias in the slope (the cubic term, which grows with
    the tilt), so pass 2 refits in the tangent frame of pass 1 at ``X0 = (0, c0)``: ``xi`` along the
    tangent, ``eta`` along the normal, ``eta = e0 + e1 xi + e2 xi^2`` over ``|xi| <= window``, where
    the curve is nearly flat and the window symmetric in arc length about the crossing.

    ``sens`` (k, 2, 2): sensitivity of (u, w) to the pixel (u_px, v_px) of each point.

    Returns
    -------
    (range, slope, var_range, var_slope, rms, n_used, reason)
        ``reason`` is ``""`` when the stripe is one smooth surface the noise explains, otherwise it
        starts with ``too_few_points``, ``grazing`` (pass 1's slope beyond ``grazing`` radians) or
        ``edge``.
    """

    def failed(why, rms=np.nan, n_used=0):
        return np.nan, np.nan, np.nan, np.nan, rms, n_used, why

    def too_few(x):
        left, right = np.count_nonzero(x < 0), np.count_nonzero(x > 0)
        if len(x) >= min_points and min(left, right) >= 3 and min(-x.min(), x.max()) >= 0.5 * window:
            return ""
        return (
            f"too_few_points: {left} + {right} seen points within {window * 1e3:.1f} mm of the crossing, "
            f"covering {x.min(initial=0) * 1e3:.2f} to {x.max(initial=0) * 1e3:.2f} mm"
        )

    near = np.abs(u) <= window
    if why := too_few(u[near]):
        return failed(why)
    c, _, _ = _quadratic_fit(u[near], w[near], window)
    phi = math.atan(c[1])
    if abs(phi) > grazing:  # the incidence is at least this stripe's slope angle
        return failed(
            f"grazing: the beam meets the surface more than {math.degrees(abs(phi)):.1f} deg from its "
            f"normal (limit {math.degrees(grazing):.1f} deg)"
        )
    cp, sp = math.cos(phi), math.sin(phi)
    xi = cp * u + sp * (w - c[0])
    near = np.abs(xi) <= window
    if why := too_few(xi[near]):
        return failed(why)
    xi, eta, sens = xi[near], (cp * (w - c[0]) - sp * u)[near], sens[near]
    e, res, inv_diag = _quadratic_fit(xi, eta, window)
    rms = math.sqrt(res @ res / len(res))
    # Predicted residual std of each point: the pixel noise mapped through the triangulation onto
    # eta - eta'(xi) xi, the curve's residual direction (first order).
    slope = e[1] + 2.0 * e[2] * xi
    g = (cp * sens[:, 1, :] - sp * sens[:, 0, :]) - slope[:, None] * (cp * sens[:, 0, :] + sp * sens[:, 1, :])
    sigma2 = noise_px**2 * np.einsum("ij,ij->i", g, g)
    sigma_rms = math.sqrt(sigma2.mean())
    if rms > 1.5 * sigma_rms + abs_tol or np.abs(res).max() > 5.0 * math.sqrt(sigma2.max()) + 3 * abs_tol:
        return failed(
            f"edge: fit residual {rms * 1e6:.1f} um RMS, the noise explains {sigma_rms * 1e6:.1f} um",
            rms,
            len(res),
        )
    var = max(float(res @ res) / max(len(res) - 3, 1), sigma_rms**2)
    # The crossing is where the curve meets the laser axis u = xi cos(phi) - eta sin(phi) = 0:
    # xi = eta tan(phi), a fixed point that converges at once since eta and e1 are small.
    xi0 = 0.0
    for _ in range(4):
        xi0 = (e[0] + e[1] * xi0 + e[2] * xi0**2) * sp / cp
    eta0 = e[0] + e[1] * xi0 + e[2] * xi0**2
    psi = phi + math.atan(e[1] + 2.0 * e[2] * xi0)  # tangent angle in the (u, w) plane
    range_k = c[0] + sp * xi0 + cp * eta0
    var_range = var * inv_diag[0] / cp**2
    var_slope = var * inv_diag[1] / math.cos(psi) ** 4
    return float(range_k), math.tan(psi), var_range, var_slope, rms, len(res), ""


def measure_cross(
    mesh,
    laser_pose,
    camera_pose,
    camera: Camera | None = None,
    noise_px: float = 0.0,
    rng=None,
    *,
    window: float = 3e-3,
    fan_deg: float = 10.0,
    grazing_deg: float = 75.0,
    min_points: int = 8,
    min_triangulation_deg: float = 5.0,
    abs_tol: float = 1e-5,
    max_angle_std_deg: float = 1.5,
) -> CrossMeasurement:
    """Simulate one cross-laser measurement and estimate range, point and inward normal.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object, in the same frame as the poses.
    laser_pose : (4, 4) float
        Laser frame ``T_L``: beam along ``+z_L``, light planes x-z and y-z.
    camera_pose : (4, 4) float
        Camera frame ``T_C`` with OpenCV axes (optical axis ``+z_C``).
    camera : Camera, optional
        Intrinsics; :meth:`Camera.default` when omitted.
    noise_px : float
        Standard deviation of the stripe-centre detection, pixels (isotropic); 0 is exact.
    rng : numpy.random.Generator or int, optional
        Noise source (or its seed).
    window : float
        Half-width (metres, along each stripe) of the neighbourhood of the crossing used in the fits.
    fan_deg : float
        Half-angle of each light plane's fan (degrees). The part of it that lights the window is
        sampled with about one ray per image pixel, as a stripe detector gives one centre per pixel.
    grazing_deg : float
        Largest accepted angle between the normal and the beam, and between the normal and the
        camera's line of sight (degrees).
    min_points : int
        Fewest stripe points per stripe inside the window (at least 3 on each side of the crossing).
    min_triangulation_deg : float
        Smallest accepted angle between the camera's line of sight and a light plane (degrees).
    abs_tol : float
        Fit residual (metres) tolerated beyond the noise: the facets of a smooth shape's mesh. A kink
        of angle ``k`` at the crossing leaves about ``0.03 * window * k`` of residual, so the default
        (10 um for a 3 mm window) rejects creases sharper than about 6 degrees when noise-free.
    max_angle_std_deg : float
        Largest accepted normal uncertainty ``angle_std`` (degrees). Beyond it the stripes are too
        noisy (long range, short baseline) for the residual test to tell a crease from a curve: the
        smallest crease the test detects grows with the noise, as ``angle_std`` does.

    Returns
    -------
    CrossMeasurement
        ``valid=False`` with a ``reason`` (see :data:`REASONS`) instead of any doubtful answer.

    Raises
    ------
    GraspError
        An empty mesh, a pose that is not a rigid transform, bad options.

    Warns
    -----
    UserWarning
        Once per mesh (version) when it is not watertight.
    RuntimeWarning
        When embreex is missing and trimesh's pure-Python ray backend is used (slow).
    """
    caster = ray_caster(mesh)
    T_L = as_pose(laser_pose, "laser_pose")
    T_C = as_pose(camera_pose, "camera_pose")
    camera = Camera.default() if camera is None else camera
    if not isinstance(camera, Camera):
        raise GraspError(f"camera must be a graspopt.Camera, got {type(camera).__name__}")
    if not (np.isfinite(noise_px) and noise_px >= 0):
        raise GraspError(f"noise_px must be finite and >= 0, got {noise_px!r}")
    if not (np.isfinite(window) and window > 0):
        raise GraspError(f"window must be positive, got {window!r}")
    if not (0 < fan_deg < 60):
        raise GraspError(f"fan_deg must be in (0, 60), got {fan_deg!r}")
    if min_points < 3:
        raise GraspError(f"min_points must be >= 3, got {min_points!r}")

    o, R_L = T_L[:3, 3], T_L[:3, :3]
    c, R_C = T_C[:3, 3], T_C[:3, :3]
    ex, ey, ez = R_L.T

    # 1. Light. The laser axis finds the crossing; then only the part of each fan that can light
    # the neighbourhood of the crossing is simulated (|lateral| <= 1.25 window, on surfaces up to
    # 75 deg steep), with about one ray per image pixel along the stripe (f rays per radian at a
    # camera distance close to the range) and at most 2 * MAX_RAYS_PER_SIDE + 1 rays per stripe.
    _, r0 = caster.first_hits(o[None], ez[None])
    r0 = float(r0[0])
    if not math.isfinite(r0):
        return _invalid("missed: the laser axis does not hit the object")
    reach = 1.25 * window
    half_tan = min(math.tan(math.radians(fan_deg)), reach / max(r0 - 3.75 * reach, 0.2 * r0))
    per_side = int(np.clip(half_tan * max(camera.fx, camera.fy), 10, MAX_RAYS_PER_SIDE))
    n_rays = 2 * per_side + 1
    centre = per_side
    t = np.linspace(-half_tan, half_tan, n_rays)[:, None]
    dirs = np.concatenate([ez + t * ex, ez + t * ey])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lit, _ = caster.first_hits(np.broadcast_to(o, dirs.shape).copy(), dirs)
    if not np.isfinite(lit[centre, 0]):
        return _invalid("missed: the crossing ray found no surface")
    stripe = np.repeat([0, 1], n_rays)
    lateral = np.where(stripe == 0, (lit - o) @ ex, (lit - o) @ ey)  # NaN where a ray missed
    with np.errstate(invalid="ignore"):
        cand = np.flatnonzero(np.abs(lateral) <= 1.25 * window)  # only the neighbourhood matters
    cand = cand[cand != n_rays + centre]  # the axis ray once, in stripe x

    # 2. Visibility: in the image, in front of the camera, nothing in between.
    sight = lit[cand] - c
    dist = np.linalg.norm(sight, axis=1)
    pixels, depth = camera.project(sight @ R_C)
    in_view = camera.in_image(pixels) & (depth > 0)
    k_centre = int(np.searchsorted(cand, centre))
    if not in_view[k_centre]:
        return _invalid("outside_image: the crossing point is outside the camera image or behind it")
    cand, sight, dist, pixels = cand[in_view], sight[in_view], dist[in_view], pixels[in_view]
    k_centre = int(np.searchsorted(cand, centre))
    sight /= dist[:, None]
    _, first = caster.first_hits(np.broadcast_to(c, sight.shape).copy(), sight)
    seen = first >= dist - (1e-6 + 1e-5 * dist)
    if not seen[k_centre]:
        return _invalid("occluded: the crossing point is hidden from the camera by the object")

    # 3.-4. Noisy stripe centres, triangulated back onto their light plane.
    pixels = pixels[seen]
    k_centre = int(np.searchsorted(cand[seen], centre))
    which = stripe[cand[seen]]
    if noise_px > 0:
        pixels = pixels + _rng(rng).normal(0.0, noise_px, pixels.shape)
    d = camera.back_project(pixels) @ R_C.T
    n_plane = np.where((which == 0)[:, None], ey, ex)  # stripe x: x-z plane, normal y_L
    nd = np.einsum("ij,ij->i", d, n_plane)
    sin_tri = np.abs(nd) / np.linalg.norm(d, axis=1)
    if sin_tri[k_centre] < math.sin(math.radians(min_triangulation_deg)):
        return _invalid(
            f"no_baseline: the camera sees the crossing within {min_triangulation_deg} deg of a light "
            "plane; triangulation is ill-conditioned"
        )
    keep = sin_tri >= math.sin(math.radians(min_triangulation_deg))
    d, nd, n_plane, which = d[keep], nd[keep], n_plane[keep], which[keep]
    scale = (n_plane @ (o - c)) / nd
    pts = c + scale[:, None] * d
    local = (pts - o) @ R_L
    # Sensitivity of the point to its pixel, d P / d u_px = s (a - d (n.a) / (n.d)) with
    # a = R_C e_x / f_x (likewise v_px), kept as the (lateral, along-beam) laser coordinates.
    sens = np.empty((len(d), 3, 2))
    for j, a in enumerate((R_C[:, 0] / camera.fx, R_C[:, 1] / camera.fy)):
        dP = scale[:, None] * (a - d * ((n_plane @ a) / nd)[:, None])
        sens[:, :, j] = dP @ R_L
    stripes, fits = [], []
    for k in (0, 1):
        on = which == k
        if k == 1:
            on[k_centre] = True  # the crossing point belongs to both stripes
        stripes.append(pts[on])
        fit = _stripe_fit(
            local[on, k],
            local[on, 2],
            sens[on][:, [k, 2], :],
            noise_px,
            window,
            abs_tol,
            min_points,
            math.radians(grazing_deg),
        )
        if fit[-1]:
            head, detail = fit[-1].split(": ", 1)
            return _invalid(f"{head}: stripe {'xy'[k]}: {detail}", stripes=tuple(stripes))
        fits.append(fit)
    stripes = tuple(stripes)

    (range_a, slope_a, var_a, var_sa, rms_a, n_a, _), (range_b, slope_b, var_b, var_sb, rms_b, n_b, _) = fits
    var = np.array([var_a, var_b])
    if abs(range_a - range_b) > 4.0 * np.sqrt(var.sum()) + abs_tol:
        return _invalid(
            f"edge: the stripes disagree on the range at the crossing ({range_a * 1e3:.3f} vs "
            f"{range_b * 1e3:.3f} mm)",
            stripes=stripes,
        )
    weights = 1.0 / var if np.all(var > 0) else np.ones(2)
    range_est = float(weights @ [range_a, range_b] / weights.sum())
    range_std = float(np.sqrt(1.0 / weights.sum())) if np.all(var > 0) else 0.0

    m = np.array([-slope_a, -slope_b, 1.0])
    m_norm = np.linalg.norm(m)
    n_local = m / m_norm
    normal = R_L @ n_local
    # d n / d(a1, b1) = (I - n n^T) [-e_x, -e_y] / |m|, in the laser frame.
    J = -(np.eye(3) - np.outer(n_local, n_local))[:, :2] / m_norm
    angle_std = float(np.sqrt(np.trace(J @ np.diag([var_sa, var_sb]) @ J.T)))
    point = o + range_est * ez
    incidence = float(np.arccos(np.clip(n_local[2], -1.0, 1.0)))
    line_of_sight = (point - c) / np.linalg.norm(point - c)
    view_angle = float(np.arccos(np.clip(normal @ line_of_sight, -1.0, 1.0)))
    known = {
        "range_std": range_std,
        "angle_std": angle_std,
        "rms": float(np.hypot(rms_a, rms_b) / np.sqrt(2.0)),
        "incidence": incidence,
        "view_angle": view_angle,
        "n_points": (n_a, n_b),
    }
    if angle_std > math.radians(max_angle_std_deg):
        return _invalid(
            f"uncertain: the normal's standard deviation {np.degrees(angle_std):.2f} deg exceeds "
            f"{max_angle_std_deg} deg",
            stripes=stripes,
            **known,
        )
    limit = math.radians(grazing_deg)
    for angle, what in ((incidence, "the beam meets"), (view_angle, "the camera sees")):
        if angle > limit:
            return _invalid(
                f"grazing: {what} the surface {np.degrees(angle):.1f} deg from its normal "
                f"(limit {grazing_deg} deg)",
                stripes=stripes,
                **known,
            )
    return CrossMeasurement(True, "", point, normal, range_est, stripes=stripes, **known)


def measure_with_hand(
    hand, q, mesh, noise_px: float = 0.2, rng=None, camera: Camera | None = None, **options
) -> CrossMeasurement:
    """Cross measurement with the sensor poses from the hand's forward kinematics.

    Parameters
    ----------
    hand : graspopt.Hand
        A hand with sensing fingers ``hand.sensors["laser"]`` and ``hand.sensors["eye"]``.
    q : (nq,) float
        Hand configuration.
    mesh : trimesh.Trimesh
        The object in the hand (base) frame.
    noise_px, rng, camera, **options
        As in :func:`measure_cross`.

    Returns
    -------
    CrossMeasurement
        In the hand frame.
    """
    laser_frame, camera_frame = sensor_frames(hand)
    return measure_cross(
        mesh,
        hand.frame_pose(q, laser_frame),
        hand.frame_pose(q, camera_frame),
        camera=camera,
        noise_px=noise_px,
        rng=rng,
        **options,
    )


def sensor_frames(hand) -> tuple[str, str]:
    """Names of the hand's laser and camera frames."""
    sensors = getattr(hand, "sensors", None) or {}
    if "laser" not in sensors or "eye" not in sensors:
        raise GraspError(f"hand has no 'laser' and 'eye' sensing fingers (sensors: {sorted(sensors)})")
    return sensors["laser"].tip_frame, sensors["eye"].tip_frame
