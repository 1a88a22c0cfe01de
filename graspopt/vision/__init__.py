"""3-D vision in the hand: a simulated cross-laser range finder and camera, aiming, posture estimation.

See :mod:`graspopt.vision.cross` for the sensor model and the paper's range/normal algorithm,
:mod:`graspopt.vision.aiming` for pointing the sensing fingers, :mod:`graspopt.vision.edges` for the
stripes' ends on the object's creases and :mod:`graspopt.vision.posture` for estimating a grasped
object's pose from measurements.
"""

from .aiming import aim_sensors, aimings, back_off_fingers, laser_reachable, measure_contact, point_finger
from .camera import Camera, look_at, rig_poses
from .cross import REASONS, CrossMeasurement, measure_cross, measure_with_hand
from .edges import stripe_ends, stripe_ends_with_hand
from .occlusion import hand_occluders
from .posture import (
    PoseEstimate,
    PostureResult,
    estimate_pose,
    measure_posture,
    measurements_to_arrays,
    pose_error,
    ring_scan,
    scan_with_hand,
)
from .rays import RayCaster, placed_copy
from .sensor_errors import ERROR_TERMS, SensorErrors

__all__ = [
    "ERROR_TERMS",
    "REASONS",
    "Camera",
    "CrossMeasurement",
    "PoseEstimate",
    "PostureResult",
    "RayCaster",
    "SensorErrors",
    "aim_sensors",
    "aimings",
    "back_off_fingers",
    "estimate_pose",
    "hand_occluders",
    "laser_reachable",
    "look_at",
    "measure_contact",
    "measure_cross",
    "measure_posture",
    "measure_with_hand",
    "measurements_to_arrays",
    "placed_copy",
    "point_finger",
    "pose_error",
    "rig_poses",
    "ring_scan",
    "scan_with_hand",
    "stripe_ends",
    "stripe_ends_with_hand",
]
