"""Object library: primitives, pybullet_data meshes, truth normals, bad input."""

from __future__ import annotations

import os
import warnings

import numpy as np
import pytest
import trimesh

from graspopt import OBJECT_NAMES, GraspError, load_object
from graspopt.objects import true_normal

pytest.importorskip("pybullet_data")


@pytest.mark.parametrize("name", ["box", "cylinder", "sphere", "capsule", "cone"])
def test_primitives_are_hand_sized_closed_and_centred(name):
    mesh = load_object(name)
    assert mesh.is_watertight and mesh.is_volume
    assert 0.04 <= mesh.extents.max() <= 0.1
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-9)


def test_primitive_sizes_follow_kwargs():
    box = load_object("box", extents=(0.02, 0.03, 0.04))
    np.testing.assert_allclose(box.extents, [0.02, 0.03, 0.04])
    sphere = load_object("sphere", radius=0.025, subdivisions=3)
    np.testing.assert_allclose(np.linalg.norm(sphere.vertices, axis=1), 0.025)
    cyl = load_object("cylinder", radius=0.02, height=0.05)
    np.testing.assert_allclose(cyl.extents, [0.04, 0.04, 0.05], atol=1e-12)
    # Capsule: height between the hemisphere centres, total length height + 2 r.
    cap = load_object("capsule", radius=0.01, height=0.03)
    np.testing.assert_allclose(cap.extents[2], 0.05)


@pytest.mark.parametrize("name", ["duck", "bunny", "teddy", "random/000", "random/499"])
def test_real_meshes_load_at_urdf_scale(name):
    mesh = load_object(name)
    assert mesh.is_watertight
    # pybullet_data's objects are hand-sized at their URDF scale: 3-13 cm.
    assert 0.03 < mesh.extents.max() < 0.13
    np.testing.assert_allclose(mesh.center_mass, 0.0, atol=1e-9)


def test_random_object_scale_is_the_urdfs():
    import pybullet_data

    raw = trimesh.load(os.path.join(pybullet_data.getDataPath(), "random_urdfs/123/123.obj"), force="mesh")
    mesh = load_object("random/123")
    np.testing.assert_allclose(mesh.extents, 0.015 * raw.extents, rtol=1e-9)
    doubled = load_object("random/123", scale=0.03)
    np.testing.assert_allclose(doubled.extents, 2 * mesh.extents, rtol=1e-9)


def test_mug_is_not_watertight_and_warns():
    with pytest.warns(UserWarning, match="not watertight"):
        load_object("mug")


def test_mesh_file_path(tmp_path):
    path = tmp_path / "tet.stl"
    trimesh.creation.icosphere(subdivisions=1, radius=2.0).export(path)
    mesh = load_object(str(path), scale=0.01, center=False)
    np.testing.assert_allclose(np.linalg.norm(mesh.vertices, axis=1), 0.02)


def test_empty_mesh_file_is_an_error(tmp_path):
    path = tmp_path / "empty.obj"
    path.write_text("# no faces\n")
    with pytest.raises(GraspError, match=r"empty|no triangle"):
        load_object(str(path))


def test_bad_names_and_kwargs():
    with pytest.raises(GraspError, match="valid names") as info:
        load_object("dragon")
    for name in ("box", "duck", "random/NNN"):
        assert name in str(info.value)
    with pytest.raises(GraspError, match="random/000"):
        load_object("random/1000")
    with pytest.raises(GraspError, match="radius"):
        load_object("box", radius=0.1)
    with pytest.raises(GraspError, match="radius"):
        load_object("sphere", radius=-1.0)
    assert "random/NNN" in OBJECT_NAMES


def test_missing_pybullet_gives_install_hint(monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pybullet(name, *args, **kwargs):
        if name.startswith("pybullet"):
            raise ImportError("no pybullet")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pybullet)
    with pytest.raises(GraspError, match="pip install"):
        load_object("duck")
    assert load_object("box").is_watertight  # primitives need no pybullet


def test_true_normal_analytic_on_smooth_primitives():
    rng = np.random.default_rng(3)
    dirs = rng.normal(size=(50, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    sphere = load_object("sphere", radius=0.03)
    np.testing.assert_allclose(true_normal(sphere, 0.03 * dirs), -dirs, atol=1e-12)

    cyl = load_object("cylinder", radius=0.03, height=0.07)
    theta = rng.uniform(0, 2 * np.pi, 20)
    side = np.column_stack([0.03 * np.cos(theta), 0.03 * np.sin(theta), rng.uniform(-0.03, 0.03, 20)])
    np.testing.assert_allclose(true_normal(cyl, side), -side * [1, 1, 0] / 0.03, atol=1e-12)
    np.testing.assert_allclose(true_normal(cyl, [0.01, 0.0, 0.035]), [0, 0, -1])

    cap = load_object("capsule", radius=0.02, height=0.04)
    np.testing.assert_allclose(true_normal(cap, [0.0, 0.0, 0.04]), [0, 0, -1])
    np.testing.assert_allclose(true_normal(cap, [0.02, 0.0, 0.01]), [-1, 0, 0])


def test_true_normal_on_meshes_is_inward_face_normal_and_follows_pose():
    box = load_object("box", extents=(0.06, 0.05, 0.04))
    np.testing.assert_allclose(true_normal(box, [0.03, 0.0, 0.0]), [-1, 0, 0], atol=1e-12)
    # A rotated, translated box: the points and the normals move with it.
    pose = trimesh.transformations.rotation_matrix(0.7, [0.2, 0.3, 1.0])
    pose[:3, 3] = [0.01, -0.02, 0.1]
    points = trimesh.transform_points([[0.0, 0.025, 0.0], [0.0, 0.0, -0.02]], pose)
    expected = np.array([[0, -1, 0], [0, 0, 1.0]]) @ pose[:3, :3].T
    np.testing.assert_allclose(true_normal(box, points, pose=pose), expected, atol=1e-12)
    # Inward normals point towards the inside: a short step along them stays in the (watertight) duck.
    duck = load_object("duck")
    surface, _ = trimesh.sample.sample_surface(duck, 40, seed=1)
    inside = duck.contains(surface + 1e-4 * true_normal(duck, surface))
    assert inside.mean() > 0.9


def test_true_normal_bad_input():
    box = load_object("box")
    with pytest.raises(GraspError, match="points"):
        true_normal(box, np.zeros((3, 2)))
    with pytest.raises(GraspError, match="pose"):
        true_normal(box, np.zeros(3), pose=np.eye(3))


def test_no_warning_for_closed_meshes():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_object("bunny")
