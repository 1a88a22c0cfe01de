"""The error model of the in-hand cross-laser sensor: what makes a measurement wrong, and how much.

Four independent sources, each switchable (set it to zero):

``stripe``
    Stripe-centre detection noise in the image: isotropic Gaussian, ``stripe_px`` pixels at full
    contrast, growing as ``1 / sqrt(contrast)`` on dimmer parts of the stripe (a shot-noise-limited
    peak detector).
``calibration``
    Extrinsic calibration of each device on its finger: the laser's light planes and the camera's
    pose relative to the link that carries them are known to ``calibration_mm`` (per axis) and
    ``calibration_deg`` (per axis), one draw per measurement (the error of one calibration, seen
    from one viewpoint).
``encoder``
    Joint-angle error of the sensing fingers' four joints (ring and bend of each), ``encoder_deg``
    per joint, carried through their kinematics into both sensor poses: the laser and the camera
    ride on different fingers, so these errors also change the laser-camera baseline.
``contrast``
    Dropout: a stripe point is detected only where its return ``albedo * cos(incidence)``
    (Lambertian) reaches ``min_contrast``; dark or glossy objects (low ``albedo``) lose the
    obliquely lit parts of the stripe first, then the whole measurement (``too_few_points``).

A measurement's predicted covariance (:attr:`CrossMeasurement.covariance`) adds the first-order
contributions of these terms (and of the surface's own misfit, ``surface``) to the range and the
normal; :func:`graspopt.vision.error_budget` splits it by term.

Defaults and where they come from
---------------------------------
* ``stripe_px = 0.2``: sub-pixel peak detectors (centre of mass, Gaussian or parabolic fits) locate a
  well-exposed laser stripe to 0.1-0.3 px (Fisher & Naidu, "A comparison of algorithms for subpixel
  peak detection", 1996); 0.2 px is the middle of that range.
* ``calibration_mm = 0.03``, ``calibration_deg = 0.03``: the residuals reported for plane-based
  calibration of compact laser-triangulation sensors are a few hundredths of a millimetre and of a
  degree; a lower bound for a sensor built into a finger.
* ``encoder_deg = 0.02``: a micro DC servomotor with a 512-line encoder on the motor shaft behind a
  64:1 gearhead reads the joint to 0.003 deg; its gear backlash (about 1 deg nominal) is taken up
  by the sensing finger's own weight, which always loads the same flank, leaving the gear's
  transmission error of a few hundredths of a degree. Without that preload the error would be
  the backlash itself, and the sensor (lever arms near 0.1 m) would be off by millimetres.
* ``min_contrast = 0.25``, ``albedo = 1``: a matte white surface keeps its stripe up to 75 deg
  incidence, where the planner's grazing limit also lies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .._validate import as_real
from ..errors import GraspError

#: The switchable terms of :class:`SensorErrors`, in the order the error budget lists them.
ERROR_TERMS = ("stripe", "calibration", "encoder", "contrast")


@dataclass(frozen=True)
class SensorErrors:
    """Error sources of the cross-laser sensor (see the module docstring for their defaults).

    Attributes
    ----------
    stripe_px : float
        Stripe-centre detection noise at full contrast, pixels (1 sigma, per image axis).
    calibration_mm, calibration_deg : float
        Extrinsic calibration error of the laser and of the camera on their fingers, per axis
        (1 sigma), millimetres and degrees.
    encoder_deg : float
        Joint-angle error of each sensing-finger joint (1 sigma), degrees.
    min_contrast : float
        Smallest detectable stripe return ``albedo * cos(incidence)``, in (0, 1]; 0 turns dropout off.
    albedo : float
        The surface's diffuse reflectance, in (0, 1].
    """

    stripe_px: float = 0.2
    calibration_mm: float = 0.03
    calibration_deg: float = 0.03
    encoder_deg: float = 0.02
    min_contrast: float = 0.25
    albedo: float = 1.0

    def __post_init__(self):
        for name in ("stripe_px", "calibration_mm", "calibration_deg", "encoder_deg", "min_contrast"):
            as_real(getattr(self, name), f"SensorErrors.{name}", low=0.0)
        if self.min_contrast > 1:
            raise GraspError(f"SensorErrors.min_contrast must be <= 1, got {self.min_contrast!r}")
        as_real(self.albedo, "SensorErrors.albedo", low=0.0, low_open=True, high=1.0)

    @classmethod
    def exact(cls) -> SensorErrors:
        """No error of any kind: the measurement is the mesh's geometry."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)

    def calibration_sigma(self) -> np.ndarray:
        """Standard deviations (6,) of one device's extrinsic calibration twist ``(v, omega)``: metres
        along each axis, then radians about each."""
        return np.array([self.calibration_mm * 1e-3] * 3 + [math.radians(self.calibration_deg)] * 3)

    def only(self, *terms: str) -> SensorErrors:
        """These errors with every term outside ``terms`` (names in :data:`ERROR_TERMS`) switched off."""
        unknown = set(terms) - set(ERROR_TERMS)
        if unknown:
            raise GraspError(f"unknown error terms {sorted(unknown)}; valid: {ERROR_TERMS}")
        off = {
            "stripe": {"stripe_px": 0.0},
            "calibration": {"calibration_mm": 0.0, "calibration_deg": 0.0},
            "encoder": {"encoder_deg": 0.0},
            "contrast": {"min_contrast": 0.0},
        }
        changes = {}
        for term in ERROR_TERMS:
            if term not in terms:
                changes.update(off[term])
        return replace(self, **changes)


def as_sensor_errors(errors, default: SensorErrors) -> SensorErrors:
    """``errors``, or ``default`` when it is None; a :class:`GraspError` when it is not a
    :class:`SensorErrors`."""
    if errors is None:
        return default
    if not isinstance(errors, SensorErrors):
        raise GraspError(f"errors must be a graspopt.vision.SensorErrors, got {type(errors).__name__}")
    return errors
