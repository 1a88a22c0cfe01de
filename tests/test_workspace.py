"""The shared workspace sampler and collision checks, against independent computations."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import trimesh

import graspopt
from graspopt.collision import CollisionChecker, fingertip_geometries, tip_penetration
from graspopt.planner import REJECTION_CODES, Rejection
from graspopt.workspace import fingertip_samples, sample_configurations, sample_workspace


@pytest.fixture(scope="module")
def hand():
    return graspopt.load_hand("paper")


def test_configurations_lie_within_the_limits_and_only_the_named_fingers_move(hand):
    fingers = hand.grasping_fingers[:2]
    qs = sample_configurations(hand, 200, np.random.default_rng(3), fingers)
    assert qs.shape == (200, hand.nq)
    assert np.all(qs >= hand.lower) and np.all(qs <= hand.upper)
    moving = np.concatenate([hand.finger_dofs(f) for f in fingers])
    still = np.setdiff1d(np.arange(hand.nq), moving)
    assert np.array_equal(qs[:, still], np.tile(hand.neutral()[still], (200, 1)))
    # Uniform: each moving joint's samples spread over most of its range.
    span = (qs[:, moving].max(axis=0) - qs[:, moving].min(axis=0)) / (hand.upper - hand.lower)[moving]
    assert np.all(span > 0.9)
    again = sample_configurations(hand, 200, np.random.default_rng(3), fingers)
    assert np.array_equal(qs, again)


def test_fingertip_samples_are_the_tip_frames_and_point_from_their_joint(hand):
    qs = sample_configurations(hand, 20, np.random.default_rng(0))
    tips, directions = fingertip_samples(hand, qs, hand.grasping_fingers)
    model, data = hand.model, hand.model.createData()
    for q, tip, direction in zip(qs, tips, directions, strict=True):
        pin.framesForwardKinematics(model, data, q)
        for i, name in enumerate(hand.grasping_fingers):
            frame = model.getFrameId(hand.fingers[name].tip_frame)
            np.testing.assert_allclose(tip[i], data.oMf[frame].translation, atol=1e-12)
            joint = data.oMi[model.frames[frame].parentJoint].translation
            expected = (tip[i] - joint) / np.linalg.norm(tip[i] - joint)
            np.testing.assert_allclose(direction[i], expected, atol=1e-12)


def test_reach_finds_the_samples_within_the_tolerance(hand):
    ws = sample_workspace(hand, 500, np.random.default_rng(1))
    cloud = ws.clouds[0]
    targets = np.vstack([cloud[:5] + 1e-4, cloud.mean(axis=0) + 1.0])  # near samples; far away
    reached, nearest = ws.reach(0, targets, 1e-3)
    assert reached.tolist() == [True] * 5 + [False]
    assert np.all(np.linalg.norm(cloud[nearest[:5]] - targets[:5], axis=1) <= np.sqrt(3) * 1e-4 + 1e-12)
    np.testing.assert_allclose(ws.centre, np.concatenate(ws.clouds).mean(axis=0), atol=1e-12)


def test_tip_penetration_of_spheres_against_a_box():
    box = trimesh.creation.box(extents=(0.1, 0.1, 0.1))
    pose = np.eye(4)
    pose[:3, 3] = (0.0, 0.0, 0.2)
    # Tip centres 3 mm inside the top face, 1 mm outside it, radius 2 mm.
    tips = np.array([[0.0, 0.0, 0.25 - 0.003], [0.0, 0.0, 0.25 + 0.001]])
    np.testing.assert_allclose(tip_penetration(box, pose, tips, [0.002, 0.002]), [0.005, 0.001], atol=1e-9)


def test_tip_penetration_of_points_about_a_torus_against_brute_force():
    """Depth of zero-radius tips (inside: their distance) and of 50 mm tips (50 mm less the signed
    distance) about a torus, against every triangle's closest point and the winding number."""
    mesh = trimesh.creation.torus(0.04, 0.012, major_sections=24, minor_sections=12)
    rng = np.random.default_rng(3)
    faces = rng.integers(len(mesh.faces), size=200)
    points = mesh.triangles_center[faces] + rng.normal(size=(200, 3)) * 0.006
    triangles = np.repeat(mesh.triangles[None], len(points), axis=0).reshape(-1, 3, 3)
    on = trimesh.triangles.closest_point(triangles, np.repeat(points, len(mesh.faces), axis=0))
    distance = np.linalg.norm(on.reshape(len(points), -1, 3) - points[:, None], axis=2).min(axis=1)
    corners = mesh.triangles[None] - points[:, None, None]  # (n, m, 3, 3)
    a, b, c = corners[..., 0, :], corners[..., 1, :], corners[..., 2, :]
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    dot = lambda u, v: np.einsum("nmi,nmi->nm", u, v)  # noqa: E731
    denominator = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
    solid = 2 * np.arctan2(dot(a, np.cross(b, c)), denominator)  # each triangle's solid angle
    inside = solid.sum(axis=1) / (4 * np.pi) > 0.5
    assert 50 < inside.sum() < 150
    pose = np.eye(4)
    pose[:3, 3] = (0.01, -0.02, 0.1)  # the object placed: tips in the hand frame
    tips = points + pose[:3, 3]
    np.testing.assert_allclose(
        tip_penetration(mesh, pose, tips, np.zeros(len(points))), np.where(inside, distance, 0.0), atol=1e-12
    )
    signed = np.where(inside, distance, -distance)
    np.testing.assert_allclose(
        tip_penetration(mesh, pose, tips, np.full(len(points), 0.05)), 0.05 + signed, atol=1e-12
    )


def test_the_fingertip_geometry_is_exempt_and_a_link_inside_the_object_collides(hand):
    geometries = list(hand.collision_model.geometryObjects)
    exempt = fingertip_geometries(hand, geometries, hand.grasping_fingers)
    tip_frames = {hand.model.getFrameId(hand.fingers[f].tip_frame) for f in hand.grasping_fingers}
    assert exempt == {i for i, g in enumerate(geometries) if g.parentFrame in tip_frames}
    q = hand.neutral()
    geom_data = hand.collision_model.createData()
    pin.framesForwardKinematics(hand.model, hand.data, q)
    pin.updateGeometryPlacements(hand.model, hand.data, hand.collision_model, geom_data)
    link = next(i for i in range(len(geometries)) if i not in exempt)
    # A thin slab through that link's origin, and the same slab far away.
    slab = trimesh.creation.box(extents=(1.0, 1.0, 0.001))
    through = np.eye(4)
    through[:3, 3] = geom_data.oMg[link].translation
    hits = CollisionChecker(hand, slab, through, hand.grasping_fingers).colliding_links(q)
    assert geometries[link].name in hits
    assert not {geometries[i].name for i in exempt} & set(hits)
    far = through.copy()
    far[2, 3] += 10.0
    assert CollisionChecker(hand, slab, far, hand.grasping_fingers).colliding_links(q) == []


def test_rejections_aggregate_by_code_and_keep_their_text():
    assert Rejection("link_collision", "finger1_distal_0").reason == "collision: finger1_distal_0"
    assert Rejection("ik_failed", measured=True).reason == "fingertip IK failed at the measured contacts"
    assert set(REJECTION_CODES) >= {"ik_failed", "link_collision", "tip_sinks", "vision_failed", "no_forces"}
    with pytest.raises(ValueError, match="unknown rejection code"):
        Rejection("bad luck")
