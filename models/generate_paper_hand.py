"""Write ``models/urdf/paper_hand.urdf``, the five-fingered hand of the paper (section 2, Fig. 1).

Run ``python models/generate_paper_hand.py`` to regenerate the URDF after editing the table
below; ``tests/test_hand.py`` checks that the committed file equals this script's output.

Frames and conventions
----------------------
* The hand base frame (link ``palm``) is the world frame. The palm is a disc whose top face is
  the plane ``z = 0``; the palm normal is ``+z``; the fingers rise along ``+z`` and the object is
  held above the palm. Gravity acts along ``-z`` in this frame (Pinocchio's default).
* Grasping finger ``i`` (``i = 1, 2, 3``) stands at azimuth ``FINGER_AZIMUTHS_DEG[i-1]`` on the
  circle of radius ``FINGER_BASE_RADIUS``. Its joints are

  - ``finger{i}_twist``: a revolute (twisting) joint about the palm normal ``z`` at its base;
  - ``finger{i}_bend1`` and ``finger{i}_bend2``: two parallel bending joints whose axes are
    horizontal and tangential; a positive angle bends the finger inward, towards the palm axis.

  At zero angles the finger is straight and vertical. The distal link ends in a hemispherical
  fingertip of radius ``TIP_RADIUS`` (rho); the tactile-sensor frame ``finger{i}_tip`` is the
  centre of that hemisphere, so a fingertip touching the object at ``r_i`` with inward normal
  ``a_i`` has its ``finger{i}_tip`` frame at ``r_i - rho * a_i``.
* The eyed finger (``eye_ring``, ``eye_bend``) and the laser finger (``laser_ring``,
  ``laser_bend``) each ride on their own ring gear around the palm: ``*_ring`` is a revolute
  joint about the palm axis through the palm centre, then a fixed mast rises (leaning out by
  ``SENSOR_MAST_LEAN``) above the grasp region to ``*_bend``, a bending joint (positive tilts the
  distal link inward, past horizontal to look down into the hand). At their distal ends sit the
  ``camera`` frame (optical axis ``+z``, OpenCV axes: ``x`` right, ``y`` down) and the
  ``laser`` frame (beam along ``+z``; the cross's two light planes are its ``x-z`` and ``y-z``
  planes). Both look along their distal link, so the axis passes through the bending joint:
  the ring angle sets its azimuth, the bend its elevation, and every point of the grasp region
  can be aimed at.
  ``graspopt.load_hand("paper")``'s neutral pose bends them to look at the palm axis at the
  grasp height.
* Every joint is a micro DC servomotor with a reduction gearhead: the ``effort`` limits are of
  that order (0.3 to 1 N m). Masses include the motor each link carries; inertias are those of
  the primitive shape (solid cylinder, box or sphere) with that mass.

Geometry is primitive (cylinders, spheres, boxes): the URDF needs no mesh files.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

# --------------------------------------------------------------------------------------------
# Dimensions table (SI units: m, kg, rad, N m, rad/s). Edit here to make a variant.
# --------------------------------------------------------------------------------------------
PALM_RADIUS = 0.055  # palm disc radius
PALM_THICKNESS = 0.012  # palm disc thickness; its top face is z = 0
PALM_MASS = 0.300  # aluminium disc with the finger-base motors

FINGER_BASE_RADIUS = 0.045  # radius of the circle the three grasping fingers stand on
FINGER_AZIMUTHS_DEG = (0.0, 120.0, 240.0)  # equally spaced at 120 degrees
LINK_RADIUS = 0.009  # radius of the finger links (18 mm diameter)
BASE_HEIGHT = 0.020  # twist joint (palm top) to first bending joint
PROXIMAL_LENGTH = 0.050  # first to second bending joint
DISTAL_LENGTH = 0.045  # second bending joint to the fingertip centre
TIP_RADIUS = 0.009  # hemispherical fingertip radius rho
BASE_MASS = 0.040  # twist link: housing with the bend1 motor
PROXIMAL_MASS = 0.035  # proximal link with the bend2 motor
DISTAL_MASS = 0.018  # distal link
TIP_MASS = 0.006  # fingertip with its tactile sensor

RING_RADIUS = 0.062  # radius at which the sensor fingers ride on their ring gears
RING_HEIGHTS = {"eye": -0.004, "laser": -0.008}  # the two rings are stacked around the palm rim
SENSOR_AZIMUTHS_DEG = {"eye": 60.0, "laser": 180.0}  # ring angle zero, between grasping fingers
# Box riding on the ring (radial, tangential, vertical): its inner face 1 mm outside the grasping
# fingers' base cylinders (FINGER_BASE_RADIUS + LINK_RADIUS = 54 mm), so the ring passes them.
CARRIAGE_SIZE = (0.014, 0.016, 0.012)
CARRIAGE_MASS = 0.030  # carriage with the bending motor
# The sensing finger's fixed proximal part: ring to bending joint (the paper gives no dimension).
# Level with the held object the sensors measure its sides, the contacts; they cannot see a top
# face above their bending joints (the library box held on its 60 mm side: top face 119 mm, joints
# at 112-116 mm: its faces alone leave its height free; the stripes' ends on its top edges fix it,
# graspopt.vision.edges). Taller masts would light the top face but cost coverage: at 0.150, 0.160
# and 0.170 the sensor measures 74, 72 and 68 % of the contacts of the no-vision grasps on random
# objects 000-009 instead of 80 % (``benchmarks.bench_vision``'s coverage table).
SENSOR_MAST_HEIGHT = 0.120
# Outward (radial) offset of the bending joint from the mast's foot: the mast leans out so that
# the sensors look at the contacts (held about 0.1 m above the palm, up to 45 mm from its axis)
# from 30 mm or more, clear of the grasping fingers backed off below them. Upright (0), the
# housings sit among the contacts: a third of the contacts the grasping fingers reach were within
# the housing's 15 mm standoff (``benchmarks.bench_vision``'s coverage study).
SENSOR_MAST_LEAN = 0.030
MAST_RADIUS = 0.005
MAST_MASS = 0.012
SENSOR_LINK_LENGTH = 0.020  # bending joint to the sensor housing
SENSOR_LINK_RADIUS = 0.006
SENSOR_LINK_MASS = 0.008
SENSOR_HOUSING = (0.014, 0.016, 0.016)  # box at the distal end holding camera or laser diode
# Roll of each sensor about its own axis. The laser's cross is turned 45 degrees so that neither
# light plane contains the camera finger beside it: a camera inside a light plane sees that
# stripe edge-on and cannot triangulate it.
SENSOR_ROLL_DEG = {"camera": 0.0, "laser": 45.0}
SENSOR_HOUSING_MASS = 0.012

# Joint limits: (lower, upper, effort, velocity).
TWIST_LIMITS = (-math.pi / 2, math.pi / 2, 0.5, 3.0)
BEND1_LIMITS = (-0.6, 1.7, 0.8, 3.0)
BEND2_LIMITS = (-0.3, 2.0, 0.4, 4.0)
RING_LIMITS = (-math.pi, math.pi, 0.3, 2.0)
SENSOR_BEND_LIMITS = (-0.3, 2.9, 0.3, 3.0)

URDF_PATH = Path(__file__).resolve().parent / "urdf" / "paper_hand.urdf"


def _f(x: float) -> str:
    """A number as URDF text: 12 significant digits, no negative zero."""
    value = float(x)
    return "0" if abs(value) < 1e-15 else f"{value:.12g}"


def _vec(v) -> str:
    return " ".join(_f(x) for x in v)


def _rpy(R: np.ndarray) -> np.ndarray:
    """Roll-pitch-yaw (URDF convention R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-9:
        return np.array([0.0, pitch, math.atan2(-R[0, 1], R[1, 1])])
    return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])


def _cylinder_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    """Principal moments of a solid cylinder along z about its centre."""
    side = m * (3 * r * r + h * h) / 12.0
    return side, side, 0.5 * m * r * r


def _box_inertia(m: float, size) -> tuple[float, float, float]:
    x, y, z = size
    return m * (y * y + z * z) / 12.0, m * (x * x + z * z) / 12.0, m * (x * x + y * y) / 12.0


def _sphere_inertia(m: float, r: float) -> tuple[float, float, float]:
    i = 0.4 * m * r * r
    return i, i, i


def _inertial(mass: float, com, moments) -> str:
    ixx, iyy, izz = moments
    return (
        f'    <inertial>\n      <origin xyz="{_vec(com)}" rpy="0 0 0"/>\n'
        f'      <mass value="{_f(mass)}"/>\n'
        f'      <inertia ixx="{_f(ixx)}" ixy="0" ixz="0" iyy="{_f(iyy)}" iyz="0" izz="{_f(izz)}"/>\n'
        "    </inertial>\n"
    )


def _shape(kind: str, geometry: str, xyz, material: str, rpy=(0, 0, 0)) -> str:
    block = f'    <{kind}>\n      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
    block += f"      <geometry>{geometry}</geometry>\n"
    if kind == "visual":
        block += f'      <material name="{material}"/>\n'
    return block + f"    </{kind}>\n"


def _shapes(geometry: str, xyz, material: str, rpy=(0, 0, 0)) -> str:
    """The same primitive as visual and collision geometry."""
    return _shape("visual", geometry, xyz, material, rpy) + _shape("collision", geometry, xyz, material, rpy)


def _link(name: str, body: str = "") -> str:
    return f'  <link name="{name}">\n{body}  </link>\n'


def _joint(name, kind, parent, child, xyz, rpy=(0, 0, 0), axis=None, limits=None) -> str:
    text = f'  <joint name="{name}" type="{kind}">\n'
    text += f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
    text += f'    <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
    if axis is not None:
        text += f'    <axis xyz="{_vec(axis)}"/>\n'
    if limits is not None:
        lo, hi, effort, velocity = limits
        text += (
            f'    <limit lower="{_f(lo)}" upper="{_f(hi)}" effort="{_f(effort)}" '
            f'velocity="{_f(velocity)}"/>\n'
        )
    return text + "  </joint>\n"


def _cyl(r: float, h: float) -> str:
    return f'<cylinder radius="{_f(r)}" length="{_f(h)}"/>'


def _box(size) -> str:
    return f'<box size="{_vec(size)}"/>'


def _sphere(r: float) -> str:
    return f'<sphere radius="{_f(r)}"/>'


# Bending axes: -y in a finger frame whose x points radially outward, so a positive angle
# turns the finger's +z towards -x, the palm axis.
_INWARD = (0, -1, 0)


def _grasping_finger(i: int, azimuth: float) -> str:
    """Links and joints of grasping finger ``i`` standing at ``azimuth`` (rad)."""
    p = f"finger{i}"
    base_xyz = (FINGER_BASE_RADIUS * math.cos(azimuth), FINGER_BASE_RADIUS * math.sin(azimuth), 0.0)
    r = LINK_RADIUS
    text = _joint(
        f"{p}_twist", "revolute", "palm", f"{p}_base", base_xyz, (0, 0, azimuth), (0, 0, 1), TWIST_LIMITS
    )
    text += _link(
        f"{p}_base",
        _inertial(BASE_MASS, (0, 0, BASE_HEIGHT / 2), _cylinder_inertia(BASE_MASS, r, BASE_HEIGHT))
        + _shapes(_cyl(r, BASE_HEIGHT), (0, 0, BASE_HEIGHT / 2), "motor"),
    )
    text += _joint(
        f"{p}_bend1",
        "revolute",
        f"{p}_base",
        f"{p}_proximal",
        (0, 0, BASE_HEIGHT),
        axis=_INWARD,
        limits=BEND1_LIMITS,
    )
    text += _link(
        f"{p}_proximal",
        _inertial(
            PROXIMAL_MASS, (0, 0, PROXIMAL_LENGTH / 2), _cylinder_inertia(PROXIMAL_MASS, r, PROXIMAL_LENGTH)
        )
        + _shapes(_cyl(r, PROXIMAL_LENGTH), (0, 0, PROXIMAL_LENGTH / 2), "link"),
    )
    text += _joint(
        f"{p}_bend2",
        "revolute",
        f"{p}_proximal",
        f"{p}_distal",
        (0, 0, PROXIMAL_LENGTH),
        axis=_INWARD,
        limits=BEND2_LIMITS,
    )
    text += _link(
        f"{p}_distal",
        _inertial(DISTAL_MASS, (0, 0, DISTAL_LENGTH / 2), _cylinder_inertia(DISTAL_MASS, r, DISTAL_LENGTH))
        + _shapes(_cyl(r, DISTAL_LENGTH), (0, 0, DISTAL_LENGTH / 2), "link"),
    )
    text += _joint(f"{p}_tip_joint", "fixed", f"{p}_distal", f"{p}_tip", (0, 0, DISTAL_LENGTH))
    text += _link(
        f"{p}_tip",
        _inertial(TIP_MASS, (0, 0, 0), _sphere_inertia(TIP_MASS, TIP_RADIUS))
        + _shapes(_sphere(TIP_RADIUS), (0, 0, 0), "tactile"),
    )
    return text


# Sensor frame axes in the sensor link frame (x radially outward, z along the link): the sensor
# looks along the link, z_sensor = +z; x_sensor = +y (tangential); y_sensor = z x x = -x, which
# points inward and down once the finger bends towards the object (OpenCV image rows).
_SENSOR_ROTATION = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def _on_one_axis(parts) -> tuple[float, float, np.ndarray]:
    """Mass, centre height and principal moments of solids centred on one vertical line.

    ``parts`` holds ``(mass, centre height, (ixx, iyy, izz) about its own centre)``; the moments
    are summed about the common centre of mass with the parallel-axis theorem.
    """
    mass = sum(m for m, _, _ in parts)
    com = sum(m * z for m, z, _ in parts) / mass
    moments = sum(np.array(own) + np.array([1.0, 1.0, 0.0]) * m * (z - com) ** 2 for m, z, own in parts)
    return mass, com, moments


def _sensor_finger(prefix: str, frame: str) -> str:
    """Ring carriage with its mast, bending link and the ``frame`` sensor of the ``prefix`` finger."""
    azimuth = math.radians(SENSOR_AZIMUTHS_DEG[prefix])
    text = _joint(
        f"{prefix}_ring",
        "revolute",
        "palm",
        f"{prefix}_carriage",
        (0, 0, RING_HEIGHTS[prefix]),
        (0, 0, azimuth),
        (0, 0, 1),
        RING_LIMITS,
    )
    mast, lean = SENSOR_MAST_HEIGHT, SENSOR_MAST_LEAN
    mast_length = math.hypot(mast, lean)
    mass, com, moments = _on_one_axis(
        [
            (CARRIAGE_MASS, 0.0, _box_inertia(CARRIAGE_MASS, CARRIAGE_SIZE)),
            (MAST_MASS, mast / 2, _cylinder_inertia(MAST_MASS, MAST_RADIUS, mast_length)),
        ]
    )
    text += _link(
        f"{prefix}_carriage",
        _inertial(mass, (RING_RADIUS, 0, com), moments)
        + _shapes(_box(CARRIAGE_SIZE), (RING_RADIUS, 0, 0), "motor")
        + _shapes(
            _cyl(MAST_RADIUS, mast_length),
            (RING_RADIUS + lean / 2, 0, mast / 2),
            "link",
            (0, math.atan2(lean, mast), 0),
        ),
    )
    text += _joint(
        f"{prefix}_bend",
        "revolute",
        f"{prefix}_carriage",
        f"{prefix}_link",
        (RING_RADIUS + lean, 0, mast),
        axis=_INWARD,
        limits=SENSOR_BEND_LIMITS,
    )
    length, r = SENSOR_LINK_LENGTH, SENSOR_LINK_RADIUS
    housing_xyz = (0, 0, length)
    mass, com, moments = _on_one_axis(
        [
            (SENSOR_LINK_MASS, length / 2, _cylinder_inertia(SENSOR_LINK_MASS, r, length)),
            (SENSOR_HOUSING_MASS, length, _box_inertia(SENSOR_HOUSING_MASS, SENSOR_HOUSING)),
        ]
    )
    text += _link(
        f"{prefix}_link",
        _inertial(mass, (0, 0, com), moments)
        + _shapes(_cyl(r, length), (0, 0, length / 2), "link")
        + _shapes(_box(SENSOR_HOUSING), housing_xyz, "sensor"),
    )
    # The sensor looks out of the distal face of its housing, along the link: its axis passes
    # through the bending joint, so ring and bend can aim it at any point of the grasp region.
    sensor_xyz = (0, 0, length + SENSOR_HOUSING[2] / 2)
    roll = math.radians(SENSOR_ROLL_DEG[frame])
    c, s = math.cos(roll), math.sin(roll)
    rotation = _SENSOR_ROTATION @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    text += _joint(f"{frame}_joint", "fixed", f"{prefix}_link", frame, sensor_xyz, _rpy(rotation))
    text += _link(frame)
    return text


def build_urdf() -> str:
    """The URDF text of the paper's hand from the dimensions table."""
    text = '<?xml version="1.0"?>\n'
    text += "<!-- Generated by models/generate_paper_hand.py: edit the table there, not this file. -->\n"
    text += '<robot name="paper_hand">\n'
    for name, rgba in (
        ("palm", "0.7 0.7 0.75 1"),
        ("motor", "0.2 0.2 0.2 1"),
        ("link", "0.8 0.8 0.8 1"),
        ("tactile", "0.9 0.4 0.2 1"),
        ("sensor", "0.1 0.3 0.8 1"),
    ):
        text += f'  <material name="{name}">\n    <color rgba="{rgba}"/>\n  </material>\n'
    palm_xyz = (0, 0, -PALM_THICKNESS / 2)
    text += _link(
        "palm",
        _inertial(PALM_MASS, palm_xyz, _cylinder_inertia(PALM_MASS, PALM_RADIUS, PALM_THICKNESS))
        + _shapes(_cyl(PALM_RADIUS, PALM_THICKNESS), palm_xyz, "palm"),
    )
    for i, azimuth in enumerate(FINGER_AZIMUTHS_DEG, start=1):
        text += _grasping_finger(i, math.radians(azimuth))
    text += _sensor_finger("eye", "camera")
    text += _sensor_finger("laser", "laser")
    return text + "</robot>\n"


def main() -> None:
    URDF_PATH.parent.mkdir(parents=True, exist_ok=True)
    URDF_PATH.write_text(build_urdf())


if __name__ == "__main__":
    main()
