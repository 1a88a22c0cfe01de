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

import functools
import math
import weakref
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from .._validate import as_count, as_real
from ..errors import GraspError
from .camera import Camera, as_camera, as_pose, twisted_pose
from .rays import first_distances_among, first_hits_among, ray_caster
from .sensor_errors import SensorErrors, as_sensor_errors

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

_EYE3 = np.eye(3)
_EYE3.setflags(write=False)

# The error models when none is given (immutable, so made once): measure_cross's and measure_with_hand's.
_EXACT = SensorErrors.exact()
_DEFAULT_ERRORS = SensorErrors()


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
    covariance : (4, 4) float
        Predicted covariance of ``(range, normal)`` (metres, unit vector; the normal block has rank
        2, in the tangent plane): the first-order sum of :attr:`budget`'s terms.
    budget : dict
        ``{term: (4, 4) covariance}`` per error source: ``"stripe"`` (detection noise),
        ``"calibration"``, ``"encoder"`` (see :class:`~graspopt.vision.SensorErrors`) and
        ``"surface"`` (the fit residual the noise does not explain: facets, a crease).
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
    covariance: np.ndarray = field(default_factory=lambda: np.full((4, 4), np.nan), repr=False)
    budget: dict = field(default_factory=dict, repr=False)


def _invalid(reason: str, stripes=None, **known) -> CrossMeasurement:
    nan3 = np.full(3, np.nan)
    empty = (np.empty((0, 3)), np.empty((0, 3)))
    return CrossMeasurement(False, reason, nan3, nan3, np.nan, stripes=stripes or empty, **known)


def _row_norms(x) -> np.ndarray:
    """Euclidean norm of each row of ``x`` (k, 3), as ``np.linalg.norm(x, axis=1)`` computes it."""
    return np.sqrt(np.add.reduce(x * x, axis=1))  # the sums of x.sum(axis=1), without its wrapper


def _tangent_trace(covariance) -> float:
    """``np.trace(covariance[1:, 1:])`` of a (4, 4) covariance: the normal's variance, summed as NumPy sums
    three terms (from 0, in order)."""
    return 0.0 + float(covariance[1, 1]) + float(covariance[2, 2]) + float(covariance[3, 3])


def _rng(rng) -> np.random.Generator:
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def _quadratic_fit(x, y, window, residuals: bool = True):
    """Least-squares ``y = e0 + e1 x + e2 x^2``.

    Returns the coefficients ``[e0, e1, e2]``, the residuals (k,) (None without ``residuals``) and
    the diagonal of ``(A^T A)^-1`` (the coefficient variances per unit residual variance). The
    normal equations are formed from power sums of ``s = x / window`` (well conditioned) and
    inverted in closed form: the arrays are small, so this is several times faster than generic
    linear algebra.
    """
    s = x / window
    s2 = s * s
    # (np.add.reduce: the sums of ndarray.sum, without its wrapper)
    n, s1, m2, m3, m4 = float(len(s)), float(np.add.reduce(s)), float(s @ s), float(s2 @ s), float(s2 @ s2)
    t0, t1, t2 = float(np.add.reduce(y)), float(s @ y), float(s2 @ y)
    # Adjugate of the symmetric matrix [[n, s1, m2], [s1, m2, m3], [m2, m3, m4]].
    a00, a01, a02 = m2 * m4 - m3 * m3, m2 * m3 - s1 * m4, s1 * m3 - m2 * m2
    a11, a12, a22 = n * m4 - m2 * m2, s1 * m2 - n * m3, n * m2 - s1 * s1
    det = n * a00 + s1 * a01 + m2 * a02
    e0 = (a00 * t0 + a01 * t1 + a02 * t2) / det
    e1 = (a01 * t0 + a11 * t1 + a12 * t2) / det
    e2 = (a02 * t0 + a12 * t1 + a22 * t2) / det
    res = y - (e0 + e1 * s + e2 * s2) if residuals else None
    return [e0, e1 / window, e2 / window**2], res, (a00 / det, a11 / det / window**2)


# A crease of angle k at the crossing, fitted by a quadratic over |u| <= W, leaves an RMS residual of
# _CREASE_RMS * k * W (the Legendre expansion of |s| on [-1, 1]), shifts the fitted slope by up to k / 2
# and the fitted range by about _CREASE_RANGE times that residual.
_CREASE_RMS = 0.036
_CREASE_RANGE = 2.6


class _Fit(NamedTuple):
    range: float
    slope: float
    var_range: float  # from the stripe noise
    var_slope: float
    rms: float
    n_used: int
    surface_var_range: float  # from the residual the noise does not explain
    surface_var_slope: float
    frame: tuple  # (c0, phi): pass 1's range and slope angle, the frame of pass 2
    used: np.ndarray  # indices of the points of pass 2 among the stripe's points


def _stripe_fit(u, w, sens, sigma, window, abs_tol, min_points, grazing):
    """Range and slope of one stripe at the crossing, from a local quadratic fit in its tangent frame.

    The stripe is the curve ``w(u)`` in its light plane (``u`` lateral, ``w`` along the beam; the
    crossing is at ``u = 0``). Pass 1 fits ``w = c0 + c1 u + c2 u^2`` over ``|u| <= window``. Fitting
    ``w(u)`` on a tilted surface has a curvature bias in the slope (the cubic term, which grows with
    the tilt), so pass 2 refits in the tangent frame of pass 1 at ``X0 = (0, c0)``: ``xi`` along the
    tangent, ``eta`` along the normal, ``eta = e0 + e1 xi + e2 xi^2`` over ``|xi| <= window``, where
    the curve is nearly flat and the window symmetric in arc length about the crossing.

    ``sens`` (k, 2, 2): sensitivity of (u, w) to the pixel (u_px, v_px) of each point; ``sigma`` (k,):
    each point's stripe-centre noise, pixels.

    Returns
    -------
    _Fit or str
        The fit, or why the stripe is not one smooth surface the noise explains (``too_few_points``,
        ``grazing``: pass 1's slope beyond ``grazing`` radians, or ``edge``).
    """

    def too_few(x):
        left, right = np.count_nonzero(x < 0), np.count_nonzero(x > 0)
        if (
            len(x) >= min_points
            and min(left, right) >= 3
            and min(-np.minimum.reduce(x), np.maximum.reduce(x)) >= 0.5 * window
        ):
            return ""
        return (
            f"too_few_points: {left} + {right} seen points within {window * 1e3:.1f} mm of the crossing, "
            f"covering {x.min(initial=0) * 1e3:.2f} to {x.max(initial=0) * 1e3:.2f} mm"
        )

    near = np.abs(u) <= window
    if why := too_few(u[near]):
        return why
    c, _, _ = _quadratic_fit(u[near], w[near], window, residuals=False)
    phi = math.atan(c[1])
    if abs(phi) > grazing:  # the incidence is at least this stripe's slope angle
        return (
            f"grazing: the beam meets the surface more than {math.degrees(abs(phi)):.1f} deg from its "
            f"normal (limit {math.degrees(grazing):.1f} deg)"
        )
    cp, sp = math.cos(phi), math.sin(phi)
    w = w - c[0]
    xi = cp * u + sp * w
    near = np.abs(xi) <= window
    xi = xi[near]
    if why := too_few(xi):
        return why
    used = np.flatnonzero(near)
    eta, sens, sigma = cp * w[near] - sp * u[near], sens[near], sigma[near]
    e, res, inv_diag = _quadratic_fit(xi, eta, window)
    rms = math.sqrt(res @ res / len(res))
    # Predicted residual std of each point: the pixel noise mapped through the triangulation onto
    # eta - eta'(xi) xi, the curve's residual direction (first order).
    slope = e[1] + 2.0 * e[2] * xi
    g = (cp * sens[:, 1, :] - sp * sens[:, 0, :]) - slope[:, None] * (cp * sens[:, 0, :] + sp * sens[:, 1, :])
    sigma2 = sigma**2 * np.einsum("ij,ij->i", g, g)
    sigma_rms = math.sqrt(np.add.reduce(sigma2) / len(sigma2))  # the mean, without np.mean's dispatch
    worst, sigma2_max = np.maximum.reduce(np.abs(res)), np.maximum.reduce(sigma2)
    if rms > 1.5 * sigma_rms + abs_tol or worst > 5.0 * math.sqrt(sigma2_max) + 3 * abs_tol:
        return f"edge: fit residual {rms * 1e6:.1f} um RMS, the noise explains {sigma_rms * 1e6:.1f} um"
    # The misfit beyond what the noise explains, less three standard deviations of the noise's own
    # mean square (relative std sqrt(2 / n)), so that pure noise leaves none.
    excess = math.sqrt(max(rms**2 - sigma_rms**2 * (1.0 + 3.0 * math.sqrt(2.0 / len(res))), 0.0))
    # The crossing is where the curve meets the laser axis u = xi cos(phi) - eta sin(phi) = 0:
    # xi = eta tan(phi), a fixed point that converges at once since eta and e1 are small.
    xi0 = 0.0
    for _ in range(4):
        xi0 = (e[0] + e[1] * xi0 + e[2] * xi0**2) * sp / cp
    eta0 = e[0] + e[1] * xi0 + e[2] * xi0**2
    psi = phi + math.atan(e[1] + 2.0 * e[2] * xi0)  # tangent angle in the (u, w) plane
    range_k = c[0] + sp * xi0 + cp * eta0
    to_range, to_slope = 1.0 / cp**2, 1.0 / math.cos(psi) ** 4
    return _Fit(
        float(range_k),
        math.tan(psi),
        sigma_rms**2 * inv_diag[0] * to_range,
        sigma_rms**2 * inv_diag[1] * to_slope,
        rms,
        len(res),
        (_CREASE_RANGE * excess) ** 2 * to_range,
        (excess / (2 * _CREASE_RMS * window)) ** 2 * to_slope,
        (c[0], phi),
        used,
    )


def _hit_normals(casters, source, faces):
    """The outward normals ``(k, 3)`` of hit faces ``faces (k,)`` of casters ``source (k,)`` (NaN where
    nothing is hit, ``source`` -1), as :func:`first_hits_among` reports the hits."""
    if (source == 0).all():  # usually: all on the object
        return casters[0].face_normals[faces]
    normals = np.full((len(faces), 3), np.nan)
    for k, caster in enumerate(casters):
        on = source == k
        if on.any():  # the hand's caster makes its normals at the first need (often none)
            normals[on] = caster.face_normals[faces[on]]
    return normals


def _estimate(rays, sigma, which, k_centre, T_L, T_C, camera, gates):
    """Range and inward normal from stripe pixels, triangulated with the (believed) poses ``T_L, T_C``.

    ``rays`` (k, 3): the camera-frame rays of the pixels (:meth:`Camera.back_project`), with their
    noise ``sigma`` (k,) and stripe ``which`` (k,), stripe x's points first; the crossing point is
    ``rays[k_centre]`` (in stripe x) and again last (in stripe y).

    Returns ``(range, normal (3,), fits, stripes)`` or a reason string.
    """
    window, crease_tol, min_points, grazing, min_tri = gates
    o, R_L, c, R_C = T_L[:3, 3], T_L[:3, :3], T_C[:3, 3], T_C[:3, :3]
    ex, ey = R_L[:, 0], R_L[:, 1]
    d = rays @ R_C.T
    split = int(np.searchsorted(which, 1))  # stripe x's points first, in the x-z plane (normal y_L)
    n_plane = np.empty(d.shape)
    n_plane[:split], n_plane[split:] = ey, ex
    nd = np.einsum("ij,ij->i", d, n_plane)
    sin_tri = np.abs(nd) / _row_norms(d)
    if sin_tri[k_centre] < math.sin(min_tri):
        return (
            f"no_baseline: the camera sees the crossing within {math.degrees(min_tri):.1f} deg of a light "
            "plane; triangulation is ill-conditioned"
        )
    keep = sin_tri >= math.sin(min_tri)
    keep[k_centre] = keep[-1] = True
    kept = np.flatnonzero(keep)
    if len(kept) < len(keep):
        d, nd, n_plane, which, sigma = d[keep], nd[keep], n_plane[keep], which[keep], sigma[keep]
        k_centre = int(np.count_nonzero(keep[:k_centre]))
    scale = (n_plane @ (o - c)) / nd
    pts = c + scale[:, None] * d
    local = (pts - o) @ R_L
    # Sensitivity of the point to its pixel, d P / d u_px = s (a - d (n.a) / (n.d)) with
    # a = R_C e_x / f_x (likewise v_px), kept as the (lateral, along-beam) laser coordinates.
    sens = np.empty((len(d), 3, 2))
    for j, a in enumerate((R_C[:, 0] / camera.fx, R_C[:, 1] / camera.fy)):
        dP = scale[:, None] * (a - d * ((n_plane @ a) / nd)[:, None])
        sens[:, :, j] = dP @ R_L
    stripes, fits, members = [], [], []
    split = int(np.searchsorted(which, 1))  # stripe x's points come first
    for k, on in enumerate((slice(0, split), slice(split, None))):
        stripes.append(pts[on])
        members.append(kept[on])
        fit = _stripe_fit(
            local[on, k],
            local[on, 2],
            sens[on, [k, 2], :],
            sigma[on],
            window,
            crease_tol,
            min_points,
            grazing,
        )
        if isinstance(fit, str):
            head, detail = fit.split(": ", 1)
            return f"{head}: stripe {'xy'[k]}: {detail}"
        fits.append(fit)
    total = np.array([f.var_range + f.surface_var_range for f in fits])
    weights = 1.0 / total if total[0] > 0 and total[1] > 0 else np.full(2, 0.5)
    range_est = float(weights @ [fits[0].range, fits[1].range] / weights.sum())
    m = np.array([-fits[0].slope, -fits[1].slope, 1.0])
    # Each fit's points, as indices into ``pixels``.
    selections = tuple(members[k][fits[k].used] for k in (0, 1))
    normal = R_L @ (m / math.sqrt(m @ m))
    return range_est, normal, fits, (weights / weights.sum(), tuple(stripes), selections)


def _noise_covariances(fits, weights, m_local, R_L) -> dict:
    """(4, 4) covariances of (range, normal) from the fits' own variances: ``"stripe"`` (the noise) and
    ``"surface"`` (the misfit beyond it)."""
    length = math.sqrt(m_local @ m_local)
    n_local = m_local / length
    # d n / d(a1, b1) = -(I - n n^T) [e_x, e_y] / |m|, in the laser frame.
    J = R_L @ (-(_EYE3 - n_local[:, None] * n_local)[:, :2] / length)  # np.outer's products
    out = {}
    for term, var_r, var_s in (
        ("stripe", [f.var_range for f in fits], [f.var_slope for f in fits]),
        ("surface", [f.surface_var_range for f in fits], [f.surface_var_slope for f in fits]),
    ):
        cov = np.zeros((4, 4))
        cov[0, 0] = float(weights**2 @ np.array(var_r))
        cov[1:, 1:] = J @ np.diag(var_s) @ J.T
        out[term] = cov
    return out


def measure_cross(
    mesh,
    laser_pose,
    camera_pose,
    camera: Camera | None = None,
    noise_px: float | None = None,
    rng=None,
    *,
    errors: SensorErrors | None = None,
    occluders=None,
    window: float = 3e-3,
    fan_deg: float = 30.0,
    grazing_deg: float = 75.0,
    min_points: int = 8,
    min_triangulation_deg: float = 5.0,
    crease_deg: float = 20.0,
    max_angle_std_deg: float = 1.5,
    _actual=None,
    _pose_terms=None,
    _rigid_poses: bool = False,
) -> CrossMeasurement:
    """Simulate one cross-laser measurement and estimate range, point and inward normal.

    (Over 100 lines: the paper's measurement, from rays and stripes to fits, triangulation and gates, is one
    sequence sharing its arrays.)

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
    noise_px : float, optional
        Stripe-centre noise, pixels: shorthand for ``errors.stripe_px`` (it overrides it).
    rng : numpy.random.Generator or int, optional
        Source of every random error (or its seed).
    errors : SensorErrors, optional
        The error model; without it the measurement is exact but for ``noise_px``. The laser and
        camera poses are the believed ones; the light and the image come from poses off by the
        calibration error, drawn once per call.
    occluders : trimesh.Trimesh, optional
        Other bodies in the scene (the hand's links, :func:`graspopt.vision.hand_occluders`) that
        block the light and the view. The laser lights them too (their stripe is seen, and fails the
        fit as a depth step).
    window : float
        Half-width (metres, along each stripe) of the neighbourhood of the crossing used in the fits.
    fan_deg : float
        Half-angle of each light plane's fan (degrees; a cross-line laser module's fan is 60 to 90 deg
        wide). The part of it that lights the window is sampled with about one ray per image pixel.
    grazing_deg : float
        Largest accepted angle between the normal and the beam, and between the normal and the
        camera's line of sight (degrees).
    min_points : int
        Fewest stripe points per stripe inside the window (at least 3 on each side of the crossing).
    min_triangulation_deg : float
        Smallest accepted angle between the camera's line of sight and a light plane (degrees).
    crease_deg : float
        Largest crease (degrees) within the window accepted as one surface: a tessellated smooth
        shape's facets pass, a box's edge does not. It sets the fit residual tolerated beyond the
        noise, ``0.036 * window * tan(crease_deg)`` (15 um for a 3 mm window at 8 deg); the misfit
        that remains is carried into the covariance (term ``"surface"``).
    max_angle_std_deg : float
        Largest accepted normal uncertainty from the stripe noise (degrees). Beyond it the stripes
        are too noisy (long range, short baseline) for the residual test to tell a crease from a
        curve.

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
    if _rigid_poses:  # the hand's forward kinematics (measure_with_hand): rigid by construction
        T_L, T_C = laser_pose, camera_pose
    else:
        T_L = as_pose(laser_pose, "laser_pose")
        T_C = as_pose(camera_pose, "camera_pose")
    camera = as_camera(camera)
    errors = as_sensor_errors(errors, _EXACT)
    if noise_px is not None:
        errors = replace(errors, stripe_px=as_real(noise_px, "noise_px", low=0.0))
    as_real(window, "window", low=0.0, low_open=True)
    if not (0 < as_real(fan_deg, "fan_deg") < 60):
        raise GraspError(f"fan_deg must be in (0, 60), got {fan_deg!r}")
    as_count(min_points, "min_points", low=3)
    if not (0 <= as_real(crease_deg, "crease_deg") < 45):
        raise GraspError(f"crease_deg must be in [0, 45), got {crease_deg!r}")
    gen = _rng(rng)
    blockers = () if occluders is None else (ray_caster(occluders),)
    terms = dict(_pose_terms or {})
    terms["calibration"] = _calibration_terms(errors)
    if _actual is None:
        _actual = (T_L, T_C)
    act_L, act_C = _actual
    if terms["calibration"] is not None and errors.calibration_mm + errors.calibration_deg > 0:
        cal_L, cal_C = terms["calibration"]
        draw = gen.normal(size=cal_L.shape[1])
        act_L, act_C = twisted_pose(act_L, cal_L @ draw), twisted_pose(act_C, cal_C @ draw)
    gates = (
        window,
        _CREASE_RMS * window * math.tan(math.radians(crease_deg)),
        min_points,
        math.radians(grazing_deg),
        math.radians(min_triangulation_deg),
    )

    seen = _stripe_pixels(caster, blockers, act_L, act_C, camera, errors, window, fan_deg, gen)
    if isinstance(seen, str):
        return _invalid(seen)
    pixels, sigma, which, k_centre = seen
    # The crossing point belongs to both stripes: it is triangulated on each light plane (the two
    # agree only when the believed poses are the true ones).
    again = slice(k_centre, k_centre + 1)
    pixels, sigma, which = (
        np.concatenate([pixels, pixels[again]]),
        np.concatenate([sigma, sigma[again]]),
        np.concatenate([which, [1]]),
    )
    rays = camera.back_project(pixels)
    result = _estimate(rays, sigma, which, k_centre, T_L, T_C, camera, gates)
    if isinstance(result, str):
        return _invalid(result)
    range_est, normal, fits, (weights, stripes, selections) = result
    R_L, o, ez = T_L[:3, :3], T_L[:3, 3], T_L[:3, 2]
    m_local = np.array([-fits[0].slope, -fits[1].slope, 1.0])
    budget = _noise_covariances(fits, weights, m_local, R_L)
    # The two stripes' ranges at the crossing must agree within what the errors explain (their
    # noise, their misfit and the pose errors, which move the two light planes differently).
    var_gap = sum(f.var_range + f.surface_var_range for f in fits)
    if any(columns is not None for columns in terms.values()):
        J_L, J_C = _pose_jacobians(caster, rays, which, T_L, T_C, fits, weights, selections)
        for name, columns in terms.items():
            if columns is not None:
                J = J_L @ columns[0] + J_C @ columns[1]
                budget[name] = J[:4] @ J[:4].T
                var_gap += float(J[4] @ J[4])
    if abs(fits[0].range - fits[1].range) > 4.0 * math.sqrt(var_gap) + gates[1]:
        return _invalid(
            f"edge: the stripes disagree on the range at the crossing ({fits[0].range * 1e3:.3f} vs "
            f"{fits[1].range * 1e3:.3f} mm)"
        )
    covariance = sum(budget.values())
    range_std = float(np.sqrt(covariance[0, 0]))
    angle_std = float(np.sqrt(max(_tangent_trace(covariance), 0.0)))
    point = o + range_est * ez
    incidence = float(np.arccos(min(max(normal @ ez, -1.0), 1.0)))
    sight = point - T_C[:3, 3]
    view_angle = float(np.arccos(min(max(normal @ (sight / math.sqrt(sight @ sight)), -1.0), 1.0)))
    known = {
        "range_std": range_std,
        "angle_std": angle_std,
        "rms": float(np.hypot(fits[0].rms, fits[1].rms) / np.sqrt(2.0)),
        "incidence": incidence,
        "view_angle": view_angle,
        "n_points": (fits[0].n_used, fits[1].n_used),
        "stripes": stripes,
        "covariance": covariance,
        "budget": budget,
    }
    noise_angle = math.sqrt(max(_tangent_trace(budget["stripe"]), 0.0))
    if noise_angle > math.radians(max_angle_std_deg):
        return _invalid(
            f"uncertain: the normal's standard deviation from the stripe noise {np.degrees(noise_angle):.2f} "
            f"deg exceeds {max_angle_std_deg} deg",
            **known,
        )
    for angle, what in ((incidence, "the beam meets"), (view_angle, "the camera sees")):
        if angle > math.radians(grazing_deg):
            return _invalid(
                f"grazing: {what} the surface {np.degrees(angle):.1f} deg from its normal "
                f"(limit {grazing_deg} deg)",
                **known,
            )
    return CrossMeasurement(True, "", point, normal, range_est, **known)


def _stripe_pixels(caster, blockers, T_L, T_C, camera, errors, window, fan_deg, gen):
    """Light the scene from ``T_L`` and image it from ``T_C`` (the actual poses).

    Returns the noisy stripe-centre pixels ``(k, 2)``, their noise ``(k,)`` (pixels), their stripe
    (0: x, 1: y) and the index of the crossing point; or why there is no measurement.
    """
    o, R_L = T_L[:3, 3], T_L[:3, :3]
    c, R_C = T_C[:3, 3], T_C[:3, :3]
    ex, ey, ez = R_L.T
    scene = (caster, *blockers)
    # 1. Light. The laser axis finds the crossing; then only the part of each fan that can light
    # the neighbourhood of the crossing is simulated (|lateral| <= 1.25 window, on surfaces up to
    # 75 deg steep), with about one ray per image pixel along the stripe (f rays per radian at a
    # camera distance close to the range) and at most 2 * MAX_RAYS_PER_SIDE + 1 rays per stripe.
    r0, source, _ = first_distances_among(scene, o[None], ez[None])
    r0 = float(r0[0])
    if not math.isfinite(r0):
        return "missed: the laser axis does not hit the object"
    if source[0] != 0:
        return "occluded: the laser beam is blocked by the hand before it reaches the object"
    reach = 1.25 * window
    half_tan = min(math.tan(math.radians(fan_deg)), reach / max(r0 - 3.75 * reach, 0.2 * r0))
    per_side = int(min(max(half_tan * max(camera.fx, camera.fy), 10), MAX_RAYS_PER_SIDE))
    n_rays = 2 * per_side + 1
    centre = per_side
    # np.linspace(-half_tan, half_tan, n_rays)'s values, by its own steps, without its overhead.
    t = np.arange(n_rays, dtype=float)
    t *= (half_tan + half_tan) / (n_rays - 1)
    t -= half_tan
    t[-1] = half_tan
    t = t[:, None]
    dirs = np.empty((2 * n_rays, 3))  # stripe x's fan, then stripe y's: ez + t ex, ez + t ey
    np.multiply(t, ex, out=dirs[:n_rays])
    np.multiply(t, ey, out=dirs[n_rays:])
    dirs += ez
    dirs /= _row_norms(dirs)[:, None]
    origins = np.empty_like(dirs)
    origins[:] = o
    lit, _, source, faces = first_hits_among(scene, origins, dirs)
    if not np.isfinite(lit[centre, 0]):
        return "missed: the crossing ray found no surface"
    stripe = np.zeros(2 * n_rays, dtype=int)
    stripe[n_rays:] = 1
    from_laser = lit - o
    lateral = from_laser @ ey  # NaN where a ray missed
    lateral[:n_rays] = (from_laser @ ex)[:n_rays]
    cand = np.flatnonzero(np.abs(lateral) <= 1.25 * window)  # only the neighbourhood matters
    cand = cand[cand != n_rays + centre]  # the axis ray once, in stripe x
    # Lambertian return of each lit point; too dim a point is not detected.
    normals = _hit_normals(scene, source[cand], faces[cand])
    contrast = errors.albedo * np.abs(np.einsum("ij,ij->i", dirs[cand], normals))
    if errors.min_contrast > 0:
        if contrast[cand == centre][0] < errors.min_contrast:
            return (
                f"too_few_points: the stripe at the crossing returns {contrast[cand == centre][0]:.2f} "
                f"of full contrast, below the detectable {errors.min_contrast}"
            )
        bright = contrast >= errors.min_contrast
        cand, contrast = cand[bright], contrast[bright]

    # 2. Visibility: in the image, in front of the camera, nothing in between.
    sight = lit[cand] - c
    dist = _row_norms(sight)
    pixels, depth = camera.project(sight @ R_C)
    in_view = camera.in_image(pixels) & (depth > 0)
    k_centre = int(np.searchsorted(cand, centre))
    if not in_view[k_centre]:
        return "outside_image: the crossing point is outside the camera image or behind it"
    if not in_view.all():  # usually all are: no selection
        cand, sight, dist = cand[in_view], sight[in_view], dist[in_view]
        pixels, contrast = pixels[in_view], contrast[in_view]
        k_centre = int(np.searchsorted(cand, centre))
    sight /= dist[:, None]
    first, source, _ = first_distances_among(scene, np.broadcast_to(c, sight.shape), sight)
    seen = first >= dist - (1e-6 + 1e-5 * dist)
    if not seen[k_centre]:
        by = "the hand" if source[k_centre] > 0 else "the object"
        return f"occluded: the crossing point is hidden from the camera by {by}"

    # 3. Noisy stripe centres: noisier where the stripe is dimmer (shot noise).
    if not seen.all():
        pixels, contrast, cand = pixels[seen], contrast[seen], cand[seen]
        k_centre = int(np.searchsorted(cand, centre))
    sigma = errors.stripe_px / np.sqrt(np.maximum(contrast, 1e-3))
    which = stripe[cand]
    if errors.stripe_px > 0:
        pixels = pixels + gen.normal(size=pixels.shape) * sigma[:, None]
    return pixels, sigma, which, k_centre


@functools.lru_cache(maxsize=8)
def _calibration_terms(errors: SensorErrors):
    """Twist columns ``(6, 12)`` for the laser and the camera: each device's own 6 calibration errors
    (read-only; made once per error model, which a planner keeps)."""
    if errors.calibration_mm == 0 and errors.calibration_deg == 0:
        return None
    per_device = np.diag(errors.calibration_sigma())
    laser = np.hstack([per_device, np.zeros((6, 6))])
    cam = np.hstack([np.zeros((6, 6)), per_device])
    for columns in (laser, cam):
        columns.setflags(write=False)
    return laser, cam


def _pose_jacobians(caster, rays, which, T_L, T_C, fits, weights, selections):
    """Jacobians (5, 6) of the error of ``(range, normal)``, and of the two stripes' range
    difference, with the believed laser and camera poses.

    The image is held fixed and each pose moved by a small world-frame twist ``(v, omega)``: the
    stripe points are triangulated again and refitted (the points and tangent frames of the accepted
    fits, all twists at once), less the change of the true range along the moved beam. A pose error
    ``delta`` then changes the estimate's error by ``J delta`` (first order).

    ``rays`` (k, 3): the camera-frame rays of the stripe pixels; ``which`` (k,) their stripe.
    """
    # The unmoved poses, then the laser's 6 twists (camera unmoved), then the camera's 6: the twists'
    # rotations are fixed, so each moved pose is one product (as :func:`twisted_pose` forms it).
    n = 1 + 2 * len(_TWISTS)
    R_L, o, R_C, c = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
    R_L[0], R_L[7:], o[:] = T_L[:3, :3], T_L[:3, :3], T_L[:3, 3]
    R_C[:7], c[:] = T_C[:3, :3], T_C[:3, 3]
    R_L[1:7], R_C[7:] = _TWIST_ROTATIONS @ T_L[:3, :3], _TWIST_ROTATIONS @ T_C[:3, :3]
    o[1:7] += _TWISTS[:, :3]
    c[7:] += _TWISTS[:, :3]
    d = rays @ R_C.transpose(0, 2, 1)  # (n, k, 3) world-frame rays
    split = int(np.searchsorted(which, 1))  # stripe x's points first, in the x-z plane (normal y_L)
    n_plane = np.empty(d.shape)
    n_plane[:, :split], n_plane[:, split:] = R_L[:, None, :, 1], R_L[:, None, :, 0]
    scale = np.einsum("bki,bi->bk", n_plane, o - c) / np.einsum("bki,bki->bk", d, n_plane)
    pts = c[:, None] + scale[..., None] * d
    local = (pts - o[:, None]) @ R_L  # (n, k, 3)
    # Each stripe's refit in its pass-2 frame; the two stripes' (n, 3, 3) systems solved in one call
    # and the crossing found for both at once, stripe-major (2, n) (element by element as one by one).
    (c0_x, phi_x), (c0_y, phi_y) = fits[0].frame, fits[1].frame
    c0, phi = np.array([[c0_x], [c0_y]]), np.array([[phi_x], [phi_y]])  # (2, 1)
    cp = np.array([[math.cos(phi_x)], [math.cos(phi_y)]])
    sp = np.array([[math.sin(phi_x)], [math.sin(phi_y)]])
    systems, rhs = [], []
    for k in (0, 1):
        chosen = local[:, selections[k]]  # (n, m, 3)
        u, w = chosen[..., k], chosen[..., 2] - c0[k, 0]
        xi, eta = cp[k, 0] * u + sp[k, 0] * w, cp[k, 0] * w - sp[k, 0] * u
        A = np.empty((*xi.shape, 3))  # (n, m, 3): 1, xi, xi^2
        A[..., 0], A[..., 1], A[..., 2] = 1.0, xi, xi * xi
        systems.append(A.transpose(0, 2, 1) @ A)
        rhs.append(A.transpose(0, 2, 1) @ eta[..., None])
    e0, e1, e2 = np.linalg.solve(np.concatenate(systems), np.concatenate(rhs))[..., 0].T.reshape(3, 2, n)
    xi0 = np.zeros((2, n))
    for _ in range(4):
        xi0 = (e0 + e1 * xi0 + e2 * xi0**2) * sp / cp
    eta0 = e0 + e1 * xi0 + e2 * xi0**2
    ranges, slopes = np.empty((n, 2)), np.empty((n, 2))
    ranges[:] = (c0 + sp * xi0 + cp * eta0).T
    slopes[:] = np.tan(phi + np.arctan(e1 + 2.0 * e2 * xi0)).T
    m = np.empty((n, 3))
    m[:, :2], m[:, 2] = -slopes, 1.0
    normals = np.einsum("bij,bj->bi", R_L, m / _row_norms(m)[:, None])
    # The beam moves with the laser's twists only: 7 rays (the camera's rows share the first).
    _, beam_range = caster.first_distances(o[:7], R_L[:7, :, 2])
    error = np.empty((n, 5))  # (n, 5): the range's error, the normal, the stripes' range difference
    error[:7, 0], error[7:, 0] = beam_range, beam_range[0]
    error[:, 0] = ranges @ weights - error[:, 0]
    error[:, 1:4], error[:, 4] = normals, ranges[:, 0] - ranges[:, 1]
    J = ((error[1:] - error[0]) / _TWIST_STEPS[:, None]).T  # (5, 12)
    finite = np.isfinite(J).all(axis=0)
    if not finite.all():  # a moved beam that misses the object: no information
        J[:, ~finite] = 0.0
    return J[:, :6], J[:, 6:]


# The finite-difference steps of :func:`_pose_jacobians` (metres, radians: linear, far above
# round-off), as the 6 twists ``(6, 6)`` of one pose, and for the laser's and the camera's (12,).
_TWISTS = np.diag([1e-6] * 3 + [1e-5] * 3)
_TWIST_STEPS = np.tile(np.diag(_TWISTS), 2)
_TWIST_ROTATIONS = np.array([twisted_pose(np.eye(4), twist)[:3, :3] for twist in _TWISTS])  # (6, 3, 3)


def measure_with_hand(
    hand,
    q,
    mesh,
    noise_px: float | None = None,
    rng=None,
    camera: Camera | None = None,
    *,
    errors: SensorErrors | None = None,
    self_occlusion: bool = True,
    **options,
) -> CrossMeasurement:
    """Cross measurement with the sensor poses from the hand's forward kinematics.

    The believed poses are those at ``q``; the actual ones are at ``q`` plus the encoder error of
    the four sensing-finger joints (``errors.encoder_deg``, drawn per call) and the devices'
    calibration error. The encoder term's covariance is propagated through the fingers' frame
    Jacobians.

    Parameters
    ----------
    hand : graspopt.Hand
        A hand with sensing fingers ``hand.sensors["laser"]`` and ``hand.sensors["eye"]``.
    q : (nq,) float
        Hand configuration.
    mesh : trimesh.Trimesh
        The object in the hand (base) frame.
    noise_px : float, optional
        Shorthand for ``errors.stripe_px``.
    rng, camera, **options
        As in :func:`measure_cross`.
    errors : SensorErrors, optional
        The error model; :class:`SensorErrors`'s defaults when omitted.
    self_occlusion : bool
        The hand's own links at ``q`` block the light and the view (:func:`hand_occluders`).

    Returns
    -------
    CrossMeasurement
        In the hand frame.
    """
    from .occlusion import hand_occluders

    sensor_frames(hand)  # a hand with both sensing fingers
    errors = as_sensor_errors(errors, _DEFAULT_ERRORS)
    gen = _rng(rng)
    q = hand.check_q(q)
    terms = {}
    if errors.encoder_deg > 0:
        (T_L, T_C), (J_L, J_C) = _sensor_kinematics(hand, q, jacobians=True)
        dofs, sigma = _encoder_dofs(hand), math.radians(errors.encoder_deg)
        terms["encoder"] = (J_L[:, dofs] * sigma, J_C[:, dofs] * sigma)
    else:
        T_L, T_C = _sensor_kinematics(hand, q)
    actual = _actual_poses(hand, q, errors, gen)
    return measure_cross(
        mesh,
        T_L,
        T_C,
        camera=camera,
        noise_px=noise_px,
        rng=gen,
        errors=errors,
        occluders=hand_occluders(hand, q) if self_occlusion else None,
        _actual=actual,
        _pose_terms=terms,
        _rigid_poses=True,
        **options,
    )


def encoder_joints(hand) -> np.ndarray:
    """The v-indices (4,) of the sensing fingers' ring and bend joints, laser then eye: the joints
    whose encoder error moves the sensor poses."""
    return np.concatenate([hand.finger_dofs("laser")[:2], hand.finger_dofs("eye")[:2]])


def actual_sensor_poses(hand, q, errors: SensorErrors, rng: np.random.Generator):
    """The laser's and the camera's true poses ``(4, 4), (4, 4)`` when the hand believes it is at ``q``:
    at ``q`` plus one draw of the encoder error of :func:`encoder_joints` (``errors.encoder_deg``, rad
    standard deviation per joint; ``q``'s own poses when it is 0)."""
    sensor_frames(hand)
    return _actual_poses(hand, hand.check_q(q), errors, rng)


def _actual_poses(hand, q, errors: SensorErrors, rng: np.random.Generator):
    """:func:`actual_sensor_poses` of a checked ``q``."""
    if errors.encoder_deg > 0:
        q = q.copy()
        dofs = _encoder_dofs(hand)
        q[dofs] += math.radians(errors.encoder_deg) * rng.normal(size=len(dofs))
    return _sensor_kinematics(hand, q)


def _sensor_kinematics(hand, q, jacobians: bool = False):
    """The laser's and the camera's poses ``(4, 4)`` at a checked ``q`` (and, with ``jacobians``, their
    frame Jacobians ``(6, nv)``, world-aligned), from this thread's Pinocchio data: what
    :meth:`Hand.frame_pose` and :meth:`Hand.frame_jacobian` compute (the same calls, so the same bits),
    without their lock and cache, which the alternation of ``q`` and its encoder-perturbed copy defeats."""
    import pinocchio as pin

    from ..hand import thread_data

    model, data = hand.model, thread_data(hand)[0]
    ids = _frame_ids(hand)
    pin.computeJointJacobians(model, data, q)
    poses = tuple(pin.updateFramePlacement(model, data, i).homogeneous for i in ids)
    if not jacobians:
        return poses
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    return poses, tuple(pin.getFrameJacobian(model, data, i, lwa) for i in ids)


def _frame_ids(hand) -> tuple[int, int]:
    """The Pinocchio frame ids of the laser and the camera, cached per hand."""
    ids = _SENSOR_IDS.get(hand)
    if ids is None:
        ids = _SENSOR_IDS[hand] = tuple(int(hand.model.getFrameId(name)) for name in sensor_frames(hand))
    return ids


def _encoder_dofs(hand) -> np.ndarray:
    """:func:`encoder_joints`, cached per hand (read-only)."""
    dofs = _ENCODER_DOFS.get(hand)
    if dofs is None:
        dofs = _ENCODER_DOFS[hand] = encoder_joints(hand)
        dofs.setflags(write=False)
    return dofs


_SENSOR_IDS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_ENCODER_DOFS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def sensor_frames(hand) -> tuple[str, str]:
    """Names of the hand's laser and camera frames."""
    sensors = getattr(hand, "sensors", None) or {}
    if "laser" not in sensors or "eye" not in sensors:
        raise GraspError(f"hand has no 'laser' and 'eye' sensing fingers (sensors: {sorted(sensors)})")
    return sensors["laser"].tip_frame, sensors["eye"].tip_frame
