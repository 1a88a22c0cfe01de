"""The planner: every returned grasp is checked here by computations of the tests' own.

The checks use Pinocchio directly (fresh Data, rnea with the reactions as external forces),
pinocchio collision pairs with the object added to the geometry model, trimesh proximity and the
grasp's wrench balance written out by hand; none of them reuses the planner's code paths.
"""

from __future__ import annotations

import json
import subprocess
import sys

import coal
import numpy as np
import pinocchio as pin
import pytest
import trimesh

import graspopt
from graspopt.planner import plan
from graspopt.planner.meshes import planning_mesh

GRAVITY = np.array([0.0, 0.0, -9.81])
MASS = 0.1
TOL = 5e-4  # 0.5 mm


@pytest.fixture(scope="module")
def hand():
    return graspopt.load_hand("paper")


def _object_geometry(mesh):
    bvh = coal.BVHModelOBBRSS()
    bvh.beginModel(len(mesh.faces), len(mesh.vertices))
    bvh.addVertices(np.asarray(mesh.vertices, dtype=float))
    bvh.addTriangles(np.asarray(mesh.faces, dtype=np.int64))
    bvh.endModel()
    return bvh


def verify_grasp(hand, mesh, grasp, mass=MASS):
    """Assert every physical claim of a returned grasp."""
    model = hand.model
    data = model.createData()
    q = grasp.q
    T = grasp.object_pose
    c = grasp.contacts
    fingers = hand.grasping_fingers[:3]

    # Joint limits.
    assert np.all(q >= model.lowerPositionLimit - 1e-9) and np.all(q <= model.upperPositionLimit + 1e-9)

    # Each fingertip's surface on its contact.
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    centres = []
    for i, name in enumerate(fingers):
        spec = hand.fingers[name]
        centre = data.oMf[model.getFrameId(spec.tip_frame)].translation.copy()
        centres.append(centre)
        gap = np.linalg.norm(centre - c.points[i]) - spec.tip_radius
        assert abs(gap) <= TOL, f"{name}: tip surface {gap * 1e3:.3f} mm from its contact"

    # Contacts on the mesh.
    local = (c.points - T[:3, 3]) @ T[:3, :3]
    _, distance, _ = trimesh.proximity.closest_point(mesh, local)
    assert distance.max() <= TOL, f"contact {distance.max() * 1e3:.3f} mm off the mesh"

    # No hand link penetrates the object beyond the fingertip contacts: pinocchio collision pairs
    # between the object and every geometry not on a fingertip link.
    geom = pin.GeometryModel()
    for g in hand.collision_model.geometryObjects:
        geom.addGeometryObject(pin.GeometryObject(g))
    obj = pin.GeometryObject("object", 0, pin.SE3(T[:3, :3], T[:3, 3]), _object_geometry(mesh))
    obj_id = geom.addGeometryObject(obj)
    # The fingertip geometry is the one on the tip frame; where the tip is part of the distal link's
    # mesh (TriFinger) that whole link is exempt, and the sphere test below bounds it.
    exempt = set()
    for f in fingers:
        fid = model.getFrameId(hand.fingers[f].tip_frame)
        own = {k for k, g in enumerate(hand.collision_model.geometryObjects) if g.parentFrame == fid}
        exempt |= own or {
            k
            for k, g in enumerate(hand.collision_model.geometryObjects)
            if g.parentJoint == model.frames[fid].parentJoint
        }
    for k in range(len(hand.collision_model.geometryObjects)):
        if k not in exempt:
            geom.addCollisionPair(pin.CollisionPair(k, obj_id))
    gdata = geom.createData()
    pin.computeCollisions(model, data, geom, gdata, q, False)
    hits = [
        geom.geometryObjects[p.first].name
        for p, r in zip(geom.collisionPairs, gdata.collisionResults, strict=True)
        if r.isCollision()
    ]
    assert not hits, f"links in the object: {hits}"
    # Fingertip spheres: their centres at least rho (less the tolerance) outside the surface.
    signed = trimesh.proximity.signed_distance(mesh, (np.array(centres) - T[:3, 3]) @ T[:3, :3])
    radii = np.array([hand.fingers[f].tip_radius for f in fingers])
    assert np.all(signed + radii <= TOL), f"fingertip sinks {np.max(signed + radii) * 1e3:.3f} mm"

    # The forces balance the weight at the centre of mass.
    f = grasp.forces
    com = T[:3, :3] @ mesh.center_mass + T[:3, 3]
    weight = mass * GRAVITY
    force_residual = f.sum(axis=0) + weight
    moment_residual = np.cross(c.points - com, f).sum(axis=0)
    scale = np.linalg.norm(weight)
    assert np.linalg.norm(force_residual) <= 1e-6 * max(scale, np.abs(f).max())
    assert np.linalg.norm(moment_residual) <= 1e-6 * max(scale, np.abs(f).max()) * 0.1

    # Inside the friction cones (of the normals the plan used).
    fn = np.einsum("ij,ij->i", f, c.normals)
    ft = np.linalg.norm(f - fn[:, None] * c.normals, axis=1)
    assert np.all(ft <= c.mu * fn + 1e-6), "force outside its friction cone"

    # Torques: rnea with the reactions -f_i applied to the fingertip links, within the limits.
    fext = [pin.Force.Zero() for _ in range(model.njoints)]
    for i, name in enumerate(fingers):
        fid = model.getFrameId(hand.fingers[name].tip_frame)
        jid = model.frames[fid].parentJoint
        oMi = data.oMi[jid]
        local_force = oMi.rotation.T @ (-f[i])
        lever = oMi.rotation.T @ (c.points[i] - oMi.translation)
        fext[jid] += pin.Force(local_force, np.cross(lever, local_force))
    zero = np.zeros(model.nv)
    tau = pin.rnea(model, model.createData(), q, zero, zero, fext)
    np.testing.assert_allclose(grasp.torques, tau, atol=1e-9)
    assert np.all(np.abs(tau) <= hand.torque_limits * (1 + 1e-6)), "a joint torque exceeds its limit"


@pytest.mark.parametrize("name", ["sphere", "box", "cylinder"])
@pytest.mark.parametrize("method", ["incircle", "socp"])
def test_planned_grasps_verify_without_vision(hand, name, method):
    mesh = graspopt.load_object(name)
    result = plan(hand, mesh, mass=MASS, method=method, use_vision=False, n_candidates=2000, max_grasps=3)
    assert len(result) >= 1, result.reason
    for grasp in result:
        verify_grasp(hand, mesh, grasp)
        # Without vision the plan's normals are the mesh's.
        np.testing.assert_allclose(grasp.contacts.normals, grasp.true_normals, atol=1e-12)
    scores = [g.score for g in result]
    assert scores == sorted(scores, reverse=True), "grasps are not best first"


@pytest.mark.parametrize("name", ["box", "cylinder"])
def test_planned_grasps_with_vision_use_measured_normals(hand, name):
    """With the normals measured by the simulated laser. On the cylinder the laser lights mostly
    the lower side wall and the fingers reach a band above it, so the planner must choose well."""
    mesh = graspopt.load_object(name)
    result = plan(hand, mesh, mass=MASS, method="incircle", use_vision=True, n_candidates=1500, max_grasps=2)
    assert len(result) >= 1, result.reason
    assert result.stats["evaluated"] <= 60
    contact_sets = {tuple(np.round(g.contacts.points, 3).ravel()) for g in result}
    assert len(contact_sets) == len(result), "the same grasp returned twice"
    for grasp in result:
        verify_grasp(hand, mesh, grasp)
        assert grasp.measurements is not None and len(grasp.measurements) == 3
        error = np.degrees(
            np.arccos(np.clip(np.einsum("ij,ij->i", grasp.contacts.normals, grasp.true_normals), -1, 1))
        )
        # Measured, not copied: noisy at the default 0.2 px, yet within a couple of degrees.
        assert np.all(error > 0) and np.all(error < 3.0)


def test_incircle_grasp_forces_are_the_paper_rule(hand):
    mesh = graspopt.load_object("sphere")
    grasp = plan(hand, mesh, mass=MASS, use_vision=False, n_candidates=1500, max_grasps=1)[0]
    ic = graspopt.incircle_grasp(grasp.contacts)
    com = grasp.object_pose[:3, 3]
    weight = MASS * GRAVITY
    wrench = np.concatenate([weight, np.cross(com, weight)])
    np.testing.assert_allclose(grasp.forces, ic.forces(wrench, grasp.intensity), atol=1e-9)
    interval = grasp.metrics["intensity_interval"]
    assert interval["lo"] <= grasp.intensity <= interval["hi"]


def test_metrics_are_consistent(hand):
    mesh = graspopt.load_object("cylinder")
    grasp = plan(hand, mesh, mass=MASS, use_vision=False, n_candidates=1500, max_grasps=1)[0]
    m = grasp.metrics
    assert m["friction_margin"] == pytest.approx(grasp.contacts.friction_margin(grasp.forces).min())
    ratio = np.abs(grasp.torques) / hand.torque_limits
    assert m["torque_margin"] == pytest.approx(1 - ratio.max())
    assert m["ferrari_canny"] > 0
    assert m["weight_multiple"]["min"] >= 1.0  # it holds its own weight in every axis direction


def test_object_too_large_or_too_small_gives_a_reason(hand):
    huge = trimesh.creation.box(extents=(0.6, 0.6, 0.6))
    result = plan(hand, huge, mass=MASS, use_vision=False)
    assert len(result) == 0 and "too large" in result.reason and result.reason_code == "object_too_large"
    tiny = trimesh.creation.icosphere(2, radius=0.004)
    result = plan(hand, tiny, mass=MASS, use_vision=False)
    assert len(result) == 0 and "too small" in result.reason and result.reason_code == "object_too_small"


def test_heavy_object_is_infeasible_with_a_reason(hand):
    result = plan(
        hand, graspopt.load_object("box"), mass=50.0, use_vision=False, n_candidates=1000, max_evaluations=15
    )
    # The hand cannot hold it: the verdict says so (not the commonest rejection's stage).
    assert len(result) == 0 and result.reason_code == "no_force_grasp"
    assert result.reason.startswith("the hand cannot hold it: none of "), result.reason
    assert any("torque limit" in why for why in result.rejections), result.rejections
    # The same rejections by fixed code: the force method's verdicts all under one code.
    codes = result.rejection_codes
    assert sum(codes.values()) == sum(result.rejections.values())
    assert codes["no_forces"] == sum(n for why, n in result.rejections.items() if why.startswith("incircle:"))


def test_bad_arguments(hand):
    mesh = graspopt.load_object("box")
    with pytest.raises(graspopt.GraspError, match="incircle"):
        plan(hand, mesh, method="magic")
    with pytest.raises(graspopt.GraspError, match="mass"):
        plan(hand, mesh, mass=-1.0)
    with pytest.raises(graspopt.GraspError, match="gravity"):
        plan(hand, mesh, gravity=(0.0, np.nan, 0.0))


def test_trifinger_plans_without_vision():
    hand = graspopt.load_hand("trifinger")
    mesh = graspopt.load_object("box")
    with pytest.raises(graspopt.GraspError, match="use_vision"):
        plan(hand, mesh, use_vision=True)
    result = plan(hand, mesh, mass=MASS, use_vision=False, n_candidates=2000, max_grasps=1)
    assert len(result) >= 1, result.reason
    verify_grasp(hand, mesh, result[0])


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "graspopt.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_missing_object_exits_2_with_one_line():
    run = _cli("plan", "--object", "missing.stl")
    assert run.returncode == 2
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing.stl" in lines[0]


def test_cli_json_output(tmp_path):
    run = _cli(
        "plan", "--object", "box", "--no-vision", "--candidates", "1000", "--json", "--out", str(tmp_path)
    )
    assert run.returncode == 0, run.stderr
    payload = json.loads(run.stdout)
    assert payload["grasps"], payload["verdict"]
    first = payload["grasps"][0]
    for key in ("object_pose", "q", "contacts", "forces", "torques", "intensity", "metrics"):
        assert key in first
    for key in ("friction_margin", "torque_margin", "intensity_interval", "weight_multiple", "ferrari_canny"):
        assert key in first["metrics"]
    assert np.array(first["forces"]).shape == (3, 3)
    assert (tmp_path / "best_grasp.png").stat().st_size > 10_000
    json.loads((tmp_path / "plan.json").read_text())


@pytest.mark.parametrize("name", ["duck", "random/003"])
def test_surface_points_are_trimesh_samples_and_follow_a_changed_mesh(name):
    """The candidate stage's surface points (a per-mesh triangle table) are exactly trimesh's
    ``sample_surface`` with the seed drawn from the same generator, in the hand frame, and its
    normals the faces' reversed; after the mesh's vertices change the table follows them."""
    from graspopt.planner.candidates import _surface_points

    mesh = graspopt.load_object(name).copy()
    pose = np.eye(4)
    pose[:3, :3] = trimesh.transformations.rotation_matrix(0.7, [1.0, 2.0, 3.0])[:3, :3]
    pose[:3, 3] = [0.01, -0.02, 0.03]
    for _ in range(2):
        for seed in range(5):
            points, normals = _surface_points(mesh, pose, 700, np.random.default_rng(seed))
            local, faces = trimesh.sample.sample_surface(
                mesh, 700, seed=int(np.random.default_rng(seed).integers(2**31))
            )
            np.testing.assert_array_equal(points, local @ pose[:3, :3].T + pose[:3, 3])
            np.testing.assert_array_equal(normals, -mesh.face_normals[faces] @ pose[:3, :3].T)
        mesh.vertices = mesh.vertices * [1.5, 1.0, 0.5]


@pytest.mark.slow
@pytest.mark.parametrize("method", ["incircle", "socp"])
def test_random_objects(hand, method):
    """20 pybullet random objects: most get a grasp, and every grasp verifies."""
    found = 0
    for index in range(20):
        mesh = graspopt.load_object(f"random/{index:03d}")
        result = plan(hand, mesh, mass=MASS, method=method, use_vision=False, max_grasps=2)
        found += bool(result)
        for grasp in result:
            verify_grasp(hand, mesh, grasp)
    assert found >= 15


def test_demo_runs_end_to_end(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "graspopt.cli", "demo", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    out = run.stdout
    for needle in (
        "Grasp centre G",
        "g_min",
        "g_max",
        "chosen g",
        "Joint torques against limits",
        "The SOCP on the same contacts",
        "MuJoCo check",
    ):
        assert needle in out, needle
    # The planned grasp holds in MuJoCo, and the one driven below the friction minimum does not.
    planned = next(line for line in out.splitlines() if "at the planned g" in line)
    weak = next(line for line in out.splitlines() if "at 0.3 g_min" in line)
    assert ": HELD, object moved" in planned and ": NOT HELD" in weak
    assert (tmp_path / "demo_grasp.png").stat().st_size > 10_000


def _bumpy_sphere(subdivisions: int, faces: int | None = None):
    """A closed 30 mm sphere with 0.6 mm bumps (an icosphere, simplified to ``faces`` when given), so
    that a simplified copy lies measurably off it."""
    mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.03)
    if faces is not None:
        mesh = mesh.simplify_quadric_decimation(face_count=faces)
    v = mesh.vertices
    polar = np.arccos(np.clip(v[:, 2] / np.linalg.norm(v, axis=1), -1, 1))
    bumps = 1 + 0.02 * np.sin(6 * np.arctan2(v[:, 1], v[:, 0])) * np.sin(6 * polar)
    bumpy = trimesh.Trimesh(v * bumps[:, None], mesh.faces)
    assert bumpy.is_watertight
    return bumpy


def _check_on_original(hand, mesh, result, face_budget):
    """The simplification is said, and every grasp's contacts and normals are the original's."""
    assert len(result) >= 1, result.reason
    said = f"from {len(mesh.faces):,} to {face_budget:,} faces"
    assert any(said in note for note in result.notes), result.notes
    corners = mesh.vertices[mesh.faces]
    for grasp in result:
        verify_grasp(hand, mesh, grasp)
        T = grasp.object_pose
        local = (grasp.contacts.points - T[:3, 3]) @ T[:3, :3]
        local_normals = grasp.true_normals @ T[:3, :3]
        for point, normal in zip(local, local_normals, strict=True):
            # Brute force over every face of the original: the point lies on it, and its true normal is
            # the inward normal of a face it lies on.
            gaps = np.linalg.norm(
                trimesh.triangles.closest_point(corners, np.tile(point, (len(corners), 1))) - point, axis=1
            )
            assert gaps.min() <= 1e-7, f"contact {gaps.min() * 1e3:.4f} mm off the original mesh"
            touching = np.flatnonzero(gaps <= gaps.min() + 1e-9)
            assert np.min(np.linalg.norm(-mesh.face_normals[touching] - normal, axis=1)) <= 1e-9


def test_a_mesh_above_the_face_budget_is_planned_simplified_on_the_original_surface(hand):
    mesh = _bumpy_sphere(5)
    result = plan(hand, mesh, mass=MASS, use_vision=False, n_candidates=1500, max_grasps=2, face_budget=2000)
    _check_on_original(hand, mesh, result, 2000)
    # Within the budget the mesh is planned on as it is, and nothing is said.
    planned, note = planning_mesh(mesh, len(mesh.faces))
    assert planned is mesh and note is None


@pytest.mark.slow
def test_a_200k_face_mesh_is_planned_simplified_on_the_original_surface(hand):
    mesh = _bumpy_sphere(7, faces=200_000)
    result = plan(hand, mesh, mass=MASS, use_vision=True, max_grasps=2)
    _check_on_original(hand, mesh, result, 50_000)
