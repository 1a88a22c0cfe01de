"""The hands: URDF, Pinocchio kinematics, contact Jacobians, joint torques, IK, grasp intensity."""

from __future__ import annotations

import importlib.util
import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from graspopt import (
    HAND_NAMES,
    FingerSpec,
    GraspError,
    Hand,
    hand_interval,
    load_hand,
    manipulating_forces,
    solve_ik,
)

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "models" / "urdf" / "paper_hand.urdf"


@pytest.fixture(scope="module", params=HAND_NAMES)
def hand(request):
    return load_hand(request.param)


@pytest.fixture()
def paper():
    return load_hand("paper")


def random_q(hand, rng):
    """A uniform configuration within the joint limits."""
    return hand.lower + (hand.upper - hand.lower) * rng.random(hand.nq)


def point_on_tips(hand, q, rng, spread=0.006):
    """Points near each fingertip centre (fixed on the tip link for the Jacobian tests)."""
    return hand.fingertip_positions(q) + spread * rng.normal(size=(len(hand.grasping_fingers), 3))


def fixed_point_positions(hand, q_ref, points):
    """A function q -> positions of ``points`` (given at q_ref) carried by their tip links."""
    model = hand.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q_ref)
    tip_ids = [model.getFrameId(hand.fingers[f].tip_frame) for f in hand.grasping_fingers]
    local = [data.oMf[fid].actInv(p) for fid, p in zip(tip_ids, points, strict=True)]

    def positions(q):
        pin.framesForwardKinematics(model, data, q)
        return np.array([data.oMf[fid].act(x) for fid, x in zip(tip_ids, local, strict=True)])

    return positions


# ------------------------------------------------------------------------------ the URDF
def test_committed_urdf_equals_generator_output():
    script = ROOT / "models" / "generate_paper_hand.py"
    spec = importlib.util.spec_from_file_location("generate_paper_hand", script)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert URDF.read_text() == module.build_urdf()


def test_paper_urdf_has_13_limited_joints_and_physical_bodies():
    model = pin.buildModelFromUrdf(str(URDF))
    assert model.njoints - 1 == 13 and model.nq == 13 and model.nv == 13
    movable = [j for j in ET.parse(URDF).getroot() if j.tag == "joint" and j.get("type") != "fixed"]
    assert len(movable) == 13
    for joint in movable:
        limit = joint.find("limit")
        assert limit is not None, f"joint {joint.get('name')} has no <limit>"
        for field in ("lower", "upper", "effort", "velocity"):
            assert limit.get(field) is not None, f"joint {joint.get('name')} lacks limit {field}"
        assert float(limit.get("lower")) < float(limit.get("upper"))
        assert 0.3 <= float(limit.get("effort")) <= 1.0  # micro DC servomotor with gearhead
        assert float(limit.get("velocity")) > 0
    assert np.isfinite(model.lowerPositionLimit).all() and np.isfinite(model.upperPositionLimit).all()
    assert (model.effortLimit > 0).all() and (model.velocityLimit > 0).all()
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        assert 0.005 < inertia.mass < 0.2, model.names[j]  # tens of grams per link
        assert np.linalg.eigvalsh(inertia.inertia).min() > 0, model.names[j]
    # Every link in the file has a positive mass and a positive-definite inertia.
    for link in ET.parse(URDF).getroot().iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue  # sensor frames (camera, laser) are massless markers
        moments = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
        M = np.array(
            [
                [moments["ixx"], moments["ixy"], moments["ixz"]],
                [moments["ixy"], moments["iyy"], moments["iyz"]],
                [moments["ixz"], moments["iyz"], moments["izz"]],
            ]
        )
        assert float(inertial.find("mass").get("value")) > 0
        assert np.linalg.eigvalsh(M).min() > 0, link.get("name")
    assert not list(ET.parse(URDF).getroot().iter("mesh"))


def test_paper_hand_geometry(paper):
    q = np.zeros(paper.nq)
    tips = paper.fingertip_positions(q)
    # Straight fingers stand on the 45 mm circle at 120 degrees; 124 mm from palm to tip surface.
    assert np.allclose(np.hypot(tips[:, 0], tips[:, 1]), 0.045)
    assert np.allclose(tips[:, 2] + paper.fingers["finger1"].tip_radius, 0.124)
    angles = np.degrees(np.arctan2(tips[:, 1], tips[:, 0])) % 360
    assert np.allclose(np.sort(angles), [0, 120, 240])
    assert set(paper.sensors) == {"eye", "laser"}
    assert len(paper.finger_dofs("eye")) == len(paper.finger_dofs("laser")) == 2
    assert all(len(paper.finger_dofs(f)) == 3 for f in paper.grasping_fingers)
    # Gravity on the fingers is real but well inside the motors' limits in the neutral pose.
    g = paper.gravity_torques(paper.neutral())
    assert 0 < np.abs(g).max() < 0.2 * paper.torque_limits.min()


@pytest.mark.parametrize(("sensor", "frame"), [("eye", "camera"), ("laser", "laser")])
def test_sensor_frames_look_inward_at_the_grasp_region(paper, sensor, frame):
    T = paper.frame_pose(paper.neutral(), frame)
    R, o = T[:3, :3], T[:3, 3]
    assert np.allclose(R.T @ R, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
    z, y = R[:, 2], R[:, 1]
    # Optical axis / beam inward and down through the palm axis at the grasp height; the image
    # rows (y) point down.
    assert z[2] < 0 and y[2] < 0
    t = -(o[:2] @ z[:2]) / (z[:2] @ z[:2])
    closest = o + t * z
    assert t > 0 and np.linalg.norm(closest[:2]) < 1e-9 and np.isclose(closest[2], 0.07)
    # The axis passes through the bending joint: any point of the grasp region can be aimed at.
    bend = paper.model.getJointId(f"{sensor}_bend")
    data = paper.model.createData()
    pin.forwardKinematics(paper.model, data, paper.neutral())
    joint = data.oMi[bend].translation
    assert np.linalg.norm(np.cross(joint - o, z)) < 1e-12
    # The ring joint carries the sensor around the palm axis.
    q = paper.neutral()
    q[paper.finger_dofs(sensor)[0]] += 0.5
    o2 = paper.frame_pose(q, frame)[:3, 3]
    assert np.isclose(np.linalg.norm(o2[:2]), np.linalg.norm(o[:2]))
    assert np.isclose(math.atan2(o2[1], o2[0]) - math.atan2(o[1], o[0]), 0.5)


# ------------------------------------------------------------------------------ kinematics
def test_load_hand_basics(hand):
    assert hand.name in HAND_NAMES and hand.urdf_path.is_file()
    assert len(hand.grasping_fingers) == 3 and hand.model.nq == hand.nq
    assert len(hand.joint_names) == hand.nv and hand.torque_limits.shape == (hand.nv,)
    assert np.isfinite(hand.torque_limits).all() and (hand.torque_limits > 0).all()
    q = hand.neutral()
    assert ((q >= hand.lower) & (q <= hand.upper)).all()
    assert hand.collision_model is not None and hand.collision_model.ngeoms > 0
    # Fingertips of the neutral pose are above the base, apart from one another.
    tips = hand.fingertip_positions(q)
    assert (tips[:, 2] > 0).all()
    assert min(np.linalg.norm(tips[i] - tips[j]) for i in range(3) for j in range(i)) > 0.02


def test_contact_jacobians_match_finite_differences(hand):
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = random_q(hand, rng)
        points = point_on_tips(hand, q, rng)
        jacobians = hand.contact_jacobians(q, points)
        positions = fixed_point_positions(hand, q, points)
        h = 1e-6
        for k in range(hand.nv):
            dq = np.zeros(hand.nv)
            dq[k] = h
            column = (positions(q + dq) - positions(q - dq)) / (2 * h)
            for i, J in enumerate(jacobians):
                assert J.shape == (3, hand.nv)
                np.testing.assert_allclose(J[:, k], column[i], atol=1e-8)


def test_frame_jacobian_matches_finite_differences(paper):
    q = random_q(paper, np.random.default_rng(2))
    J = paper.frame_jacobian(q, "camera")
    h = 1e-6
    for k in range(paper.nv):
        dq = np.zeros(paper.nv)
        dq[k] = h
        dp = paper.frame_pose(q + dq, "camera")[:3, 3] - paper.frame_pose(q - dq, "camera")[:3, 3]
        np.testing.assert_allclose(J[:3, k], dp / (2 * h), atol=1e-8)


def rnea_torques(hand, q, points, forces):
    """tau from pinocchio.rnea(q, 0, 0, fext) with the reactions -f_i applied at the contacts."""
    model = hand.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for name, p, f in zip(hand.grasping_fingers, points, forces, strict=True):
        joint = model.frames[model.getFrameId(hand.fingers[name].tip_frame)].parentJoint
        oMi = data.oMi[joint]
        force = oMi.rotation.T @ (-f)  # joint-local components
        arm = oMi.actInv(p)  # contact point in the joint frame
        fext[joint] += pin.Force(force, np.cross(arm, force))
    zero = np.zeros(model.nv)
    return pin.rnea(model, data, q, zero, zero, fext)


def test_joint_torques_match_rnea_with_external_forces(hand):
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = random_q(hand, rng)
        points = point_on_tips(hand, q, rng)
        forces = rng.normal(scale=3.0, size=points.shape)
        tau = hand.joint_torques(q, points, forces)
        np.testing.assert_allclose(tau, rnea_torques(hand, q, points, forces), atol=1e-10)
        # And the definition, from the contact Jacobians.
        J = hand.contact_jacobians(q, points)
        expected = hand.gravity_torques(q) + sum(Ji.T @ fi for Ji, fi in zip(J, forces, strict=True))
        np.testing.assert_allclose(tau, expected, atol=1e-12)


def test_contact_statics_is_the_stacked_jacobians_and_torques(hand):
    rng = np.random.default_rng(5)
    for _ in range(3):
        q = random_q(hand, rng)
        points = point_on_tips(hand, q, rng)
        forces = rng.normal(scale=3.0, size=points.shape)
        jac, tau = hand.contact_statics(q, points, forces)
        assert jac.shape == (3 * len(hand.grasping_fingers), hand.nv)
        np.testing.assert_allclose(tau, rnea_torques(hand, q, points, forces), atol=1e-10)
        jac = jac.copy()
        hand.contact_statics(random_q(hand, rng), points)  # recomputed, not a cache hit, below
        np.testing.assert_allclose(jac, np.vstack(hand.contact_jacobians(q, points)), atol=1e-15)
        jac0, gravity = hand.contact_statics(q, points)
        np.testing.assert_array_equal(jac0, jac)
        expected = pin.computeGeneralizedGravity(hand.model, hand.model.createData(), q)
        np.testing.assert_allclose(gravity, expected, atol=1e-12)


def test_tip_angular_jacobians_are_the_tip_frames_rotation_rates(hand):
    rng = np.random.default_rng(7)
    q = random_q(hand, rng)
    jacobians = hand.tip_angular_jacobians(q)
    data = hand.model.createData()
    pin.computeJointJacobians(hand.model, data, q)
    pin.updateFramePlacements(hand.model, data)
    for i, name in enumerate(hand.grasping_fingers):
        fid = hand.model.getFrameId(hand.fingers[name].tip_frame)
        expected = pin.getFrameJacobian(hand.model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[3:]
        np.testing.assert_allclose(jacobians[i], expected, atol=1e-12)


def test_a_rejected_input_does_not_poison_the_kinematics_cache(paper):
    rng = np.random.default_rng(6)
    q = random_q(paper, rng)
    points = point_on_tips(paper, q, rng)
    bad = points.copy()
    bad[2, 1] = np.nan
    for forces in (None, np.ones((3, 3))):
        with pytest.raises(GraspError, match=r"points\[2\] is not finite"):
            paper.contact_statics(q, bad, forces)
    bad_q = q.copy()
    bad_q[0] = np.inf
    with pytest.raises(GraspError, match=r"q\[0\].*not finite"):
        paper.contact_statics(bad_q, points, np.ones((3, 3)))
    jac, tau = paper.contact_statics(q, points, np.ones((3, 3)))
    assert np.isfinite(jac).all()
    np.testing.assert_allclose(tau, rnea_torques(paper, q, points, np.ones((3, 3))), atol=1e-10)


def test_queries_survive_callers_using_hand_data(paper):
    """The kinematics cache is private: FK at another q on hand.data does not leak into it."""
    rng = np.random.default_rng(4)
    q1, q2 = random_q(paper, rng), random_q(paper, rng)
    tips = paper.fingertip_positions(q1)
    pin.forwardKinematics(paper.model, paper.data, q2)
    np.testing.assert_array_equal(paper.fingertip_positions(q1), tips)
    fresh = load_hand("paper")
    np.testing.assert_allclose(fresh.fingertip_positions(q1), tips)


# ------------------------------------------------------------------------------ IK
def test_ik_reaches_reachable_targets_within_limits(hand):
    rng = np.random.default_rng(5)
    radii = np.array([hand.fingers[f].tip_radius for f in hand.grasping_fingers])
    failures = 0
    for _ in range(20):
        q_true = random_q(hand, rng)
        centres = hand.fingertip_positions(q_true)
        normals = rng.normal(size=centres.shape)
        normals /= np.linalg.norm(normals, axis=1, keepdims=True)
        points = centres + radii[:, None] * normals  # the contact is rho beyond the centre
        q, ok, residual = solve_ik(hand, points, normals)
        assert ((q >= hand.lower) & (q <= hand.upper)).all()
        reached = np.linalg.norm(hand.fingertip_positions(q) - centres, axis=1).max()
        assert np.isclose(reached, residual, atol=1e-12)
        if ok:
            assert residual <= 1e-6
        failures += not ok
    assert failures == 0


def test_ik_from_q0_keeps_other_joints(paper):
    rng = np.random.default_rng(6)
    q0 = paper.neutral()
    q0[paper.finger_dofs("eye")] = (1.0, 0.3)
    target_q = random_q(paper, rng)
    centres = paper.fingertip_positions(target_q)
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    q, ok, residual = solve_ik(paper, centres + 0.009 * normals, normals, q0=q0)
    assert ok and residual <= 1e-6
    np.testing.assert_array_equal(q[paper.finger_dofs("eye")], (1.0, 0.3))


def test_ik_reports_unreachable_targets(paper):
    centres = paper.fingertip_positions(paper.neutral())
    points = centres.copy()
    points[1] = (0.0, 0.5, 0.1)  # half a metre away: beyond any finger
    normals = np.tile([0.0, 0.0, 1.0], (3, 1))
    q, ok, residual = solve_ik(paper, points, normals)
    assert not ok
    reach = np.linalg.norm(paper.fingertip_positions(q)[1] - (points[1] - 0.009 * normals[1]))
    assert np.isclose(residual, reach) and residual > 0.3
    assert ((q >= paper.lower) & (q <= paper.upper)).all()
    # The two reachable fingers were still placed.
    tips = paper.fingertip_positions(q)
    assert np.linalg.norm(tips[[0, 2]] - (points[[0, 2]] - 0.009 * normals[[0, 2]]), axis=1).max() < 1e-6


# ------------------------------------------------------------------------------ grasp intensity
def sphere_grasp(hand, radius=0.025, height=0.1, weight=1.0):
    """Three contacts on a sphere of weight ``weight`` N, in the plane z = height."""
    centre = np.array([0.0, 0.0, height])
    tips = hand.fingertip_positions(hand.neutral())
    azimuths = np.arctan2(tips[:, 1], tips[:, 0])
    outward = np.stack([np.cos(azimuths), np.sin(azimuths), np.zeros(3)], axis=1)
    points = centre + radius * outward
    normals = -outward  # into the object
    q, ok, _ = solve_ik(hand, points, normals)
    assert ok
    wrench = np.concatenate([[0.0, 0.0, -weight], np.cross(centre, [0.0, 0.0, -weight])])
    manipulating = manipulating_forces(points, wrench)
    internal = normals.copy()  # concurrent normal lines: G is the centre, d_i = a_i balance
    return q, points, normals, manipulating, internal


def torque_bounds(tau0, tau1, limit):
    """The interval of g with |tau0 + g tau1| <= limit (tau1 != 0)."""
    a, b = (-limit - tau0) / tau1, (limit - tau0) / tau1
    return min(a, b), max(a, b)


def test_intensity_bound_set_by_a_known_joint(paper):
    mu = 0.5
    q, points, normals, fm, d = sphere_grasp(paper)
    # Weaken one motor: finger2's distal joint must then set the upper bound.
    k = paper.joint_names.index("finger2_bend2")
    paper.torque_limits[k] = 0.05
    interval = hand_interval(paper, q, points, fm, d, normals, mu)
    assert interval.hi_binding == "torque limit of joint 'finger2_bend2'"
    # Explicit computation with an independent algorithm (rnea with external forces).
    tau0 = rnea_torques(paper, q, points, fm)
    tau1 = rnea_torques(paper, q, points, fm + d) - tau0
    _, hi = torque_bounds(tau0[k], tau1[k], 0.05)
    assert np.isclose(interval.hi, hi, rtol=1e-9)
    # At g = hi that joint is exactly at its limit, every other joint within its own.
    tau = rnea_torques(paper, q, points, fm + interval.hi * d)
    assert np.isclose(abs(tau[k]), 0.05, rtol=1e-9)
    dofs = np.concatenate([paper.finger_dofs(f) for f in paper.grasping_fingers])
    assert (np.abs(tau[dofs]) <= paper.torque_limits[dofs] * (1 + 1e-9)).all()
    # The lower bound is friction: the weight needs g * mu * |d| >= tangential load.
    assert interval.lo_binding.startswith("friction cone at contact")
    f_lo = fm + interval.lo * d
    tangential = np.linalg.norm(f_lo - (f_lo * normals).sum(1, keepdims=True) * normals, axis=1)
    assert np.isclose((tangential / (f_lo * normals).sum(1)).max(), mu, rtol=1e-7)
    # The paper's choice, the strongest grasp backed off by the safety factor, stays inside.
    g = interval.choose("max", safety=0.9)
    assert np.isclose(g, max(0.9 * interval.hi, interval.lo)) and interval.contains(g)


def test_intensity_with_default_limits(paper):
    q, points, normals, fm, d = sphere_grasp(paper)
    interval = hand_interval(paper, q, points, fm, d, normals, 0.5)
    assert not interval.empty and interval.hi_binding.startswith("torque limit of joint 'finger")
    # Sensor fingers hold only their own weight: their joints never bind the grasp.
    for sensor in ("eye", "laser"):
        for k in paper.finger_dofs(sensor):
            assert paper.joint_names[k] not in interval.hi_binding
    # Brute force over g: feasible exactly inside the interval.
    dofs = np.concatenate([paper.finger_dofs(f) for f in paper.grasping_fingers])
    for g in np.linspace(interval.lo - 1.0, interval.hi + 1.0, 41):
        f = fm + g * d
        tau = rnea_torques(paper, q, points, f)
        fn = (f * normals).sum(1)
        ft = np.linalg.norm(f - fn[:, None] * normals, axis=1)
        feasible = (np.abs(tau[dofs]) <= paper.torque_limits[dofs]).all() and (ft <= 0.5 * fn).all()
        if abs(g - interval.lo) > 1e-6 and abs(g - interval.hi) > 1e-6:
            assert feasible == interval.contains(g)


def test_gravity_alone_makes_the_grasp_infeasible(paper):
    q, points, normals, fm, d = sphere_grasp(paper)
    assert not hand_interval(paper, q, points, fm, d, normals, 0.5).empty
    # The same hand built of lead: 200 times the link masses.
    for j in range(1, paper.model.njoints):
        inertia = paper.model.inertias[j]
        paper.model.inertias[j] = pin.Inertia(200 * inertia.mass, inertia.lever, 200 * inertia.inertia)
    g_hand = paper.gravity_torques(q)
    dofs = np.concatenate([paper.finger_dofs(f) for f in paper.grasping_fingers])
    assert (np.abs(g_hand[dofs]) > paper.torque_limits[dofs]).any()
    interval = hand_interval(paper, q, points, fm, d, normals, 0.5)
    assert interval.empty
    with pytest.raises(GraspError, match="interval is empty"):
        interval.choose()
    assert "torque limit of joint" in interval.reason
    # No intensity on a fine grid satisfies every torque limit and friction cone.
    for gi in np.linspace(0, 50, 201):
        f = fm + gi * d
        tau = rnea_torques(paper, q, points, f)
        fn = (f * normals).sum(1)
        ft = np.linalg.norm(f - fn[:, None] * normals, axis=1)
        assert (np.abs(tau[dofs]) > paper.torque_limits[dofs]).any() or (ft > 0.5 * fn).any()


def test_heavy_load_is_infeasible(paper):
    q, points, normals, fm, d = sphere_grasp(paper, weight=200.0)
    interval = hand_interval(paper, q, points, fm, d, normals, 0.5)
    assert interval.empty and "torque limit of joint" in interval.reason


# ------------------------------------------------------------------------------ errors
def test_unknown_names_list_valid_ones(paper):
    with pytest.raises(GraspError, match=r"unknown frame 'nose'.*finger1_tip"):
        paper.frame_pose(paper.neutral(), "nose")
    with pytest.raises(GraspError, match=r"unknown finger 'pinky'.*finger1"):
        paper.finger_dofs("pinky")
    bad_joint = FingerSpec("f", ("finger1_twist", "elbow"), "finger1_tip", 0.009)
    with pytest.raises(GraspError, match=r"unknown joint 'elbow'.*finger1_bend1"):
        Hand.from_urdf(URDF, [bad_joint])
    bad_frame = FingerSpec("f", ("finger1_twist",), "fingertip", 0.009)
    with pytest.raises(GraspError, match=r"unknown frame 'fingertip'.*finger2_tip"):
        Hand.from_urdf(URDF, [bad_frame])
    wrong_chain = FingerSpec("f", ("finger2_twist",), "finger1_tip", 0.009)
    with pytest.raises(GraspError, match="does not move frame"):
        Hand.from_urdf(URDF, [wrong_chain])
    with pytest.raises(GraspError, match=r"unknown hand 'shadow'.*allegro"):
        load_hand("shadow")


def test_urdf_that_fails_to_load_names_the_path(tmp_path):
    finger = FingerSpec("f", ("j",), "tip")
    missing = tmp_path / "nowhere.urdf"
    with pytest.raises(GraspError, match=re.escape(str(missing))):
        Hand.from_urdf(missing, [finger])
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot")
    with pytest.raises(GraspError, match=re.escape(str(broken))):
        Hand.from_urdf(broken, [finger])
    with pytest.raises(GraspError, match=re.escape(str(broken))):
        Hand.from_urdf(broken, [finger], base_placements=[np.eye(4)])


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_bad_q_and_points_are_rejected(paper):
    with pytest.raises(GraspError, match=r"shape \(13,\)"):
        paper.fingertip_positions(np.zeros(12))
    with pytest.raises(GraspError, match=r"shape \(13,\)"):
        paper.joint_torques(np.zeros((13, 1)), np.zeros((3, 3)), np.zeros((3, 3)))
    q = paper.neutral()
    q[4] = np.nan
    with pytest.raises(GraspError, match=r"q\[4\].*not finite"):
        paper.contact_jacobians(q, np.zeros((3, 3)))
    with pytest.raises(GraspError, match=r"q\[4\].*not finite"):
        paper.joint_torques(q, np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(GraspError, match=r"q\[4\].*not finite"):
        paper.fingertip_positions(q)
    points = np.zeros((3, 3))
    points[1, 0] = np.nan
    with pytest.raises(GraspError, match=r"points\[1\] is not finite"):
        paper.contact_jacobians(paper.neutral(), points)
    with pytest.raises(GraspError, match=r"points must have shape \(3, 3\)"):
        paper.contact_jacobians(paper.neutral(), np.zeros((2, 3)))
    forces = np.zeros((3, 3))
    forces[2, 1] = np.inf
    with pytest.raises(GraspError, match=r"forces\[2\] is not finite"):
        paper.joint_torques(paper.neutral(), np.zeros((3, 3)), forces)
    with pytest.raises(GraspError, match="zero length"):
        solve_ik(paper, np.zeros((3, 3)), np.zeros((3, 3)))


def test_trifinger_copies_are_prefixed_and_at_120_degrees():
    hand = load_hand("trifinger")
    assert hand.nq == 9 and all(name.startswith(("f0_", "f1_", "f2_")) for name in hand.joint_names)
    tips = hand.fingertip_positions(hand.neutral())
    angles = np.degrees(np.arctan2(tips[:, 1], tips[:, 0]))
    steps = np.sort((angles - angles[0]) % 360)
    assert np.allclose(steps, [0, 120, 240])
    assert np.allclose(tips[:, 2], tips[0, 2]) and tips[0, 2] > 0.1


@pytest.mark.parametrize("name", ["paper", "allegro", "trifinger"])
def test_every_frame_pose_is_pinocchios(name):
    """The hand's frame look-up (a name table built once) against Pinocchio's own getFrameId and
    placement, for every frame of each shipped hand, at a random configuration."""
    hand = load_hand(name)
    q = hand.neutral() + 0.1 * np.random.default_rng(0).uniform(-1, 1, hand.nq)
    q = np.clip(q, hand.lower, hand.upper)
    data = hand.model.createData()
    pin.framesForwardKinematics(hand.model, data, q)
    for frame in hand.model.frames:
        expected = data.oMf[hand.model.getFrameId(frame.name)].homogeneous
        np.testing.assert_allclose(hand.frame_pose(q, frame.name), expected, atol=1e-12)
    with pytest.raises(GraspError, match="unknown frame"):
        hand.frame_pose(q, "no_such_frame")


def test_thread_data_is_one_pair_per_thread(paper):
    """thread_data gives a thread the same Pinocchio and geometry data on every call, and another
    thread its own pair."""
    import threading

    from graspopt.hand import thread_data

    data, geometry = thread_data(paper)
    assert thread_data(paper)[0] is data and thread_data(paper)[1] is geometry
    assert isinstance(data, pin.Data) and isinstance(geometry, pin.GeometryData)
    other = []
    worker = threading.Thread(target=lambda: other.append(thread_data(paper)))
    worker.start()
    worker.join()
    assert other[0][0] is not data and other[0][1] is not geometry


def test_moving_q_are_the_joints_above_the_geometries(paper):
    """The q-indices that move a finger's geometries are that finger's joints (the paper hand's
    fingers hang from the palm, and each q-index is one revolute joint)."""
    from graspopt.collision import carried_geometries, moving_q

    geoms = list(paper.collision_model.geometryObjects)
    for name, spec in {**paper.fingers, **paper.sensors}.items():
        owned = sorted(carried_geometries(paper, geoms, spec))
        assert owned
        np.testing.assert_array_equal(moving_q(paper, owned), np.sort(paper.finger_dofs(name)))
