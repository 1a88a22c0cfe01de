"""Cross-laser sensor: accuracy against analytic truth, invalid cases, noise model, posture, aiming."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest
import trimesh

from graspopt import GraspError, aim_sensors, estimate_pose, load_object, measure_cross, measure_with_hand
from graspopt.ik import solve_ik
from graspopt.objects import true_normal
from graspopt.vision import (
    Camera,
    RayCaster,
    SensorErrors,
    back_off_fingers,
    look_at,
    measurements_to_arrays,
    pose_error,
    rig_poses,
    ring_scan,
    scan_with_hand,
)

pytest.importorskip("pybullet_data")


def angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def oblique_beam(outward, incidence, rng):
    """Unit beam direction hitting a surface of outward normal ``outward`` at ``incidence`` rad."""
    side = np.cross(outward, rng.normal(size=3))
    side /= np.linalg.norm(side)
    return -np.cos(incidence) * outward + np.sin(incidence) * side


def ray_sphere(origin, direction, radius):
    """First intersection distance of a ray with the analytic sphere |x| = radius."""
    b = origin @ direction
    return -b - np.sqrt(b * b - (origin @ origin - radius**2))


# ------------------------------------------------------------------------------------- camera


def test_camera_projection_round_trip_and_image_bounds():
    cam = Camera.default()
    assert (cam.width, cam.height, cam.fx) == (640, 480, 500.0)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.05, 0.05, (20, 2)), rng.uniform(0.05, 0.2, 20)])
    px, depth = cam.project(pts)
    np.testing.assert_allclose(cam.back_project(px, depth), pts, atol=1e-15)
    # K [x/z, y/z, 1] is the pixel: the same projection written with the intrinsic matrix.
    homogeneous = (cam.K @ pts.T).T
    np.testing.assert_allclose(px, homogeneous[:, :2] / homogeneous[:, 2:], rtol=1e-12)
    assert np.isnan(cam.project([[0.0, 0.0, -1.0]])[0]).all()
    assert cam.in_image([[cam.cx, cam.cy]], margin=200)[0]
    assert not cam.in_image([[-1.0, 10.0], [10.0, 480.0]]).any()
    with pytest.raises(GraspError, match="fx"):
        Camera(fx=-1.0)


def test_camera_projection_is_its_formula_bit_for_bit():
    """Camera.project and back_project, computed in place, give the bits of their formulas
    ``(f_x x / z + c_x, f_y y / z + c_y)`` and ``((u - c_x) / f_x, (v - c_y) / f_y, 1)`` written out."""
    cam = Camera(width=320, height=240, fx=412.3, fy=398.7, cx=161.1, cy=118.9)
    rng = np.random.default_rng(5)
    pts = np.column_stack([rng.uniform(-0.05, 0.05, (500, 2)), rng.uniform(0.01, 0.3, 500)])
    px, depth = cam.project(pts)
    x, y, z = pts.T
    np.testing.assert_array_equal(px, np.column_stack([cam.fx * x / z + cam.cx, cam.fy * y / z + cam.cy]))
    np.testing.assert_array_equal(depth, z)
    rays = cam.back_project(px)
    u, v = px.T
    expected = np.column_stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, np.ones(500)])
    np.testing.assert_array_equal(rays, expected)


def test_look_at_and_rig_poses():
    target = np.array([0.01, 0.02, 0.03])
    laser, cam = rig_poses(target, [1.0, 0.2, -0.1], 0.1, 0.05, roll=0.4)
    for T in (laser, cam):
        np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
        assert np.linalg.det(T[:3, :3]) > 0
        towards = (target - T[:3, 3]) / np.linalg.norm(target - T[:3, 3])
        np.testing.assert_allclose(T[:3, 2], towards, atol=1e-12)
    assert np.linalg.norm(target - laser[:3, 3]) == pytest.approx(0.1)
    assert np.linalg.norm(cam[:3, 3] - laser[:3, 3]) == pytest.approx(0.05)
    # The camera is 45 degrees from both light planes: equal components along x_L and y_L.
    offset = cam[:3, 3] - laser[:3, 3]
    assert offset @ laser[:3, 0] == pytest.approx(offset @ laser[:3, 1])
    with pytest.raises(GraspError):
        look_at([0, 0, 0], [0, 0, 0])


# ------------------------------------------------------------------ noise-free accuracy


@pytest.mark.parametrize("distance", [0.05, 0.1, 0.15])
def test_sphere_noise_free_accuracy_against_analytic_sphere(distance):
    radius = 0.03
    mesh = load_object("sphere", radius=radius, subdivisions=5)
    rng = np.random.default_rng(int(distance * 1000))
    valid = 0
    for _ in range(8):
        outward = rng.normal(size=3)
        outward /= np.linalg.norm(outward)
        beam = oblique_beam(outward, rng.uniform(0.0, np.radians(45)), rng)
        laser, cam = rig_poses(radius * outward, beam, distance, 0.05, roll=rng.uniform(0, np.pi))
        meas = measure_cross(mesh, laser, cam)
        if not meas.valid:
            assert meas.reason.startswith("grazing")  # the camera side of a sphere can be grazing
            continue
        valid += 1
        true_range = ray_sphere(laser[:3, 3], laser[:3, 2], radius)
        true_point = laser[:3, 3] + true_range * laser[:3, 2]
        assert abs(meas.range - true_range) <= 0.05e-3
        assert np.linalg.norm(meas.point - true_point) <= 0.05e-3
        assert angle_deg(meas.normal, -true_point / radius) <= 0.2
        assert meas.normal @ laser[:3, 2] > 0  # into the object, along the beam's side
    assert valid >= 6


def test_cylinder_noise_free_accuracy_against_analytic_cylinder():
    radius = 0.03
    mesh = load_object("cylinder", radius=radius, height=0.07, sections=512)
    rng = np.random.default_rng(7)
    valid = 0
    for _ in range(16):
        theta, z = rng.uniform(0, 2 * np.pi), rng.uniform(-0.02, 0.02)
        outward = np.array([np.cos(theta), np.sin(theta), 0.0])
        target = np.array([radius * np.cos(theta), radius * np.sin(theta), z])
        beam = oblique_beam(outward, rng.uniform(0.0, np.radians(40)), rng)
        laser, cam = rig_poses(target, beam, rng.uniform(0.05, 0.15), 0.05, roll=rng.uniform(0, np.pi))
        meas = measure_cross(mesh, laser, cam)
        if not meas.valid:
            continue
        valid += 1
        # Analytic ray-cylinder intersection (the side): |(o + t d)_xy| = radius.
        o, d = laser[:3, 3], laser[:3, 2]
        a, b, c = d[:2] @ d[:2], o[:2] @ d[:2], o[:2] @ o[:2] - radius**2
        true_range = (-b - np.sqrt(b * b - a * c)) / a
        true_point = o + true_range * d
        assert abs(meas.range - true_range) <= 0.05e-3
        assert np.linalg.norm(meas.point - true_point) <= 0.05e-3
        radial = true_point * [1, 1, 0] / radius
        assert angle_deg(meas.normal, -radial) <= 0.2
        np.testing.assert_allclose(true_normal(mesh, true_point), -radial, atol=1e-12)
    assert valid >= 12


def test_box_face_noise_free_is_exact():
    box = load_object("box")
    rng = np.random.default_rng(2)
    for _ in range(6):
        target = np.array([0.03, rng.uniform(-0.015, 0.015), rng.uniform(-0.01, 0.01)])
        beam = oblique_beam(np.array([1.0, 0, 0]), rng.uniform(0, np.radians(50)), rng)
        laser, cam = rig_poses(target, beam, rng.uniform(0.05, 0.15), 0.06, roll=rng.uniform(0, np.pi))
        meas = measure_cross(box, laser, cam)
        assert meas.valid, meas.reason
        np.testing.assert_allclose(meas.point, target, atol=1e-8)
        np.testing.assert_allclose(meas.normal, [-1.0, 0.0, 0.0], atol=1e-8)
        assert meas.incidence == pytest.approx(np.arccos(-beam[0]), abs=1e-7)
        assert meas.rms < 1e-7


# ------------------------------------------------------------------------ invalid results


def _assert_invalid(meas, prefix):
    assert not meas.valid
    assert meas.reason.startswith(prefix + ":"), meas.reason
    assert np.isnan(meas.point).all() and np.isnan(meas.normal).all() and np.isnan(meas.range)


def test_missed_outside_image_and_no_baseline():
    box = load_object("box")
    laser, cam = rig_poses([0.03, 0.2, 0.0], [-1, 0, 0], 0.1, 0.05)
    _assert_invalid(measure_cross(box, laser, cam), "missed")
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1, 0, 0], 0.1, 0.05)
    away = look_at(cam[:3, 3], cam[:3, 3] + [0.0, 1.0, 0.0])
    _assert_invalid(measure_cross(box, laser, away), "outside_image")
    # A camera in the x-z light plane sees that stripe edge-on.
    in_plane = look_at(laser[:3, 3] + 0.05 * laser[:3, 0], [0.03, 0.0, 0.0])
    _assert_invalid(measure_cross(box, laser, in_plane), "no_baseline")


def test_occluded_crossing():
    box = load_object("box")
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1, 0, 0], 0.1, 0.05)
    blocker = trimesh.creation.box(extents=(0.01, 0.01, 0.01))
    blocker.apply_translation(0.5 * (cam[:3, 3] + [0.03, 0.0, 0.0]))
    scene = trimesh.util.concatenate([box, blocker])
    assert scene.is_watertight
    _assert_invalid(measure_cross(scene, laser, cam), "occluded")
    # Behind the object: the camera sees the box's far side only.
    behind = look_at([-0.1, 0.02, 0.01], [0.03, 0.0, 0.0])
    _assert_invalid(measure_cross(box, laser, behind), "occluded")


def test_grazing_beam_and_grazing_view():
    box = load_object("box")
    target = np.array([0.03, 0.0, 0.0])
    beam = oblique_beam(np.array([1.0, 0.0, 0.0]), np.radians(80), np.random.default_rng(0))
    laser = look_at(target - 0.1 * beam, target)
    cam = look_at(target + np.array([0.1, 0.03, 0.03]), target)
    _assert_invalid(measure_cross(box, laser, cam), "grazing")
    beam = oblique_beam(np.array([1.0, 0.0, 0.0]), np.radians(60), np.random.default_rng(0))
    meas = measure_cross(box, *rig_poses(target, beam, 0.1, 0.05))
    assert meas.valid and np.degrees(meas.incidence) == pytest.approx(60.0, abs=1e-6)
    laser, _ = rig_poses(target, [-1, 0, 0], 0.1, 0.05)
    cam = look_at(target + np.array([0.01, 0.07, 0.07]), target)
    _assert_invalid(measure_cross(box, laser, cam), "grazing")


def test_edge_and_too_few_points():
    box = load_object("box")
    # The crossing 1 mm from the edge y = 25 mm, both faces lit and seen: a crease in stripe x.
    laser, cam = rig_poses([0.03, 0.024, 0.0], [-1, -1, 0], 0.1, 0.05, roll=0.2)
    _assert_invalid(measure_cross(box, laser, cam), "edge")
    # A 2 mm stick: the stripe across it leaves the object within 1 mm of the crossing.
    stick = load_object("box", extents=(0.01, 0.002, 0.06))
    laser, cam = rig_poses([0.005, 0.0, 0.0], [-1, 0, 0], 0.08, 0.05)
    meas = measure_cross(stick, laser, cam)
    _assert_invalid(meas, "too_few_points")


def random_surface_target(caster, rng):
    """A random direction ``d`` and the first surface point a ray along it from ``-0.3 d`` hits."""
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    return caster.first_hits((-0.3 * d)[None], d[None])[0][0], d


@pytest.mark.parametrize("noise_px", [0.0, 0.2])
def test_valid_means_right_on_a_box_with_edges_and_corners(noise_px):
    """Random rigs aimed anywhere on a box, edges and corners included: no wrong answer is valid."""
    box = load_object("box")
    caster = RayCaster(box)
    rng = np.random.default_rng(21)
    valid = 0
    for i in range(60):
        target, d = random_surface_target(caster, rng)
        beam = d + 0.5 * rng.normal(size=3)
        distance, baseline = rng.uniform(0.05, 0.15), rng.uniform(0.02, 0.08)
        laser, cam = rig_poses(target, beam, distance, baseline, rng.uniform(0, 3))
        meas = measure_cross(box, laser, cam, noise_px=noise_px, rng=i)
        if not meas.valid:
            assert meas.reason.split(":")[0] in (
                "occluded",
                "grazing",
                "edge",
                "too_few_points",
                "uncertain",
                "outside_image",
            )
            continue
        valid += 1
        truth, _ = caster.first_hits(laser[None, :3, 3], laser[None, :3, 2])
        error = np.radians(angle_deg(meas.normal, true_normal(box, truth[0])))
        assert error <= 4 * meas.angle_std + 1e-6
        assert abs(np.linalg.norm(meas.point - truth[0])) <= 4 * meas.range_std + 1e-7
    assert valid >= 20


def test_faceted_mesh_noise_free_valid_normals_match_faces():
    mesh = load_object("random/100")
    caster = RayCaster(mesh)
    rng = np.random.default_rng(4)
    valid = 0
    for _ in range(40):
        target, d = random_surface_target(caster, rng)
        laser, cam = rig_poses(target, d + 0.3 * rng.normal(size=3), 0.1, 0.05, rng.uniform(0, 3))
        meas = measure_cross(mesh, laser, cam)
        if meas.valid:
            valid += 1
            # Creases under ~6 degrees pass the residual test: the normal averages those facets.
            assert angle_deg(meas.normal, true_normal(mesh, meas.point)) < 3.0
    assert valid >= 10


# ------------------------------------------------------------------------------ noise model


def test_noise_statistics_match_reported_uncertainty_and_triangulation_model():
    box = load_object("box")
    target = np.array([0.03, 0.0, 0.0])
    distance, baseline, sigma_px = 0.1, 0.05, 0.2
    laser, cam = rig_poses(target, [-1, 0, 0], distance, baseline)
    rng = np.random.default_rng(5)
    runs = [measure_cross(box, laser, cam, noise_px=sigma_px, rng=rng) for _ in range(150)]
    assert all(m.valid for m in runs)
    ranges = np.array([m.range for m in runs])
    normal_errors = np.radians([angle_deg(m.normal, [-1, 0, 0]) for m in runs])
    assert abs(ranges.mean() - distance) < 4 * ranges.std() / np.sqrt(len(runs))  # unbiased
    reported = np.median([m.range_std for m in runs])
    assert 0.6 < ranges.std() / reported < 1.6
    # Two dof of normal error: E[angle^2] = angle_std^2.
    assert 0.6 < np.sqrt(np.mean(normal_errors**2)) / np.median([m.angle_std for m in runs]) < 1.6
    # One stripe point: sigma_z ~ z^2 sigma_px / (f b) for the camera 45 deg off both planes
    # (its baseline perpendicular to a light plane is b / sqrt(2)); the fit averages n points.
    point_sigma = distance**2 * sigma_px / (500.0 * baseline / np.sqrt(2))
    n = np.mean([sum(m.n_points) for m in runs])
    assert point_sigma / np.sqrt(n) < ranges.std() < point_sigma


def test_noise_is_reproducible_with_a_seed_and_zero_noise_is_exact():
    sphere = load_object("sphere", subdivisions=4)
    laser, cam = rig_poses([0.0, 0.0, 0.03], [0.2, 0.1, -1.0], 0.08, 0.05)
    a = measure_cross(sphere, laser, cam, noise_px=0.3, rng=9)
    b = measure_cross(sphere, laser, cam, noise_px=0.3, rng=np.random.default_rng(9))
    assert a.valid and a.range == b.range and np.array_equal(a.normal, b.normal)
    exact = measure_cross(sphere, laser, cam)
    # Noise-free, the only predicted error is the facets' own misfit (tens of micrometres here).
    assert exact.range != a.range and exact.budget["stripe"][0, 0] == 0 < a.budget["stripe"][0, 0]
    assert abs(exact.range - 0.08) < 3 * exact.range_std < 1e-4


# --------------------------------------------------------------------------- input checks


def test_bad_inputs_raise_grasp_error():
    box = load_object("box")
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1, 0, 0], 0.1, 0.05)
    with pytest.raises(GraspError, match="laser_pose"):
        measure_cross(box, np.eye(3), cam)
    skew = cam.copy()
    skew[:3, :3] *= 2.0
    with pytest.raises(GraspError, match="camera_pose"):
        measure_cross(box, laser, skew)
    with pytest.raises(GraspError, match="noise_px"):
        measure_cross(box, laser, cam, noise_px=-0.1)
    with pytest.raises(GraspError, match="camera"):
        measure_cross(box, laser, cam, camera="opencv")
    with pytest.raises(GraspError, match="empty"):
        measure_cross(trimesh.Trimesh(), laser, cam)


def test_open_mesh_warns_that_normals_may_be_ambiguous():
    box = load_object("box")
    open_box = trimesh.Trimesh(box.vertices, box.faces[2:], process=False)  # one face removed
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1, 0, 0], 0.1, 0.05)
    with pytest.warns(UserWarning, match="not watertight"):
        measure_cross(open_box, laser, cam)


def test_pure_python_ray_backend_works_with_a_warning():
    sphere = load_object("sphere", subdivisions=4)
    laser, cam = rig_poses([0.0, 0.0, 0.03], [0.2, 0.1, -1.0], 0.08, 0.05)
    fast = measure_cross(sphere, laser, cam)
    slow_mesh = sphere.copy()
    slow_mesh.ray = trimesh.ray.ray_triangle.RayMeshIntersector(slow_mesh)
    with pytest.warns(RuntimeWarning, match="pure-Python"):
        slow = measure_cross(slow_mesh, laser, cam)
    assert fast.valid and slow.valid
    assert slow.range == pytest.approx(fast.range, abs=1e-9)
    np.testing.assert_allclose(slow.normal, fast.normal, atol=1e-9)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        measure_cross(sphere, laser, cam)  # embree: no warning


def test_a_mesh_and_its_ray_caster_are_freed_together():
    """The cache of ray casters by mesh does not keep the mesh alive (it did through trimesh's
    intersector, and a session placing a thousand meshes ran out of embree devices and crashed)."""
    import gc
    import weakref

    from graspopt.vision.rays import ray_caster

    mesh = load_object("box")
    hits = ray_caster(mesh).first_hits(np.array([[0.0, 0.0, 0.1]]), np.array([[0.0, 0.0, -1.0]]))[1]
    assert hits[0] == pytest.approx(0.1 - mesh.bounds[1, 2])
    alive = weakref.ref(mesh)
    del mesh
    gc.collect()
    assert alive() is None


def test_one_ray_distance_is_the_batch_distance_bit_for_bit():
    """A single ray's hit distance (computed in Python floats) is the one the same ray gets in a batch
    (numpy), bit for bit, on a mesh and on a rigid copy of it; a miss is inf either way."""
    from graspopt.vision import placed_copy
    from graspopt.vision.rays import ray_caster

    mesh = load_object("random/003")
    pose = np.eye(4)
    pose[:3, 3] = [0.0, 0.01, 0.1]
    rng = np.random.default_rng(6)
    for body in (mesh, placed_copy(mesh, pose)):
        caster = ray_caster(body)
        origins = body.centroid + rng.normal(scale=0.1, size=(400, 3))
        directions = body.centroid - origins + rng.normal(scale=0.03, size=(400, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        faces, distances = caster.first_distances(origins, directions)
        assert 100 < (faces >= 0).sum() < 400
        for k in range(len(origins)):
            face, distance = caster.first_distances(origins[k : k + 1], directions[k : k + 1])
            assert face[0] == faces[k] and distance[0] == distances[k]


def test_first_hits_among_takes_the_nearer_body_and_agrees_with_the_box_faces():
    """Rays down onto a box with a smaller box above it: the first hit is the nearer face, at the
    distance the faces' heights give; a ray past both misses (inf, -1, NaN point)."""
    from graspopt.vision.rays import first_distances_among, first_hits_among, ray_caster

    below = trimesh.creation.box(extents=[0.02, 0.02, 0.02])  # top face at z = 0.01
    above = trimesh.creation.box(extents=[0.01, 0.01, 0.01])
    above.apply_translation([0.0, 0.0, 0.05])  # top face at z = 0.055
    casters = (ray_caster(below), ray_caster(above, closed=True))
    origins = np.array([[0.0, 0.0, 0.1], [0.008, -0.003, 0.1], [0.05, 0.0, 0.1]])
    directions = np.tile([0.0, 0.0, -1.0], (3, 1))
    points, distance, source, faces = first_hits_among(casters, origins, directions)
    np.testing.assert_allclose(distance[:2], [0.1 - 0.055, 0.1 - 0.01], atol=1e-12)
    assert distance[2] == np.inf and list(source) == [1, 0, -1] and faces[2] == -1
    np.testing.assert_allclose(points[:2], origins[:2] + distance[:2, None] * directions[:2], atol=1e-15)
    assert np.isnan(points[2]).all()
    np.testing.assert_allclose(casters[1].face_normals[faces[0]], [0.0, 0.0, 1.0], atol=1e-12)
    only = first_distances_among(casters, origins, directions)
    np.testing.assert_array_equal(only[0], distance)
    np.testing.assert_array_equal(only[1], source)
    np.testing.assert_array_equal(only[2], faces)
    tri, own = casters[0].first_distances(origins, directions)
    assert tri[2] == -1 and own[0] == pytest.approx(0.09, abs=1e-12)


def test_moving_the_mesh_is_seen_by_the_next_measurement():
    """The per-mesh ray cache follows edits of the mesh, a new array or one changed in place (it is
    keyed on the mesh's data)."""
    box = load_object("box")
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1, 0, 0], 0.1, 0.05)
    before = measure_cross(box, laser, cam)
    box.apply_translation([-0.004, 0.0, 0.0])
    after = measure_cross(box, laser, cam)
    assert before.valid and after.valid
    assert after.range - before.range == pytest.approx(0.004, abs=1e-9)
    box.vertices[:, 0] -= 0.002
    assert measure_cross(box, laser, cam).range - after.range == pytest.approx(0.002, abs=1e-9)


# -------------------------------------------------------------------------------- posture


def _posed(mesh, angle_deg, axis, offset):
    pose = trimesh.transformations.rotation_matrix(np.radians(angle_deg), axis)
    pose[:3, 3] = offset
    moved = mesh.copy()
    moved.apply_transform(pose)
    return moved, pose


@pytest.mark.parametrize("name", ["box", "random/007"])
def test_posture_recovers_a_known_offset_from_noise_free_scans(name):
    mesh = load_object(name)
    held, true_pose = _posed(mesh, 5.0, [0.3, -0.5, 1.0], [0.003, -0.002, 0.004])
    points, normals = measurements_to_arrays(ring_scan(held, distance=0.1))
    assert len(points) >= 20
    start_t, start_r = pose_error(np.eye(4), true_pose)
    est = estimate_pose(mesh, points, normals)
    assert est.converged and est.rank == 6
    t_err, r_err = pose_error(est.pose, true_pose)
    assert t_err <= 1e-3 and np.degrees(r_err) <= 1.0
    assert t_err < 0.05 * start_t and r_err < 0.05 * start_r
    # The measured points lie on the mesh at the estimated pose.
    assert est.rms < 5e-6


def test_posture_from_noisy_scan_and_unobservable_spin_of_a_cylinder():
    duck = load_object("duck")
    held, true_pose = _posed(duck, 4.0, [1.0, 0.2, 0.1], [-0.002, 0.003, 0.001])
    points, normals = measurements_to_arrays(ring_scan(held, distance=0.1, noise_px=0.2, rng=3))
    est = estimate_pose(duck, points, normals)
    t_err, r_err = pose_error(est.pose, true_pose)
    assert est.converged and t_err <= 1e-3 and np.degrees(r_err) <= 1.0

    cyl = load_object("cylinder")
    held, true_pose = _posed(cyl, 3.0, [0.0, 0.0, 1.0], [0.002, -0.001, 0.0])
    points, normals = measurements_to_arrays(ring_scan(held, distance=0.1))
    est = estimate_pose(cyl, points, normals)
    # Side points only: the spin about the axis and the slide along it stay undetermined.
    assert est.converged and est.rank == 4
    np.testing.assert_allclose(est.pose[:2, 3], true_pose[:2, 3], atol=1e-4)
    # ... and the estimate names them: a rotation about the axis (z) and a translation along it.
    free = est.free_directions
    assert free.shape == (2, 6) and np.abs(free[:, [0, 1, 3, 4]]).max() < 0.05  # a faceted cylinder
    assert abs(np.linalg.det(free[:, [2, 5]])) > 0.99  # spanning the spin and the slide


def test_estimate_pose_bad_input():
    box = load_object("box")
    with pytest.raises(GraspError, match="points"):
        estimate_pose(box, np.zeros((3, 3)))
    with pytest.raises(GraspError, match="normals"):
        estimate_pose(box, np.zeros((8, 3)), normals=np.zeros((7, 3)))
    with pytest.raises(GraspError, match=r"mesh must be a trimesh\.Trimesh, got str"):
        estimate_pose("box", np.zeros((8, 3)))


# ----------------------------------------------------------------------------- paper hand


@pytest.fixture(scope="module")
def paper_hand():
    import graspopt

    return graspopt.load_hand("paper")


def held_box(hand):
    """A 30 mm cube held where the sensing fingers look at their neutral angles."""
    centre = np.array([0.0, 0.0, hand.frame_pose(hand.neutral(), "laser")[2, 3]])
    box = load_object("box", extents=(0.03, 0.03, 0.03))
    box.apply_translation(centre)
    return box, centre


def finger1_aside(hand, twist: float = -0.8):
    """The neutral configuration with finger 1 twisted aside by ``twist`` (rad): upright, it stands
    where the laser's mast must be to light the held box's face from ``held_box``'s centre +
    (0.2, 0.05, 0.05)."""
    q0 = hand.neutral()
    q0[hand.finger_dofs("finger1")[0]] = twist
    return q0


def test_aiming_on_the_paper_hand_measures_the_target(paper_hand):
    box, centre = held_box(paper_hand)
    caster = RayCaster(box)
    sensing = np.r_[paper_hand.finger_dofs("eye"), paper_hand.finger_dofs("laser")]
    successes, reasons = 0, []
    for az in np.radians([30.0, 90.0, 150.0, 270.0]):
        for el in np.radians([-20.0, 0.0, 20.0]):
            out = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
            target = caster.first_hits((centre + 0.2 * out)[None], (-out)[None])[0][0]
            q, ok, reason = aim_sensors(paper_hand, target, box)
            if not ok:
                assert reason.split(":")[0] in (
                    "unreachable",
                    "occluded",
                    "no_baseline",
                    "outside_image",
                    "grazing",
                    "too_few_points",
                    "edge",
                    "uncertain",
                ), reason
                np.testing.assert_array_equal(q, paper_hand.neutral())
                reasons.append(reason)
                continue
            successes += 1
            laser = paper_hand.frame_pose(q, "laser")
            off_axis = np.cross(laser[:3, 2], target - laser[:3, 3])
            assert np.linalg.norm(off_axis) < 1e-6 and laser[:3, 2] @ (target - laser[:3, 3]) > 0
            # Only the sensing fingers move (and fingertips touching the box back off, once).
            backed = back_off_fingers(paper_hand, paper_hand.neutral(), box)
            np.testing.assert_array_equal(np.delete(q, sensing), np.delete(backed, sensing))
            assert np.all(q >= paper_hand.lower - 1e-12) and np.all(q <= paper_hand.upper + 1e-12)
            meas = measure_with_hand(paper_hand, q, box, errors=SensorErrors.exact())
            assert meas.valid
            np.testing.assert_allclose(meas.point, target, atol=1e-7)
            assert angle_deg(meas.normal, true_normal(box, target)) < 1e-4
            noisy = measure_with_hand(paper_hand, q, box, rng=1)  # default 0.2 px
            if noisy.valid:
                assert np.linalg.norm(noisy.point - target) < 5 * noisy.range_std + 1e-6
    assert successes >= 2, reasons


def test_sensing_calls_name_their_bad_input(paper_hand):
    """The aiming's and the scan's public calls reject a bad finger, target, points, mesh, joint
    values, error model or camera with a GraspError that names it (not a KeyError or a broadcast
    error from deep inside)."""
    from graspopt.vision import laser_reachable, measure_contact, measure_posture, point_finger

    box = trimesh.creation.box(extents=(0.05, 0.05, 0.04))
    q = paper_hand.neutral()
    with pytest.raises(GraspError, match=r"unknown sensing finger 'thumb'; valid: \['eye', 'laser'\]"):
        point_finger(paper_hand, q, "thumb", [0.0, 0.0, 0.1])
    with pytest.raises(GraspError, match="target must have shape"):
        point_finger(paper_hand, q, "laser", [0.0, 0.0])
    with pytest.raises(GraspError, match=r"target\[0\] is not finite"):
        point_finger(paper_hand, q, "laser", [np.nan, 0.0, 0.1])
    with pytest.raises(GraspError, match=r"errors must be a graspopt\.vision\.SensorErrors, got int"):
        measure_contact(paper_hand, [0.0, 0.0, 0.07], box, errors=1)
    with pytest.raises(GraspError, match=r"camera must be a graspopt\.Camera, got str"):
        measure_contact(paper_hand, [0.0, 0.0, 0.07], box, camera="wide")
    with pytest.raises(GraspError, match=r"max_checks must be an integer, got None"):
        aim_sensors(paper_hand, [0.0, 0.0, 0.02], box, max_checks=None)
    with pytest.raises(GraspError, match=r"eye_grid must be two counts \(ring, bend\), got 5"):
        measure_contact(paper_hand, [0.0, 0.0, 0.02], box, eye_grid=5)
    with pytest.raises(GraspError, match=r"grazing_deg must be in \[0, 90\], got 120"):
        aim_sensors(paper_hand, [0.0, 0.0, 0.02], box, grazing_deg=120)
    with pytest.raises(GraspError, match="normal must be a unit vector, got one of length 2"):
        measure_contact(paper_hand, [0.0, 0.0, 0.02], box, normal=[0.0, 0.0, -2.0])
    with pytest.raises(GraspError, match="normal must have shape"):
        measure_contact(paper_hand, [0.0, 0.0, 0.02], box, normal=[0.0, -1.0])
    with pytest.raises(GraspError, match="points must have shape"):
        laser_reachable(paper_hand, box, [[0.0, 0.0]], [[0.0, 0.0, 1.0]])
    with pytest.raises(GraspError, match="normals has 2 rows, expected 3"):
        laser_reachable(paper_hand, box, np.zeros((3, 3)), np.zeros((2, 3)))
    with pytest.raises(GraspError, match=r"mesh must be a trimesh\.Trimesh, got str"):
        laser_reachable(paper_hand, "box", np.zeros((3, 3)), np.zeros((3, 3)))
    with pytest.raises(GraspError, match=r"ring_angles must be a \(k,\) array of numbers, got str"):
        scan_with_hand(paper_hand, box, ring_angles="all")
    with pytest.raises(GraspError, match=r"bends\[0\] is not finite"):
        scan_with_hand(paper_hand, box, bends=[np.nan])
    with pytest.raises(GraspError, match=r"errors must be a graspopt\.vision\.SensorErrors, got int"):
        scan_with_hand(paper_hand, box, errors=1)
    with pytest.raises(GraspError, match=r"grasp must be a graspopt\.Grasp .*, got str"):
        measure_posture(paper_hand, box, "best")


def test_measure_contact_with_the_known_normal_measures_as_without(paper_hand):
    """The surface normal a caller passes (a planner's sampled contact: the face's) is the one the
    aiming finds itself on the mesh: the same measurement, from the same random draws."""
    from graspopt.vision import measure_contact

    box, centre = held_box(paper_hand)
    target = centre + np.array([0.0, 0.015, 0.0])  # the centre of the face towards +y
    found = measure_contact(paper_hand, target, box, rng=3)
    given = measure_contact(paper_hand, target, box, rng=3, normal=[0.0, -1.0, 0.0])
    assert found[0] is not None and found[0].valid, found[2]
    np.testing.assert_array_equal(given[0].point, found[0].point)
    np.testing.assert_array_equal(given[0].normal, found[0].normal)
    np.testing.assert_array_equal(given[1], found[1])
    # It is the normal the aiming uses: one along the face, the beam would graze the surface.
    along = measure_contact(paper_hand, target, box, rng=3, normal=[0.0, 0.0, -1.0])
    assert along[0] is None and "grazing" in along[2]


def test_aiming_fails_with_a_reason(paper_hand):
    q, ok, reason = aim_sensors(paper_hand, [0.0, 0.0, -0.3])  # far below the palm
    assert not ok and reason.startswith("unreachable")
    np.testing.assert_array_equal(q, paper_hand.neutral())
    with pytest.raises(GraspError, match="target"):
        aim_sensors(paper_hand, [0.0, 0.0])
    with pytest.raises(GraspError, match="sensing fingers"):
        measure_with_hand(object(), paper_hand.neutral(), load_object("box"))


def test_hand_ring_scan_recovers_the_pose_of_a_held_box(paper_hand):
    """Fig. 7: the laser finger sweeps its ring gear, the eyed finger follows, ICP finds the pose."""
    # Below the sensors' neutral height, so that the sweep sees the top face as well as the sides.
    centre = np.array([0.0, 0.0, paper_hand.frame_pose(paper_hand.neutral(), "laser")[2, 3] - 0.035])
    box = load_object("box", extents=(0.03, 0.03, 0.03))
    true_pose = trimesh.transformations.rotation_matrix(np.radians(4.0), [0.3, -0.5, 1.0])
    true_pose[:3, 3] = centre + np.array([0.002, -0.001, 0.002])
    held = box.copy()
    held.apply_transform(true_pose)
    scan = scan_with_hand(paper_hand, held, errors=SensorErrors.exact())
    for q, meas in scan:
        assert np.all(q >= paper_hand.lower - 1e-12) and np.all(q <= paper_hand.upper + 1e-12)
        if meas.valid:
            np.testing.assert_allclose(
                meas.point,
                paper_hand.frame_pose(q, "laser")[:3, 3]
                + meas.range * paper_hand.frame_pose(q, "laser")[:3, 2],
                atol=1e-12,
            )
    points, normals = measurements_to_arrays(scan)
    assert len(points) >= 12
    expected = np.eye(4)
    expected[:3, 3] = centre
    est = estimate_pose(box, points, normals, initial=expected)
    assert est.converged and est.rank == 6
    t_err, r_err = pose_error(est.pose, true_pose)
    assert t_err <= 1e-9 and np.degrees(r_err) <= 1e-6  # exact sensing: the pose itself
    # The default error model, over seeded scans: each error is a draw, so the bound is on
    # the draws (the calibration and encoder terms are common to a scan's points).
    errs = []
    for seed in range(8):
        pts, nrm = measurements_to_arrays(scan_with_hand(paper_hand, held, rng=seed))
        est = estimate_pose(box, pts, nrm, initial=expected)
        assert est.converged and est.rank == 6
        errs.append(pose_error(est.pose, true_pose))
    t_errs, r_errs = np.array(errs).T
    assert t_errs.max() <= 0.2e-3 and np.degrees(np.median(r_errs)) <= 1.0


def test_laser_reachable_screens_hidden_faces_and_agrees_with_aiming(paper_hand):
    from graspopt.vision import laser_reachable

    box = trimesh.creation.box(extents=(0.05, 0.05, 0.04))
    box.apply_translation((0.0, 0.0, 0.05))  # its top face below the sensors, which look down
    rng = np.random.default_rng(3)
    # Points on the bottom face (facing the palm, below every sensor) and on the top face.
    xy = rng.uniform(-0.02, 0.02, size=(30, 2))
    bottom = np.c_[xy, np.full(30, 0.03)]
    top = np.c_[xy, np.full(30, 0.07)]
    up, down = np.tile([0.0, 0.0, 1.0], (30, 1)), np.tile([0.0, 0.0, -1.0], (30, 1))
    assert not laser_reachable(paper_hand, box, bottom, up).any()
    lit = laser_reachable(paper_hand, box, top, down)
    assert lit.sum() >= 10
    # A screen, not a verdict: most points it passes are measured by the full aiming.
    aimed = [aim_sensors(paper_hand, p, mesh=box)[1] for p in top[lit][:10]]
    assert sum(aimed) >= 7


def test_laser_reachable_min_range_only_removes_points(paper_hand):
    from graspopt.vision import laser_reachable

    box = trimesh.creation.box(extents=(0.05, 0.05, 0.04))
    box.apply_translation((0.0, 0.0, 0.05))
    xy = np.random.default_rng(4).uniform(-0.02, 0.02, size=(30, 2))
    top, down = np.c_[xy, np.full(30, 0.07)], np.tile([0.0, 0.0, -1.0], (30, 1))
    lit = laser_reachable(paper_hand, box, top, down)
    near = laser_reachable(paper_hand, box, top, down, min_range=0.03)
    assert lit.any() and not (near & ~lit).any()  # a subset
    # The sensors stand well within half a metre of the palm: nothing is that far away.
    assert not laser_reachable(paper_hand, box, top, down, min_range=0.5).any()


# --------------------------------------------------------------------------- error model


def _monte_carlo(measure, truth_range, truth_normal, runs):
    """Empirical range std and RMS normal angle of ``runs`` measurements, with their median
    predicted counterparts (sqrt of the covariance's range entry and of its normal block's trace)."""
    ms = [measure() for _ in range(runs)]
    assert all(m.valid for m in ms), [m.reason for m in ms if not m.valid][:3]
    range_errors = np.array([m.range - truth_range for m in ms])
    angles = np.radians([angle_deg(m.normal, truth_normal) for m in ms])
    predicted_range = np.median([np.sqrt(m.covariance[0, 0]) for m in ms])
    predicted_angle = np.median([np.sqrt(np.trace(m.covariance[1:, 1:])) for m in ms])
    return range_errors.std(), np.sqrt(np.mean(angles**2)), predicted_range, predicted_angle


@pytest.mark.parametrize("term", ["stripe", "calibration"])
def test_predicted_covariance_matches_monte_carlo_on_a_rig(term):
    """First-order propagation of each error term against 300 draws, within 20 %."""
    box = load_object("box")
    target = np.array([0.03, 0.004, -0.006])
    beam = np.array([-1.0, 0.3, 0.2])
    laser, cam = rig_poses(target, beam, 0.05, 0.03)
    truth = ray_caster_range(box, laser)
    errors = SensorErrors().only(term)
    rng = np.random.default_rng(3)
    std_r, rms_a, pred_r, pred_a = _monte_carlo(
        lambda: measure_cross(box, laser, cam, errors=errors, rng=rng), truth, [-1.0, 0.0, 0.0], 300
    )
    assert abs(std_r / pred_r - 1) < 0.2, (std_r, pred_r)
    assert abs(rms_a / pred_a - 1) < 0.2, (rms_a, pred_a)


def ray_caster_range(mesh, laser):
    return float(RayCaster(mesh).first_hits(laser[None, :3, 3], laser[None, :3, 2])[1][0])


def test_sensor_kinematics_are_the_hands_frame_queries_bit_for_bit(paper_hand):
    """measure_with_hand's poses and Jacobians, from Pinocchio directly: the hand's frame_pose and
    frame_jacobian at random configurations, bit for bit; the actual poses without encoder error are
    the believed ones, and with it they move."""
    from graspopt.vision.cross import _sensor_kinematics, actual_sensor_poses, sensor_frames

    rng = np.random.default_rng(5)
    for _ in range(3):
        q = rng.uniform(np.maximum(paper_hand.lower, -np.pi), np.minimum(paper_hand.upper, np.pi))
        poses, jacobians = _sensor_kinematics(paper_hand, q, jacobians=True)
        for frame, pose, jacobian in zip(sensor_frames(paper_hand), poses, jacobians, strict=True):
            np.testing.assert_array_equal(pose, paper_hand.frame_pose(q, frame))
            np.testing.assert_array_equal(jacobian, paper_hand.frame_jacobian(q, frame))
        exact = actual_sensor_poses(paper_hand, q, SensorErrors.exact(), rng)
        for got, expected in zip(exact, poses, strict=True):
            np.testing.assert_array_equal(got, expected)
        moved = actual_sensor_poses(paper_hand, q, SensorErrors().only("encoder"), rng)
        assert all(np.abs(got - expected).max() > 1e-6 for got, expected in zip(moved, poses, strict=True))


def test_encoder_error_propagates_through_the_kinematics(paper_hand):
    """Sensing-finger joint errors alone: predicted through the frame Jacobians, against 200 draws at
    each of three aimings on the held box's face, pooled (the RMS of the three ratios).

    One aiming's range ratio moves between 1.07 and 1.24 when the laser's joints move by 1e-13 rad
    (the stripes' sampled points change), around a model that predicts the encoder's range error
    about 12 % low; pooled over three aimings it is within 1.10 to 1.17.
    """
    box, centre = held_box(paper_hand)
    start = centre + np.array([0.2, 0.05, 0.05])
    q0 = finger1_aside(paper_hand)
    range_ratios, angle_ratios = [], []
    for aim in ([-0.95, -0.25, -0.2], [-0.95, -0.3, -0.28], [-0.95, -0.27, -0.24]):
        direction = np.array(aim) / np.linalg.norm(aim)
        target = RayCaster(box).first_hits(start[None], direction[None])[0][0]
        q, ok, why = aim_sensors(paper_hand, target, box, q0)
        assert ok, why
        laser = paper_hand.frame_pose(q, "laser")
        truth = ray_caster_range(box, laser)
        normal = true_normal(box, target)
        std_r, rms_a, pred_r, pred_a = _monte_carlo(
            functools.partial(
                measure_with_hand,
                paper_hand,
                q,
                box,
                errors=SensorErrors().only("encoder"),
                rng=np.random.default_rng(4),
            ),
            truth,
            normal,
            200,
        )
        range_ratios.append(std_r / pred_r)
        angle_ratios.append(rms_a / pred_a)
    for ratios in (range_ratios, angle_ratios):
        assert abs(np.sqrt(np.mean(np.square(ratios))) - 1) < 0.2, ratios
    # The default model is worse than its stripe noise alone, and its budget names every term.
    m = measure_with_hand(paper_hand, q, box, rng=5)
    assert set(m.budget) == {"stripe", "surface", "calibration", "encoder"}
    np.testing.assert_allclose(m.covariance, sum(m.budget.values()))
    assert m.range_std > np.sqrt(m.budget["stripe"][0, 0])


def test_contrast_dropout_and_error_model_validation():
    box = load_object("box")
    target = np.array([0.03, 0.0, 0.0])
    # 70 degrees from the normal: a white surface returns cos 70 = 0.34 of full contrast.
    beam = np.array([-np.cos(np.radians(70)), np.sin(np.radians(70)), 0.0])
    laser, cam = rig_poses(target, beam, 0.06, 0.03)
    cam = look_at(target + 0.06 * np.array([1.0, 0.0, 0.4]) / np.linalg.norm([1.0, 0.0, 0.4]), target)
    assert measure_cross(box, laser, cam, errors=SensorErrors.exact(), grazing_deg=80).valid
    dark = SensorErrors(0, 0, 0, 0, min_contrast=0.25, albedo=0.5)
    m = measure_cross(box, laser, cam, errors=dark, grazing_deg=80)
    assert not m.valid and m.reason.startswith("too_few_points") and "contrast" in m.reason
    assert SensorErrors().only("stripe") == SensorErrors(0.2, 0, 0, 0, 0)
    for bad in ({"stripe_px": -1}, {"albedo": 0}, {"min_contrast": 2}, {"encoder_deg": np.nan}):
        with pytest.raises(GraspError):
            SensorErrors(**bad)
    with pytest.raises(GraspError, match="unknown error terms"):
        SensorErrors().only("pixels")


# ------------------------------------------------------------------------- self-occlusion


def test_a_grasping_finger_between_the_camera_and_the_contact_hides_it(paper_hand):
    box, centre = held_box(paper_hand)
    caster = RayCaster(box)
    hidden = 0
    for az in np.radians([0.0, 60.0, 120.0, 180.0, 240.0, 300.0]):
        out = np.array([np.cos(az), np.sin(az), 0.3])
        target = caster.first_hits((centre + 0.2 * out)[None], (-out)[None])[0][0]
        q, ok, _ = aim_sensors(paper_hand, target, box, self_occlusion=False)
        if not ok:
            continue
        exact = SensorErrors.exact()
        assert measure_with_hand(paper_hand, q, box, errors=exact, self_occlusion=False).valid
        # Put the nearest grasping finger's tip on the camera's line of sight, halfway.
        camera = paper_hand.frame_pose(q, "camera")[:3, 3]
        blocker = 0.5 * (camera + target)
        tips = paper_hand.fingertip_positions(q)
        i = int(np.argmin(np.linalg.norm(tips - blocker, axis=1)))
        goals = tips.copy()
        goals[i] = blocker
        up = np.tile([0.0, 0.0, 1.0], (len(goals), 1))
        q_block, _, _ = solve_ik(paper_hand, goals + 0.009 * up, up, q0=q)
        sensing = np.r_[paper_hand.finger_dofs("eye"), paper_hand.finger_dofs("laser")]
        q_block[sensing] = q[sensing]
        if np.linalg.norm(paper_hand.fingertip_positions(q_block)[i] - blocker) > 1e-4:
            continue
        seen = measure_with_hand(paper_hand, q_block, box, errors=exact, self_occlusion=False)
        blocked = measure_with_hand(paper_hand, q_block, box, errors=exact)
        assert seen.valid  # the object alone does not hide it
        assert not blocked.valid and blocked.reason.startswith("occluded") and "hand" in blocked.reason
        hidden += 1
    assert hidden >= 1


def test_backing_off_clears_touching_fingertips_once(paper_hand):
    from graspopt.vision import back_off_fingers

    box, q, _ = _box_grasp(paper_hand)
    backed = back_off_fingers(paper_hand, q, box, standoff=0.02)
    gap = box.nearest.on_surface(paper_hand.fingertip_positions(backed))[1] - 0.009
    assert np.all(gap > 0.4 * 0.02)
    np.testing.assert_array_equal(back_off_fingers(paper_hand, backed, box), backed)


def _box_grasp(hand):
    """``held_box``'s box and a configuration with every fingertip on its nearest point of it."""
    box, _ = held_box(hand)
    tips = hand.fingertip_positions(hand.neutral())
    closest = box.nearest.on_surface(tips)[0]
    inward = (closest - tips) / np.linalg.norm(closest - tips, axis=1, keepdims=True)
    q, ok, _ = solve_ik(hand, closest, inward, q0=hand.neutral())
    assert ok
    return box, q, closest


def test_backed_off_fingers_keep_out_of_the_laser_beams_they_are_given(paper_hand):
    """A beam from beyond a backed-off fingertip to its contact is blocked by the hand; backed off
    clear of that beam, the finger turns one joint and a ray along the beam meets none of the hand's
    links (an independent ray cast on their meshes), its tip still off the surface."""
    from graspopt.vision import back_off_fingers, hand_occluders

    box, q, contacts = _box_grasp(paper_hand)
    backed = back_off_fingers(paper_hand, q, box)
    for i, name in enumerate(paper_hand.grasping_fingers):
        target = contacts[i]
        origin = target + 2.5 * (paper_hand.fingertip_positions(backed)[i] - target)
        length = np.linalg.norm(target - origin)
        beam = ((target - origin) / length)[None]
        assert RayCaster(hand_occluders(paper_hand, backed)).first_hits(origin[None], beam)[1][0] < length
        clear = back_off_fingers(paper_hand, q, box, clear_of=[[origin, target]])
        assert np.isinf(RayCaster(hand_occluders(paper_hand, clear)).first_hits(origin[None], beam)[1][0])
        moved = np.flatnonzero(clear != backed)
        assert len(moved) == 1 and moved[0] in paper_hand.finger_dofs(name)
        gap = box.nearest.on_surface(paper_hand.fingertip_positions(clear))[1] - 0.009
        assert np.all(gap >= 0.2 * 0.02)


def test_a_fingertip_that_cannot_move_back_turns_a_joint_instead(paper_hand):
    """Finger 3 stretched near its limits with a box's bottom face on its tip cannot move the tip
    straight down (every back-off direction here: along the normal, down, and down to either
    side), by 20 mm or 10 mm: it turns one joint by at most 0.4 rad instead, off the surface."""
    from graspopt.ik import move_tip
    from graspopt.vision import back_off_fingers

    q = paper_hand.neutral()
    dofs = paper_hand.finger_dofs("finger3")
    q[dofs] = (-1.5177, -0.5287, 1.3347)
    tip = paper_hand.fingertip_positions(q)[2]
    box = trimesh.creation.box(extents=(0.03, 0.03, 0.02))
    box.apply_translation(tip + np.array([0.0, 0.0, 0.009 + 0.01]))  # its bottom face on the tip sphere
    for step in (0.02, 0.01):
        assert move_tip(paper_hand, q, "finger3", tip - [0.0, 0.0, step]) is None
    backed = back_off_fingers(paper_hand, q, box, standoff=0.02)
    turned = backed - q
    assert np.count_nonzero(turned) == 1 and np.flatnonzero(turned)[0] in dofs
    assert 0 < np.abs(turned).max() <= 0.4 + 1e-12
    assert box.nearest.on_surface(paper_hand.fingertip_positions(backed)[2:])[1][0] - 0.009 >= 0.4 * 0.02


@pytest.mark.parametrize("name", ["box", "duck"])
def test_every_planned_contact_is_measured_within_its_predicted_error(paper_hand, name):
    """Each returned grasp's contacts come from a valid measurement whose point lies on the true
    surface and whose normal is the mesh's, within 3 sigma of the measurement's own covariance.

    The mesh's normal at the sensor's scale is the area-weighted mean of the faces within the
    fitting window (3 mm): on a tessellated smooth shape (the duck) the normal of the one facet
    under the contact differs from it by up to the largest angle between the window's facets,
    which is also allowed for against that facet's normal."""
    import graspopt

    mesh = graspopt.load_object(name)
    result = graspopt.plan(paper_hand, mesh, use_vision=True, n_candidates=1500, max_grasps=2)
    assert len(result) >= 1, result.reason
    for grasp in result:
        placed = mesh.copy().apply_transform(grasp.object_pose)
        pairs = zip(grasp.measurements, grasp.contacts.points, grasp.true_normals, strict=True)
        for m, point, truth in pairs:
            assert m.valid and np.array_equal(m.point, point)
            closest, distance, _ = placed.nearest.on_surface(m.point[None])
            # An error dr along the beam puts the point |dr| cos(incidence) <= |dr| off the surface.
            assert distance[0] <= 3 * m.range_std, (distance[0], m.range_std)
            near = np.linalg.norm(placed.triangles_center - closest[0], axis=1) <= 3e-3
            near[placed.nearest.on_surface(m.point[None])[2][0]] = True
            mean = -(placed.area_faces[near] @ placed.face_normals[near])
            mean /= np.linalg.norm(mean)
            assert np.radians(angle_deg(m.normal, mean)) <= 3 * m.angle_std, (m.normal, mean, m.angle_std)
            facets = placed.face_normals[near]
            spread = np.arccos(np.clip(facets @ facets.T, -1, 1)).max()
            assert np.radians(angle_deg(m.normal, truth)) <= 3 * m.angle_std + spread


# ------------------------------------------------------------------------- the plan's verdict


def test_an_object_the_hand_cannot_hold_is_not_called_a_sensing_failure(paper_hand):
    """A 50 kg box with vision on: no candidate holds with the mesh's own normals, so the verdict
    is the hand's (no_force_grasp), not the sensor's, and the sensor was never aimed."""
    import graspopt

    result = graspopt.plan(paper_hand, "box", mass=50.0, n_candidates=1000, max_evaluations=15)
    assert not result and result.reason_code == "no_force_grasp", result.reason
    assert result.stats["held_with_mesh_normals"] == 0
    assert "vision_failed" not in result.rejection_codes
    assert "torque limit" in result.reason


def test_a_sensor_that_cannot_measure_is_the_verdict_when_the_hand_could_hold(paper_hand):
    """The same box at 0.1 kg with a stripe noise no fit survives (50 px): candidates hold with the
    mesh's normals, every measurement fails, and the verdict names the sensor."""
    import graspopt

    result = graspopt.plan(paper_hand, "box", noise_px=50.0, n_candidates=1000, max_evaluations=10)
    assert not result and result.reason_code == "all_rejected", result.reason
    held = result.stats["held_with_mesh_normals"]
    assert held >= 1 and f"({held} held with the mesh's normals, before the sensor)" in result.reason
    assert result.stats["evaluated_rejections"]["vision_failed"] == held
    assert "vision at contact" in result.reason


# ------------------------------------------------------------------- posture after the grasp


_HELD: dict = {}


def held_after_mujoco(hand, name):
    """``(mesh, grasp, hold)``: the best of the grasps planned with the defaults (paper hand, vision
    on) that MuJoCo holds, and its hold (the last one tried when none holds); computed once per
    object for the module."""
    if name not in _HELD:
        import graspopt
        from graspopt.sim import simulate_hold

        mesh = graspopt.load_object(name)
        for grasp in graspopt.plan(hand, mesh):
            hold = simulate_hold(hand, mesh, grasp, mass=0.1)
            if hold.held:
                break
        _HELD[name] = (mesh, grasp, hold)
    return _HELD[name]


@pytest.mark.parametrize(
    "name",
    # The box is the default run's (about 10 s on an idle machine); the others take 15-50 s each.
    ["box", pytest.param("random/001", marks=pytest.mark.slow), pytest.param("duck", marks=pytest.mark.slow)],
)
def test_measure_posture_after_a_mujoco_hold(paper_hand, name):
    """Fig. 7 after a simulated hold: exact sensing recovers the settled pose to 0.1 mm and 0.1 deg, and
    the default error model stays within 1 mm and 1 deg over seeded scans (each scan draws its own
    calibration and encoder errors)."""
    import graspopt

    mesh, grasp, hold = held_after_mujoco(paper_hand, name)
    assert hold.held, hold.reason
    settled = hold.settled_pose
    exact = graspopt.measure_posture(paper_hand, mesh, grasp, settled, errors=SensorErrors.exact())
    assert exact.n_valid >= 30
    if name == "box":
        # The laser's beam passes through its bending joint, below the box's top face, and the
        # palm-side face faces away from both sensors: no face fixes the height. The stripes' ends
        # on the top and bottom edges do: the box lifted 1.5 mm in the grasp is found there, while
        # the faces alone leave it at the plan's height.
        assert exact.estimate.n_edges >= 20 and "stripe ends on its edges" in exact.summary()
        lifted = settled.copy()
        lifted[2, 3] += 1.5e-3
        found, faces_only = (
            graspopt.measure_posture(paper_hand, mesh, grasp, lifted, errors=SensorErrors.exact(), edges=e)
            for e in (True, False)
        )
        assert found.estimate.rank == 6 and found.error[0] < 1e-4
        free = faces_only.estimate.free_directions
        assert faces_only.estimate.rank == 5 and faces_only.estimate.n_edges == 0
        np.testing.assert_allclose(np.abs(free), [[0, 0, 0, 0, 0, 1]], atol=1e-3)
        assert "translation along z unobserved" in faces_only.summary()
        assert abs(faces_only.pose[2, 3] - grasp.object_pose[2, 3]) < 1e-5 < 1e-3 < faces_only.error[0]
    assert exact.estimate.rank == 6
    offset = exact.pose[:3, 3] - settled[:3, 3]
    assert np.linalg.norm(offset) < 1e-4 and np.degrees(exact.error[1]) < 0.1
    noisy = [graspopt.measure_posture(paper_hand, mesh, grasp, settled, rng=seed) for seed in range(5)]
    assert all(m.estimate.rank == 6 for m in noisy)
    shifts = np.array([m.pose[:3, 3] - settled[:3, 3] for m in noisy])
    rotation = np.degrees([m.error[1] for m in noisy])
    assert np.linalg.norm(shifts, axis=1).max() < 1e-3 and rotation.max() < 1.0, (shifts, rotation)
    noisy = noisy[0]
    # The grasp re-solved where the fingertips touch the object at its measured pose.
    gaps = np.linalg.norm(paper_hand.fingertip_positions(grasp.q) - noisy.contacts.points, axis=1)
    assert np.all(np.abs(gaps - 0.009) < 2e-3)
    assert noisy.holds, noisy.summary()
    assert np.all(np.abs(noisy.solution.torques) <= paper_hand.torque_limits * (1 + 1e-6))


# ----------------------------------------------------------------------------- the study


@pytest.mark.slow
@pytest.mark.parametrize("method", ["incircle", "socp"])
def test_vision_costs_at_most_one_random_object(paper_hand, method):
    """Random objects 000-019 (paper hand, 0.1 kg, seed 0): with vision at most one object fewer
    grasped than without, and every returned grasp's contacts measured (valid measurements, in
    the plan's contacts)."""
    import graspopt

    plain = vision = 0
    for i in range(20):
        mesh = graspopt.load_object(f"random/{i:03d}")
        plain += bool(graspopt.plan(paper_hand, mesh, method=method, use_vision=False))
        result = graspopt.plan(paper_hand, mesh, method=method, use_vision=True)
        vision += bool(result)
        for grasp in result:
            assert all(m.valid for m in grasp.measurements)
            np.testing.assert_array_equal(grasp.contacts.points, [m.point for m in grasp.measurements])
    assert vision >= plain - 1, (plain, vision)


def test_closest_points_agree_with_every_triangle():
    """The bounded search against the closest point of every triangle (trimesh's per-pair routine),
    on a random object, the box and a mesh with a triangle of no area; points near, on and far."""
    from graspopt.proximity import closest_points

    rng = np.random.default_rng(0)
    flat = trimesh.Trimesh(
        [[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0.02, 0.02, 0.0]], [[0, 1, 2], [1, 1, 3]], process=False
    )
    for mesh in (load_object("random/003"), load_object("box"), flat):
        points = np.vstack(
            [
                mesh.sample(40) + rng.normal(scale=0.005, size=(40, 3)),
                mesh.vertices[:5],
                rng.normal(scale=0.1, size=(5, 3)),
            ]
        )
        closest, distance, face = closest_points(mesh, points)
        for p, c, d, f in zip(points, closest, distance, face, strict=True):
            every = trimesh.triangles.closest_point(mesh.triangles, np.repeat(p[None], len(mesh.faces), 0))
            assert d == pytest.approx(np.linalg.norm(every - p, axis=1).min(), abs=1e-12)
            assert np.linalg.norm(c - p) == pytest.approx(d, abs=1e-15)
            np.testing.assert_allclose(every[f], c, atol=1e-12)  # on the face it names


def test_sensor_chain_is_the_hands_kinematics(paper_hand):
    """The sensing fingers' product of exponentials against Pinocchio at random joint values, and its
    pointing derivative against central differences; a frame moved by other joints has none."""
    from graspopt.vision.chain import sensor_chain

    rng = np.random.default_rng(1)
    target = np.array([0.01, -0.02, 0.09])
    for finger in ("laser", "eye"):
        frame, dofs = paper_hand.sensors[finger].tip_frame, paper_hand.finger_dofs(finger)
        chain = sensor_chain(paper_hand, frame, dofs)
        thetas = rng.uniform(paper_hand.lower[dofs], paper_hand.upper[dofs], size=(5, len(dofs)))
        R, o, _, _ = chain.poses(thetas)
        e, de, along = chain.axis_residuals(thetas, target)
        for k, theta in enumerate(thetas):
            q = paper_hand.neutral()
            q[dofs] = theta
            T = paper_hand.frame_pose(q, frame)
            np.testing.assert_allclose(R[k], T[:3, :3], atol=1e-12)
            np.testing.assert_allclose(o[k], T[:3, 3], atol=1e-12)
            d = target - T[:3, 3]
            np.testing.assert_allclose(e[k], d - T[:3, 2] * (T[:3, 2] @ d), atol=1e-12)
            assert along[k] == pytest.approx(T[:3, 2] @ d, abs=1e-12)
            for j in range(len(dofs)):
                h = np.zeros(len(dofs))
                h[j] = 1e-6
                plus, minus = chain.axis_residuals(np.array([theta + h, theta - h]), target)[0]
                np.testing.assert_allclose(de[k, :, j], (plus - minus) / 2e-6, atol=1e-8)
    assert sensor_chain(paper_hand, "laser", paper_hand.finger_dofs("eye")) is None


def test_placed_copy_shares_its_originals_scene_and_creases():
    """A rigid copy's ray hits and crease distances, asked of its original's structures, against a
    plain copy's own; changed after it was made, it is a mesh of its own again."""
    from graspopt.vision import placed_copy
    from graspopt.vision.aiming import crease_distance
    from graspopt.vision.rays import ray_caster, rigid_original
    from graspopt.workspace import rotation

    mesh = load_object("random/003")
    pose = np.eye(4)
    pose[:3, :3] = rotation("x", 0.7) @ rotation("z", 1.1)
    pose[:3, 3] = [0.01, -0.02, 0.1]
    placed, plain = placed_copy(mesh, pose), mesh.copy().apply_transform(pose)
    assert rigid_original(placed)[0] is mesh
    rng = np.random.default_rng(0)
    origins = placed.centroid + rng.normal(scale=0.1, size=(200, 3))
    directions = placed.centroid - origins + rng.normal(scale=0.01, size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    shared = ray_caster(placed).first_hits(origins, directions, faces=True)
    own = RayCaster(plain).first_hits(origins, directions, faces=True)
    np.testing.assert_array_equal(shared[2], own[2])
    assert (shared[2] >= 0).sum() > 100
    np.testing.assert_allclose(shared[1], own[1], atol=1e-12)
    # Its face normals, computed from its vertices without trimesh's caches: trimesh's own, bit for bit.
    np.testing.assert_array_equal(ray_caster(placed).face_normals, placed.face_normals)
    points = placed.sample(100)
    np.testing.assert_allclose(crease_distance(placed, points), crease_distance(plain, points), atol=1e-12)
    placed.vertices[0] += 1e-3
    assert rigid_original(placed) is None
    other = placed_copy(mesh, pose)
    mesh.vertices[0] += 1e-3
    assert rigid_original(other) is None


# ------------------------------------------------------------------- stripe ends on creases


def _vertical_face_samples(held, n=2000):
    """Points (n', 3) and inward normals on a held box's vertical faces only (nothing fixes its height)."""
    points, faces = trimesh.sample.sample_surface(held, n, seed=0)
    side = np.abs(held.face_normals[faces, 2]) < 0.1
    return points[side], -held.face_normals[faces[side]]


def test_edge_points_fix_the_height_that_the_side_faces_leave_free():
    """A known answer: the box moved up 4 mm (and 0.4 mm, -0.3 mm, 2 deg about z). Its side faces fix
    all but the height, which ICP keeps at the start; points on its top edges recover it exactly."""
    from graspopt.vision.edges import crease_segments

    box = load_object("box")
    true_pose = trimesh.transformations.rotation_matrix(np.radians(2.0), [0, 0, 1])
    true_pose[:3, 3] = [0.4e-3, -0.3e-3, 4e-3]
    held = box.copy().apply_transform(true_pose)
    points, normals = _vertical_face_samples(held)
    sides = estimate_pose(box, points, normals)
    assert sides.rank == 5 and sides.n_edges == 0
    np.testing.assert_allclose(np.abs(sides.free_directions), [[0, 0, 0, 0, 0, 1]], atol=1e-6)
    assert abs(sides.pose[2, 3]) < 1e-8  # the height stays at the start's
    np.testing.assert_allclose(sides.pose[:2, 3], true_pose[:2, 3], atol=1e-9)

    segments = crease_segments(held)
    top = segments[np.all(segments[:, :, 2] > held.bounds[1, 2] - 1e-9, axis=1)]
    assert len(top) == 4  # the top face's four edges (its diagonal is no crease)
    s = np.random.default_rng(1).uniform(size=(3, len(top)))
    edges = (top[:, 0] + s[..., None] * (top[:, 1] - top[:, 0])).reshape(-1, 3)
    both = estimate_pose(box, points, normals, edges=edges)
    assert both.rank == 6 and both.n_edges == len(edges) and both.converged
    t_err, r_err = pose_error(both.pose, true_pose)
    assert t_err < 1e-9 and r_err < 1e-9
    # Bad edge points are the caller's error, and a mesh without creases has nothing to match them to.
    with pytest.raises(GraspError, match="edges"):
        estimate_pose(box, points, normals, edges=np.zeros((2, 2)))
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    with pytest.raises(GraspError, match="no crease"):
        estimate_pose(sphere, sphere.vertices[:10], edges=sphere.vertices[:2])


def test_stripe_ends_lie_on_the_creases_where_the_stripes_leave_the_face():
    """A rig facing a box's side: the vertical stripe ends at the top and bottom edges, the horizontal
    one at the side edges; exact sensing puts each end within a sample's spacing (about 0.1 mm here)
    of its crease, the default error model within 0.3 mm RMS (the calibration error dominates, as in
    the range of a cross measurement from this rig: 0.09 mm). A fan too short to reach the edges, and a
    sphere's smooth silhouette, give no end."""
    from graspopt.vision import stripe_ends
    from graspopt.vision.edges import crease_segments, nearest_on_segments

    box = load_object("box")
    laser, cam = rig_poses([0.03, 0.005, 0.004], [-1.0, 0.0, 0.0], 0.06, 0.05)
    exact = stripe_ends(box, laser, cam)
    assert len(exact) == 4
    closest, distance, _ = nearest_on_segments(exact, crease_segments(box))
    assert distance.max() < 1.2e-4
    # One end on each of the face's four edges: z = -0.02, 0.02 and y = -0.025, 0.025.
    np.testing.assert_allclose(sorted(closest[:, 2])[::3], [-0.02, 0.02], atol=1e-9)
    np.testing.assert_allclose(sorted(closest[:, 1])[::3], [-0.025, 0.025], atol=1e-9)
    noisy = np.vstack([stripe_ends(box, laser, cam, rng=seed, errors=SensorErrors()) for seed in range(10)])
    assert len(noisy) == 40
    distance = nearest_on_segments(noisy, crease_segments(box))[1]
    assert np.sqrt(np.mean(distance**2)) < 3e-4
    assert len(stripe_ends(box, laser, cam, fan_deg=5.0)) == 0
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.03)
    laser, cam = rig_poses([0.03, 0.0, 0.0], [-1.0, 0.0, 0.0], 0.06, 0.05)
    assert len(stripe_ends(sphere, laser, cam)) == 0
    with pytest.raises(GraspError, match="fan_deg"):
        stripe_ends(box, laser, cam, fan_deg=70.0)
    with pytest.raises(GraspError, match="errors"):
        stripe_ends(box, laser, cam, errors=0.2)


# --- Pointing a sensing finger: the closed form against the hand's kinematics and the iterative search ---


def _pointing_targets(hand, frame, dofs, rng, n):
    """Targets on the beam of random postures (the bend also up to 0.03 rad past its limits), behind
    the frame, anywhere in a box, and within 1 mm of the ring's axis (where the ring angle is
    nearly free). On the paper hand every target off the ring axis is in front of some posture
    (20,000 in a 0.6 m box were), so there is no class of unreachable targets to draw from."""
    from graspopt.vision.chain import sensor_chain

    chain = sensor_chain(hand, frame, dofs)
    lo, hi = hand.lower[dofs], hand.upper[dofs]
    targets = []
    for kind in ("front", "limit", "behind", "box", "ring axis"):
        for _ in range(n):
            theta = rng.uniform(lo, hi)
            if kind == "limit":
                theta[1] = rng.choice([lo[1], hi[1]]) + rng.uniform(-0.03, 0.03)
            q = hand.neutral()
            q[dofs] = theta
            T = hand.frame_pose(q, frame)
            reach = rng.uniform(0.01, 0.12)
            target = {
                "front": T[:3, 3] + reach * T[:3, 2],
                "limit": T[:3, 3] + reach * T[:3, 2],
                "behind": T[:3, 3] - reach * T[:3, 2],
                "box": rng.uniform(-0.25, 0.25, 3),
                "ring axis": chain.points[0]
                + rng.uniform(-0.2, 0.2) * chain.axes[0]
                + np.cross(chain.axes[0], rng.normal(size=3)) * 1e-3 / np.sqrt(3),
            }[kind]
            targets.append((kind, target))
    return chain, targets


def _iterative_pointing(monkeypatch):
    """point_finger's iterative search (the path of a sensing finger that is not a pan-tilt)."""
    from graspopt.vision.chain import SensorChain

    monkeypatch.setattr(SensorChain, "pan_tilt", property(lambda self: False))


def test_the_chains_cross_product_is_numpys_bit_for_bit():
    """The closed form's cross products (without np.cross's overhead) are np.cross's values exactly,
    broadcast the same way, over magnitudes from 1e-8 to 1e8."""
    from graspopt.vision.chain import _cross_rows

    rng = np.random.default_rng(1)
    for shape_a, shape_b in (((3,), (5, 3)), ((3,), (4, 2, 3)), ((7, 3), (7, 3)), ((1, 2, 3), (6, 2, 3))):
        a = rng.normal(size=shape_a) * 10.0 ** rng.integers(-8, 8, size=shape_a)
        b = rng.normal(size=shape_b) * 10.0 ** rng.integers(-8, 8, size=shape_b)
        np.testing.assert_array_equal(_cross_rows(a, b), np.cross(a, b))


@pytest.mark.parametrize("finger", ["laser", "eye"])
def test_pointing_roots_put_the_axis_through_the_target(paper_hand, finger, monkeypatch):
    """The closed-form roots on 250 targets (both branches, near the bend's limits, behind the frame,
    anywhere, near the ring axis): Pinocchio's frame pose at each puts the axis line through the
    target (1e-12 m); point_finger returns exactly those within the limits with the target in front,
    nearest the start first; the iterative search from five starts finds none that is not one of them
    (to the angles its miss tolerance allows)."""
    from graspopt.vision import point_finger

    tol = 1e-7
    rng = np.random.default_rng(7)
    frame, dofs = paper_hand.sensors[finger].tip_frame, paper_hand.finger_dofs(finger)
    lo, hi = paper_hand.lower[dofs], paper_hand.upper[dofs]
    chain, targets = _pointing_targets(paper_hand, frame, dofs, rng, 50)
    assert chain.pan_tilt
    starts = [rng.uniform(lo, hi) for _ in targets]
    closed, iterative = [], []
    for kind, target in targets:
        roots = []
        for root in chain.pointing_roots(target)[0]:
            assert np.isfinite(root).all(), kind  # off the ring's axis line, the ring has two roots
            # The ring is a full turn; the bend's range is shorter than a turn: one value is inside.
            turns = np.round((root[1] - (lo[1] + hi[1]) / 2) / (2 * np.pi))
            root = np.array([root[0], root[1] - 2 * np.pi * turns])
            q = paper_hand.neutral()
            q[dofs] = root
            T = paper_hand.frame_pose(q, frame)
            d = target - T[:3, 3]
            assert np.linalg.norm(d - T[:3, 2] * (T[:3, 2] @ d)) < 1e-12  # on the beam's line
            if lo[1] <= root[1] <= hi[1] and T[:3, 2] @ d > 0:
                # A miss of tol moves the joints by up to tol / (the derivative's least singular value).
                de = chain.axis_residuals(root[None], target)[1][0]
                roots.append((root, 2 * tol / np.linalg.svd(de, compute_uv=False)[-1]))
        assert roots, kind  # every target is in front of some posture (see _pointing_targets)
        closed.append(roots)
    for (kind, target), roots, start in zip(targets, closed, starts, strict=True):
        q0 = paper_hand.neutral()
        q0[dofs] = start
        solutions, miss = point_finger(paper_hand, q0, finger, target, tol=tol)
        assert miss < 1e-12 and len(solutions) == len(roots), kind
        found = np.array([s[dofs] for s in solutions])
        for root, _ in roots:
            assert np.abs(np.angle(np.exp(1j * (found - root)))).max(axis=1).min() < 1e-9
        turned = np.abs(np.angle(np.exp(1j * (found - start)))).sum(axis=1)
        assert np.all(np.diff(turned) >= 0)  # nearest the start first
    _iterative_pointing(monkeypatch)
    for (kind, target), roots, start in zip(targets, closed, starts, strict=True):
        q0 = paper_hand.neutral()
        q0[dofs] = start
        solutions, miss = point_finger(paper_hand, q0, finger, target, tol=tol)
        assert solutions and miss <= tol, kind  # at least one branch, always
        for solution in solutions:
            assert np.all((lo <= solution[dofs]) & (solution[dofs] <= hi))
            gaps = [np.abs(np.angle(np.exp(1j * (solution[dofs] - r)))).max() / slack for r, slack in roots]
            assert min(gaps) < 1.0
        iterative.append(len(solutions) == len(roots) or kind == "ring axis")
    # Elsewhere than near the ring axis the iterative search's five starts miss a branch for about
    # 1 target in 30: the closed form finds both.
    assert np.mean(iterative) >= 0.9


def test_pointing_with_the_hands_kinematics_agrees(paper_hand, monkeypatch):
    """point_finger's iterative search on the product of exponentials and on the hand's own
    kinematics (Pinocchio, the path for a hand whose chain check fails): the same solutions, in the
    same order, and misses."""
    from graspopt.vision import aiming

    rng = np.random.default_rng(3)
    frame, dofs = paper_hand.sensors["laser"].tip_frame, paper_hand.finger_dofs("laser")
    _, targets = _pointing_targets(paper_hand, frame, dofs, rng, 2)
    _iterative_pointing(monkeypatch)
    runs = []
    for use_chain in (True, False):
        if not use_chain:
            monkeypatch.setattr(aiming, "sensor_chain", lambda *args: None)
        runs.append([aiming.point_finger(paper_hand, paper_hand.neutral(), "laser", t) for _, t in targets])
    for (fast, fast_miss), (slow, slow_miss) in zip(*runs, strict=True):
        assert len(fast) == len(slow)
        for a, b in zip(fast, slow, strict=True):
            np.testing.assert_allclose(a, b, atol=1e-9)
        assert fast_miss == pytest.approx(slow_miss, abs=1e-12)


# ------------------------------------------------------------- the measurement's cost (measure)


def _pose_jacobians_by_twisting_every_pose(caster, rays, which, T_L, T_C, fits, weights, selections):
    """The pose Jacobians as first written: all 13 poses twisted (zero twists too), einsum throughout."""
    from graspopt.vision.camera import twisted_pose

    steps = np.array([1e-6] * 3 + [1e-5] * 3)
    twists = np.zeros((13, 2, 6))
    for j in range(6):
        twists[1 + j, 0, j] = twists[7 + j, 1, j] = steps[j]
    T_Ls = np.array([twisted_pose(T_L, t[0]) for t in twists])
    T_Cs = np.array([twisted_pose(T_C, t[1]) for t in twists])
    o, R_L, c, R_C = T_Ls[:, :3, 3], T_Ls[:, :3, :3], T_Cs[:, :3, 3], T_Cs[:, :3, :3]
    d = np.einsum("bij,kj->bki", R_C, rays)
    n_plane = np.where((which == 0)[None, :, None], R_L[:, None, :, 1], R_L[:, None, :, 0])
    scale = np.einsum("bki,bi->bk", n_plane, o - c) / np.einsum("bki,bki->bk", d, n_plane)
    local = np.einsum("bki,bij->bkj", c[:, None] + scale[..., None] * d - o[:, None], R_L)
    ranges, slopes = np.empty((13, 2)), np.empty((13, 2))
    for k in (0, 1):
        c0, phi = fits[k].frame
        cp, sp = np.cos(phi), np.sin(phi)
        u, w = local[:, selections[k], k], local[:, selections[k], 2] - c0
        xi, eta = cp * u + sp * w, cp * w - sp * u
        A = np.stack([np.ones_like(xi), xi, xi * xi], axis=2)
        rhs = np.einsum("bmi,bm->bi", A, eta)[..., None]
        e = np.linalg.solve(np.einsum("bmi,bmj->bij", A, A), rhs)[..., 0]
        xi0 = np.zeros(13)
        for _ in range(4):
            xi0 = (e[:, 0] + e[:, 1] * xi0 + e[:, 2] * xi0**2) * sp / cp
        ranges[:, k] = c0 + sp * xi0 + cp * (e[:, 0] + e[:, 1] * xi0 + e[:, 2] * xi0**2)
        slopes[:, k] = np.tan(phi + np.arctan(e[:, 1] + 2.0 * e[:, 2] * xi0))
    m = np.column_stack([-slopes, np.ones(13)])
    normals = np.einsum("bij,bj->bi", R_L, m / np.linalg.norm(m, axis=1, keepdims=True))
    true_range = caster.first_hits(o, R_L[:, :, 2])[1]
    error = np.column_stack([ranges @ weights - true_range, normals, ranges[:, 0] - ranges[:, 1]])
    J = ((error[1:] - error[0]) / np.tile(steps, 2)[:, None]).T
    J[:, ~np.isfinite(J).all(axis=0)] = 0.0
    return J[:, :6], J[:, 6:]


def test_pose_jacobians_agree_with_twisting_every_pose(paper_hand, monkeypatch):
    """The 12 twisted poses of the pose Jacobians, with the beam cast once per laser pose, against
    every pose twisted and cast (their first version): the same finite differences but for
    round-off, amplified by the steps' 1e-5 (relative 1e-9 of the largest entry), on a rig and at
    an aiming of the hand (its encoder and calibration terms)."""
    from graspopt.vision import cross

    calls = []
    fast = cross._pose_jacobians

    def both(*args):
        calls.append((fast(*args), _pose_jacobians_by_twisting_every_pose(*args)))
        return calls[-1][0]

    monkeypatch.setattr(cross, "_pose_jacobians", both)
    box = load_object("box")
    laser, cam = rig_poses(np.array([0.03, 0.004, -0.006]), np.array([-1.0, 0.3, 0.2]), 0.05, 0.03)
    assert measure_cross(box, laser, cam, errors=SensorErrors(), rng=0).valid
    held, centre = held_box(paper_hand)
    direction = np.array([-0.95, -0.25, -0.2]) / np.linalg.norm([-0.95, -0.25, -0.2])
    start = centre + np.array([0.2, 0.05, 0.05])
    target = RayCaster(held).first_hits(start[None], direction[None])[0][0]
    q, ok, why = aim_sensors(paper_hand, target, held, finger1_aside(paper_hand))
    assert ok, why
    assert measure_with_hand(paper_hand, q, held, rng=1).valid
    assert len(calls) == 2
    for fast_pair, reference_pair in calls:
        for J, reference in zip(fast_pair, reference_pair, strict=True):
            assert np.abs(reference).max() > 0.01
            np.testing.assert_allclose(J, reference, rtol=0, atol=1e-9 * np.abs(reference).max())


@pytest.mark.parametrize("name", ["paper", "allegro"])
def test_hand_occluders_are_closed_as_their_unchecked_ray_scene_assumes(name):
    """The occluders' ray scene is built without :func:`check_mesh` (ray_caster's ``closed``): at
    random configurations within the limits they are watertight, finite, and not empty."""
    from graspopt import load_hand
    from graspopt.vision import hand_occluders
    from graspopt.vision.rays import ray_caster

    hand = load_hand(name)
    rng = np.random.default_rng(2)
    for _ in range(3):
        q = rng.uniform(np.maximum(hand.lower, -np.pi), np.minimum(hand.upper, np.pi))
        occluders = hand_occluders(hand, q)
        assert occluders.is_watertight and len(occluders.faces) > 100
        assert np.isfinite(occluders.vertices).all()
        assert ray_caster(occluders) is ray_caster(occluders)


def test_occluders_ray_scene_from_arrays_is_the_one_trimesh_would_build(paper_hand):
    """The occluders' caster, built from their arrays alone (ray_caster's ``closed``), has the face
    normals, scene scaling and hits, bit for bit, of one built through trimesh's caches."""
    from graspopt.vision import hand_occluders
    from graspopt.vision.rays import ray_caster

    occluders = hand_occluders(paper_hand, finger1_aside(paper_hand))
    fast = ray_caster(occluders)
    reference = RayCaster(trimesh.Trimesh(occluders.vertices.copy(), occluders.faces.copy(), process=False))
    np.testing.assert_array_equal(fast.face_normals, reference.face_normals)
    np.testing.assert_array_equal(fast.face_corners, reference.face_corners)
    rng = np.random.default_rng(3)
    origins = occluders.centroid + rng.normal(scale=0.1, size=(300, 3))
    directions = occluders.centroid - origins + rng.normal(scale=0.02, size=(300, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    tri, distance = fast.first_distances(origins, directions)
    assert (tri >= 0).sum() > 100
    for got, expected in zip((tri, distance), reference.first_distances(origins, directions), strict=True):
        np.testing.assert_array_equal(got, expected)
    scenes = fast._first.__self__, reference._first.__self__  # the embree scenes' float32 framing
    assert scenes[0].scale == scenes[1].scale
    np.testing.assert_array_equal(scenes[0].origin, scenes[1].origin)


def test_occluders_caster_skips_only_rays_clear_of_the_links(paper_hand):
    """The occluders' caster builds its scene at the first ray that comes near the links' capsules
    (up to ``within``, a nearer hit known): every ray the capsule test calls clear hits the plain
    caster's scene (on the same mesh) only beyond ``within``, if at all; until the scene is built,
    such rays are misses; the hits are the plain caster's, bit for bit, and so are the first hits
    among it and an object, the object's hits being the ``within`` of the hand's."""
    from graspopt.vision import hand_occluders
    from graspopt.vision.rays import first_distances_among, ray_caster

    def casters(twist):
        occluders = hand_occluders(paper_hand, finger1_aside(paper_hand, twist))
        return occluders, ray_caster(occluders), RayCaster(occluders, _from_arrays=True)

    occluders, culled, plain = casters(-0.5)
    rng = np.random.default_rng(4)
    # Rays at the links' vertices (through a link or grazing past it) and at random points near them,
    # with a nearer hit known on half of them (half to one and a half times their hit's distance)
    # and a random one on the others.
    aims = np.concatenate(
        [
            occluders.vertices[rng.choice(len(occluders.vertices), 300)],
            occluders.centroid + rng.normal(scale=0.04, size=(300, 3)),
        ]
    )
    origins = aims + rng.normal(scale=0.1, size=aims.shape)
    directions = aims - origins + rng.normal(scale=1e-3, size=aims.shape)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    want_tri, want = plain.first_distances(origins, directions)
    hit = want_tri >= 0
    assert 200 < hit.sum() < 500
    within = np.where(rng.random(len(aims)) < 0.5, want * rng.uniform(0.5, 1.5, len(aims)), np.inf)
    within[np.isinf(within)] = rng.uniform(0.0, 0.3, np.isinf(within).sum())
    near = culled._capsules.near(origins, directions, within)
    assert culled._capsules.near(origins, directions)[hit].all()
    assert (hit & ~near).sum() > 50 and (want[~near] >= within[~near]).all()
    rays = zip(origins[:, None], directions[:, None], within, strict=True)
    np.testing.assert_array_equal([culled._capsules.any_near(*ray) for ray in rays], near)  # in Python floats
    # Clear rays (up and away from the hand; at the links but stopped short of them): no scene.
    up = rng.normal(size=(50, 3)) * [0.1, 0.1, 0.0] + [0.0, 0.0, 1.0]
    up /= np.linalg.norm(up, axis=1, keepdims=True)
    short = hit & ~near
    for rays in (
        (np.tile(occluders.centroid + np.array([0.0, 0.0, 0.5]), (50, 1)), up, None),
        (origins[short], directions[short], within[short]),
    ):
        tri, distance = culled.first_distances(*rays[:2], within=rays[2])
        assert (tri == -1).all() and np.isinf(distance).all() and culled._first is None
    for got, expected in zip(culled.first_distances(origins, directions), (want_tri, want), strict=True):
        np.testing.assert_array_equal(got, expected)
    assert culled._first is not None
    # An object across some of the rays, before the hand on some: the rays it stops short of the
    # links first (no scene yet), then all of them.
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.03)
    ball.apply_translation(occluders.centroid + np.array([0.0, 0.0, 0.05]))
    _, culled, plain = casters(-0.6)
    first = ray_caster(ball).first_distances(origins, directions)[1]
    stopped = np.isfinite(first) & ~culled._capsules.near(origins, directions, first)
    assert stopped.sum() > 10
    for rays in ((origins[stopped], directions[stopped]), (origins, directions)):
        among = first_distances_among((ray_caster(ball), culled), *rays)
        reference = first_distances_among((ray_caster(ball), plain), *rays)
        for got, expected in zip(among, reference, strict=True):
            np.testing.assert_array_equal(got, expected)
    assert culled._first is not None and 0 < (among[1] == 0).sum() and 0 < (among[1] == 1).sum()


def test_aimings_reuse_what_the_grasping_fingers_do_not_change(paper_hand, monkeypatch):
    """measure_contact's second pass (the fingertips backed off by another distance) takes the laser's
    pointing solutions, the target's normal and the view scores from its first: the aimings it
    yields are those of a fresh search."""
    from graspopt.vision import aiming

    box, centre = held_box(paper_hand)
    q0 = finger1_aside(paper_hand, 0.4)  # twisted the other way, finger 1 backed off 4 cm blocks the beam
    direction = np.array([-0.95, -0.25, -0.2]) / np.linalg.norm([-0.95, -0.25, -0.2])
    start = centre + np.array([0.2, 0.05, 0.05])
    target = RayCaster(box).first_hits(start[None], direction[None])[0][0]
    options = dict(verify=False, max_checks=3)
    memo = {}
    # Here the fingertips backed off by 4 cm block the beam, by 2 cm they do not.
    first = list(aiming.aimings(paper_hand, target, box, q0, standoff=0.04, _memo=memo, **options))
    fresh = list(aiming.aimings(paper_hand, target, box, q0, standoff=0.02, **options))
    searches = []
    monkeypatch.setattr(aiming, "point_finger", lambda *a, **k: searches.append(a) or ([], np.inf))
    reused = list(aiming.aimings(paper_hand, target, box, q0, standoff=0.02, _memo=memo, **options))
    monkeypatch.setattr(aiming, "view_scores", lambda *a, **k: searches.append(a) or (None, "none"))
    again = list(aiming.aimings(paper_hand, target, box, q0, standoff=0.02, _memo=memo, **options))
    assert not searches and first[0][0] is None
    assert len(reused) == len(again) == len(fresh) > 1
    for (q_fresh, why_fresh), *others in zip(fresh, reused, again, strict=True):
        for q, why in others:
            assert why == why_fresh
            if q_fresh is not None:
                np.testing.assert_array_equal(q, q_fresh)


def test_twisted_pose_is_the_exponential_of_the_twist():
    """The one twist of a sensor pose (calibration and encoder errors, the pose Jacobians, the stripe
    ends) against scipy's rotation vector, and a quarter turn about z with a known answer."""
    import math

    from scipy.spatial.transform import Rotation

    from graspopt.vision.camera import twisted_pose

    rng = np.random.default_rng(3)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = Rotation.random(random_state=4).as_matrix(), [0.1, -0.2, 0.3]
    for twist in rng.normal(scale=[1e-3] * 3 + [0.5] * 3, size=(20, 6)):
        moved = twisted_pose(T, twist)
        np.testing.assert_allclose(
            moved[:3, :3], Rotation.from_rotvec(twist[3:]).as_matrix() @ T[:3, :3], atol=1e-14
        )
        np.testing.assert_allclose(moved[:3, 3], T[:3, 3] + twist[:3], atol=1e-15)
        # Rodrigues' formula written out with NumPy's scalars: the same bits.
        w = twist[3:]
        angle = math.sqrt(w @ w)
        k = w / angle
        K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
        R = np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * K @ K
        np.testing.assert_array_equal(moved[:3, :3], R @ T[:3, :3])
    quarter = twisted_pose(np.eye(4), [0, 0, 0, 0, 0, np.pi / 2])
    np.testing.assert_allclose(quarter[:3, :3] @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)
    np.testing.assert_array_equal(twisted_pose(T, np.zeros(6)), T)


# --------------------------------------------------------------------------- the laser screen (screen)


def _placed_surface(name, offset, count, seed):
    """``count`` surface points and inward normals of object ``name`` moved to ``offset``, where the
    paper hand's sensors look at it, and the moved mesh."""
    mesh = load_object(name).copy()
    mesh.apply_translation(np.asarray(offset) - mesh.centroid)
    points, faces = trimesh.sample.sample_surface(mesh, count, seed=seed)
    return mesh, points, -mesh.face_normals[faces]


def _brute_force_beams(points, normals, origins, axes, grazing_deg=75.0):
    """Every grid posture for every point: the first with the largest cosine between its beam and
    the point, among those lighting the point's side within grazing (direct, no matrix tricks)."""
    d = points[:, None] - origins[None]  # (n, m, 3)
    dist = np.linalg.norm(d, axis=2)
    cos = np.einsum("nmk,mk->nm", d, axes) / dist
    lit = np.einsum("nmk,nk->nm", d, normals) >= np.cos(np.radians(grazing_deg)) * dist
    cos = np.where(lit, cos, -np.inf)
    best = cos.argmax(axis=1)
    rows = np.arange(len(points))
    return best, cos[rows, best], dist[rows, best]


def test_nearest_beams_agrees_with_every_posture_directly(paper_hand):
    """The blocked matrix-product search picks the posture, cosine and distance of a direct search
    of all 432 postures, on 4,000 points of two objects around the hand; so does the search pruned to
    the beams that may pass within 15 degrees, wherever the nearest beam does."""
    from graspopt.vision.aiming import _grid_beams, _nearest_beams, grid_poses
    from graspopt.vision.cross import sensor_frames

    frame, _ = sensor_frames(paper_hand)
    dofs = np.asarray(paper_hand.finger_dofs("laser"))
    origins, axes, products = _grid_beams(paper_hand, frame, dofs, (36, 12))
    _, poses = grid_poses(paper_hand, frame, dofs, (36, 12))
    np.testing.assert_array_equal(origins, poses[:, :3, 3])
    np.testing.assert_array_equal(axes, poses[:, :3, 2])
    np.testing.assert_allclose(products[0], np.einsum("mk,mk->m", origins, origins), rtol=1e-15)
    np.testing.assert_allclose(products[1], np.einsum("mk,mk->m", origins, axes), rtol=0, atol=1e-16)
    for name, offset in (("random/003", (0.0, 0.0, 0.07)), ("random/011", (0.01, -0.02, 0.06))):
        _, points, normals = _placed_surface(name, offset, 2000, seed=5)
        best, cos, dist = _brute_force_beams(points, normals, origins, axes)
        lit = np.isfinite(cos)
        assert 500 < lit.sum() and (cos[lit] < np.cos(np.radians(15.0))).sum() > 100
        found = _nearest_beams(points, normals, origins, axes, 75.0)
        np.testing.assert_array_equal(found[0][lit], best[lit])
        np.testing.assert_allclose(found[1][lit], cos[lit], rtol=0, atol=1e-12)
        np.testing.assert_allclose(found[2][lit], dist[lit], rtol=0, atol=1e-12)
        assert np.isneginf(found[1][~lit]).all()
        # Ranking only the beams that may pass within 15 degrees (the screen's miss) gives the same
        # answer where the nearest does, and a miss beyond 15 degrees where it does not.
        within = cos >= np.cos(np.radians(15.0))
        pruned = _nearest_beams(points, normals, origins, axes, 75.0, 15.0)
        # The screen's call, with the beams' cached products, gives the same bits.
        for got, expected in zip(
            _nearest_beams(points, normals, origins, axes, 75.0, 15.0, products), pruned, strict=True
        ):
            np.testing.assert_array_equal(got, expected)
        np.testing.assert_array_equal(pruned[0][within], found[0][within])
        np.testing.assert_array_equal(pruned[1][within], found[1][within])
        np.testing.assert_array_equal(pruned[2][within], found[2][within])
        assert (pruned[1][~within] < np.cos(np.radians(15.0))).all()
        # A call of one block (the screen's usual size) takes the same bound without the grouping.
        few = slice(0, 100)
        single = _nearest_beams(points[few], normals[few], origins, axes, 75.0, 15.0)
        for got, expected in zip(single, pruned, strict=True):
            np.testing.assert_array_equal(got[few][within[few]], expected[few][within[few]])
        assert within[few].sum() > 20 and (single[1][few][~within[few]] < np.cos(np.radians(15.0))).all()


def test_laser_reachable_agrees_with_brute_force_screen(paper_hand):
    """The screen (creases first by a bounded search, then the beam search on the points clear of
    them, then the ray cast) gives, point by point, the verdict of the rule applied in full to every
    point: the nearest of all postures within 15 degrees and 15 mm, its ray reaching the point, no
    crease within 3.5 mm."""
    from graspopt.vision import laser_reachable
    from graspopt.vision.aiming import crease_distance, grid_poses
    from graspopt.vision.cross import sensor_frames
    from graspopt.vision.rays import ray_caster

    frame, _ = sensor_frames(paper_hand)
    _, poses = grid_poses(paper_hand, frame, np.asarray(paper_hand.finger_dofs("laser")), (36, 12))
    origins, axes = poses[:, :3, 3], poses[:, :3, 2]
    for name, offset in (("random/003", (0.0, 0.0, 0.07)), ("random/011", (0.01, -0.02, 0.06))):
        mesh, points, normals = _placed_surface(name, offset, 2000, seed=6)
        best, cos, dist = _brute_force_beams(points, normals, origins, axes)
        _, hit = ray_caster(mesh).first_hits(origins[best], (points - origins[best]) / dist[:, None])
        expected = (cos >= np.cos(np.radians(15.0))) & (dist >= 0.015) & (np.abs(hit - dist) <= 1e-3)
        expected &= crease_distance(mesh, points) >= 3.5e-3
        assert 100 < expected.sum() < len(points) - 100
        np.testing.assert_array_equal(laser_reachable(paper_hand, mesh, points, normals), expected)


def test_crease_distance_within_bounds_the_search():
    """Asked ``within`` a distance, the crease distance is the full search's below it and inf beyond;
    the full search is the distance to the box's edges to the creases' sampling (0.25 mm)."""
    import itertools

    from graspopt.vision.aiming import crease_distance

    mesh = trimesh.creation.box(extents=(0.04, 0.03, 0.02))
    points, _ = trimesh.sample.sample_surface(mesh, 500, seed=1)
    full = crease_distance(mesh, points)
    bounded = crease_distance(mesh, points, within=3e-3)
    near = full < 3e-3
    assert 50 < near.sum() < 450
    np.testing.assert_array_equal(bounded[near], full[near])
    assert np.isinf(bounded[~near]).all()
    # Against the box's 12 edges themselves: the samples every 0.5 mm put the answer within 0.25 mm.
    corners = np.array(list(itertools.product(*[(-e / 2, e / 2) for e in (0.04, 0.03, 0.02)])))
    edges = [(a, b) for a, b in itertools.combinations(corners, 2) if np.count_nonzero(a != b) == 1]
    exact = np.full(len(points), np.inf)
    for a, b in edges:
        t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        exact = np.minimum(exact, np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1))
    assert (full >= exact - 1e-12).all() and (full - exact).max() <= 0.25e-3 + 1e-12


def test_vision_surface_asks_reach_only_where_kept_and_keeps_what_the_full_tiers_give(paper_hand):
    """With vision, each finger's reach is asked only of the contacts whose tiers are kept: those
    keep exactly the tiers, nearest samples and alignments of reach_tiers on every contact, and
    every contact some finger faces in those full tiers is kept unless the laser cannot light it."""
    from collections import Counter

    from graspopt.planner import candidates as C
    from graspopt.planner.search import _planning_input
    from graspopt.vision import laser_reachable, placed_copy

    mesh, _, ws, _ = _planning_input(paper_hand, load_object("random/004"), 2000, {})
    poses = C.placements(mesh, ws, 8)[:4]
    placed = [placed_copy(mesh, pose) for pose in poses]
    surfaces, _ = C.placement_surfaces(
        mesh, poses, ws, paper_hand, 1500, np.random.default_rng(1), placed, Counter()
    )
    assert surfaces
    for k, surface in surfaces.items():
        full = C.reach_tiers(ws, paper_hand, surface.points, surface.normals)
        kept = (surface.tiers > C.UNREACHABLE).any(axis=0)
        assert kept.sum() >= C._MIN_POINTS_PER_FINGER
        np.testing.assert_array_equal(surface.tiers[:, kept], full.tiers[:, kept])
        np.testing.assert_array_equal(surface.nearest[:, kept], full.nearest[:, kept])
        np.testing.assert_array_equal(surface.alignment[:, kept], full.alignment[:, kept])
        np.testing.assert_array_equal(surface.rim[:, kept], full.rim[:, kept])
        faced = (full.tiers == C.FACING).any(axis=0)
        dropped = faced & ~kept
        points, normals = surface.points[dropped], surface.normals[dropped]
        lit = laser_reachable(paper_hand, placed[k], points, normals, min_range=C._LASER_MIN_RANGE)
        assert dropped.any() and not lit.any()


# ------------------------------------------------- the sensing fingers clear of the other fingers


def _coal_clashes(hand, q, sensor, other_sensors=True):
    """The clashes of sensing finger ``sensor`` at ``q`` from coal's distance between every pair of its
    geometries and another finger's (no broad phase, nothing kept), in the model's order."""
    import coal
    import pinocchio as pin

    from graspopt.collision import carried_geometries

    model = hand.collision_model
    data = model.createData()
    geoms = list(model.geometryObjects)
    owned = {n: carried_geometries(hand, geoms, s) for n, s in {**hand.fingers, **hand.sensors}.items()}
    pin.updateGeometryPlacements(hand.model, hand.model.createData(), model, data, q)
    others = set().union(
        *(g for n, g in owned.items() if n != sensor and (other_sensors or n in hand.fingers))
    )
    expected = []
    for i in sorted(owned[sensor]):
        for j in sorted(others):
            Mi, Mj = data.oMg[i], data.oMg[j]
            d = coal.distance(
                geoms[i].geometry,
                coal.Transform3s(Mi.rotation, Mi.translation),
                geoms[j].geometry,
                coal.Transform3s(Mj.rotation, Mj.translation),
                coal.DistanceRequest(),
                coal.DistanceResult(),
            )
            if d <= 0:
                expected.append(f"{geoms[i].name}/{geoms[j].name}")
    return expected


def test_sensing_clashes_agree_with_coal_distances(paper_hand):
    """graspopt.collision.sensing_clashes against coal's distance between every pair of a sensing
    finger's geometry and another finger's, at random configurations (an independent computation:
    no broad phase); and a known clash, the laser's mast inside finger 3 bent out over the ring."""
    from graspopt.collision import sensing_clashes

    hand = paper_hand
    rng = np.random.default_rng(0)
    clashing = 0
    for _ in range(60):
        q = rng.uniform(hand.lower, hand.upper)
        for sensor in hand.sensors:
            expected = _coal_clashes(hand, q, sensor)
            assert sensing_clashes(hand, q, sensor) == expected
            clashing += bool(expected)
    assert clashing >= 5  # the random configurations do meet clashes
    q = hand.neutral()
    laser, finger3 = hand.finger_dofs("laser"), hand.finger_dofs("finger3")
    q[laser[:2]] = 1.23, q[laser[1]]
    q[finger3[:2]] = 0.2, -0.52
    assert "laser_carriage_1/finger3_proximal_0" in sensing_clashes(hand, q, "laser", other_sensors=False)
    q[laser[0]] += np.pi / 2
    assert sensing_clashes(hand, q, "laser", other_sensors=False) == []
    with pytest.raises(GraspError, match="unknown sensing finger 'nose'"):
        sensing_clashes(hand, q, "nose")


def test_sensing_clashes_from_kept_finger_postures(paper_hand):
    """The fingers' geometries placed once per posture of their own joints and kept: one finger moved
    at a time, back and forth among a few postures (the others' kept placements reused), the clashes
    are coal's at each configuration, for both sensing fingers with and without the other."""
    from graspopt.collision import sensing_clashes

    hand = paper_hand
    rng = np.random.default_rng(3)
    fingers = [*hand.fingers, *hand.sensors]
    q = hand.neutral()
    postures = {
        f: [q[hand.finger_dofs(f)], *rng.uniform(hand.lower, hand.upper, (2, len(q)))[:, hand.finger_dofs(f)]]
        for f in fingers
    }
    # The laser's mast inside finger 3 (the known clash of the test above) among them.
    postures["laser"][1][:2] = 1.23, q[hand.finger_dofs("laser")[1]]
    postures["finger3"][1][:2] = 0.2, -0.52
    clashing = clear = 0
    for _ in range(60):
        finger = fingers[rng.integers(len(fingers))]
        q[hand.finger_dofs(finger)] = postures[finger][rng.integers(3)]
        for sensor in hand.sensors:
            for other_sensors in (True, False):
                expected = _coal_clashes(hand, q, sensor, other_sensors)
                assert sensing_clashes(hand, q, sensor, other_sensors) == expected
                clashing, clear = clashing + bool(expected), clear + (not expected)
    assert clashing >= 5 and clear >= 5


def test_ring_carriages_pass_the_grasping_fingers_bases(paper_hand):
    """The rings run around the palm: at every ring angle (grasping fingers upright) neither sensing
    finger's carriage or mast touches a grasping finger."""
    from graspopt.collision import sensing_clashes

    q = paper_hand.neutral()
    for sensor in paper_hand.sensors:
        ring = paper_hand.finger_dofs(sensor)[0]
        for angle in np.linspace(paper_hand.lower[ring], paper_hand.upper[ring], 181):
            q_ring = q.copy()
            q_ring[ring] = angle
            assert sensing_clashes(paper_hand, q_ring, sensor, other_sensors=False) == [], angle


def test_planned_grasps_and_their_aimings_keep_the_sensing_fingers_clear(paper_hand):
    """No grasp the planner returns, and no aiming the sensor measures from, has a sensing finger
    inside a grasping finger (the box and two random objects, vision on; the sensing fingers are not
    checked against each other, their rings share one radius)."""
    import graspopt
    from graspopt.collision import sensing_clashes
    from graspopt.vision import aiming

    aimed = []
    original = aiming.aimings

    def recording(*args, **kwargs):
        for q, why in original(*args, **kwargs):
            if q is not None:
                aimed.append(q)
            yield q, why

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(aiming, "aimings", recording)
        grasps = [g for name in ("box", "random/003", "random/006") for g in graspopt.plan(paper_hand, name)]
    assert len(grasps) >= 10 and len(aimed) >= 30
    for q in [g.q for g in grasps] + aimed:
        for sensor in paper_hand.sensors:
            assert sensing_clashes(paper_hand, q, sensor, other_sensors=False) == []
