"""Grasp pictures: the PNG is written at its size, shows what was asked, and bad input is refused."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
import pytest

from graspopt import Contacts, GraspError, viz

pin = pytest.importorskip("pinocchio")
trimesh = pytest.importorskip("trimesh")
matplotlib = pytest.importorskip("matplotlib")

RADIUS = 0.04
Finger = namedtuple("Finger", "name joints tip_frame tip_radius")


class ArmHand:
    """Pinocchio's sample manipulator dressed as a one-finger hand (model + fingers)."""

    def __init__(self):
        self.model = pin.buildSampleModelManipulator()
        self.fingers = {"arm": Finger("arm", [], "effector_body", 0.08)}


def equator_grasp(mu=0.5):
    t = 2 * np.pi * np.arange(3) / 3
    p = np.c_[RADIUS * np.cos(t), RADIUS * np.sin(t), np.zeros(3)]
    return Contacts(p, -p / RADIUS, mu)


def read_png(path):
    import matplotlib.image

    return matplotlib.image.imread(path)


def count_colour(img, rgb, tol=0.08):
    return int((np.abs(img[..., :3] - np.asarray(rgb)).max(axis=2) < tol).sum())


def test_grasp_png_written_at_size_and_shows_contacts_and_forces(tmp_path):
    from matplotlib.colors import to_rgb

    backend = matplotlib.get_backend()
    c = equator_grasp()
    forces = 2.0 * c.normals + [0.0, 0.0, 0.8]
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=RADIUS)
    out = viz.save_grasp_png(
        tmp_path / "grasp.png",
        width=640,
        height=480,
        mesh=mesh,
        contacts=c,
        forces=forces,
        centre=np.zeros(3),
    )
    assert out == tmp_path / "grasp.png" and out.stat().st_size > 10_000
    img = read_png(out)
    assert img.shape[:2] == (480, 640)
    assert img[..., :3].std() > 0.05  # not blank
    # the contact markers and the force arrows are there in their colours
    assert count_colour(img, to_rgb("tab:red")) > 20
    assert count_colour(img, to_rgb("tab:green")) > 20
    assert count_colour(img, to_rgb("tab:orange")) > 20  # cones
    assert matplotlib.get_backend() == backend


def test_empty_picture_differs_from_grasp(tmp_path):
    mesh = trimesh.creation.box(extents=(0.05, 0.03, 0.02))
    plain = read_png(viz.save_grasp_png(tmp_path / "a.png", width=300, height=200, mesh=mesh))
    grasp = read_png(
        viz.save_grasp_png(tmp_path / "b.png", width=300, height=200, mesh=mesh, contacts=equator_grasp())
    )
    assert plain.shape == grasp.shape == (200, 300, 4)
    assert np.abs(plain - grasp).max() > 0.2


def test_plot_grasp_returns_axes_with_mm_labels_and_equal_aspect():
    ax = viz.plot_grasp(contacts=equator_grasp(), title="three fingers")
    assert ax.get_title() == "three fingers"
    assert ax.get_xlabel() == "x (mm)" and ax.get_zlabel() == "z (mm)"
    spans = [np.ptp(lim) for lim in (ax.get_xlim(), ax.get_ylim(), ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])
    # the contacts (40 mm from the centre) and their cones are inside the limits
    assert ax.get_xlim()[0] < -20 and ax.get_xlim()[1] > 40
    assert ax.figure is not None


def test_hand_skeleton_follows_forward_kinematics():
    hand = ArmHand()
    model = hand.model
    q = np.random.default_rng(0).uniform(-1.0, 1.0, model.nq)
    segments, tips = viz.hand_skeleton(model, q, ["effector_body"])
    assert segments.shape == (model.njoints, 2, 3) and tips.shape == (1, 3)
    # revolute joints keep the distance between consecutive joint origins at any q
    for j in range(1, model.njoints):
        length = np.linalg.norm(segments[j - 1, 1] - segments[j - 1, 0])
        assert length == pytest.approx(np.linalg.norm(model.jointPlacements[j].translation))
    # the tip agrees with a separate frame computation
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    np.testing.assert_allclose(tips[0], data.oMf[model.getFrameId("effector_body")].translation)
    with pytest.raises(GraspError, match="tip frame 'nope'"):
        viz.hand_skeleton(model, q, ["nope"])


def test_hand_picture(tmp_path):
    hand = ArmHand()
    q = 0.3 * np.ones(hand.model.nq)
    img = read_png(viz.save_grasp_png(tmp_path / "hand.png", width=400, height=300, hand=hand, q=q))
    assert img.shape[:2] == (300, 400)
    purple = matplotlib.colors.to_rgb("tab:purple")
    assert count_colour(img, purple) > 50
    bare = read_png(
        viz.save_grasp_png(tmp_path / "none.png", width=400, height=300, contacts=equator_grasp())
    )
    assert count_colour(bare, purple) == 0
    # a bare pinocchio model works too
    assert viz.plot_grasp(hand=hand.model, q=q).get_title() == "grasp: hand"


def test_decimate_keeps_the_surface():
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)  # 20480 faces
    v, f = viz.decimate(mesh.vertices, mesh.faces, 2000)
    assert 200 < len(f) <= 2000
    small = trimesh.Trimesh(v, f, process=False)
    assert small.area == pytest.approx(mesh.area, rel=0.05)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), RADIUS, rtol=0.05)
    _, same_f = viz.decimate(mesh.vertices, mesh.faces, 50_000)
    assert len(same_f) == len(mesh.faces)


def test_bad_input_raises_grasp_error(tmp_path):
    c = equator_grasp()
    with pytest.raises(GraspError, match=r"forces must have shape \(3, 3\)"):
        viz.plot_grasp(contacts=c, forces=np.ones((2, 3)))
    with pytest.raises(GraspError, match="forces"):
        viz.save_grasp_png(tmp_path / "x.png", contacts=c, forces=np.ones((4, 3)))
    with pytest.raises(GraspError, match="without contacts"):
        viz.plot_grasp(forces=np.ones((3, 3)))
    with pytest.raises(GraspError, match="contacts"):
        viz.plot_grasp(contacts=np.zeros((3, 3)))
    with pytest.raises(GraspError, match="mesh"):
        viz.plot_grasp(mesh="box.stl")
    with pytest.raises(GraspError, match="together"):
        viz.plot_grasp(hand=ArmHand())
    with pytest.raises(GraspError, match=r"q must be a finite \(6,\)"):
        viz.plot_grasp(hand=ArmHand(), q=np.zeros(4))
    with pytest.raises(GraspError, match="hand"):
        viz.plot_grasp(hand=object(), q=np.zeros(4))
    with pytest.raises(GraspError, match="centre"):
        viz.plot_grasp(contacts=c, centre=[0.0, 0.0])
    with pytest.raises(GraspError, match="cone_length"):
        viz.plot_grasp(contacts=c, cone_length=-1.0)
    with pytest.raises(GraspError, match="folder"):
        viz.save_grasp_png(tmp_path / "missing" / "x.png", contacts=c)
    with pytest.raises(GraspError, match="width"):
        viz.save_grasp_png(tmp_path / "x.png", width=0, contacts=c)
    assert not (tmp_path / "x.png").exists()


def test_paper_hand_picture(tmp_path):
    hand_module = pytest.importorskip("graspopt.hand")
    hand = hand_module.load_hand("paper")
    q = hand.neutral()
    tip_frames = [hand.fingers[name].tip_frame for name in hand.grasping_fingers]
    segments, tips = viz.hand_skeleton(hand.model, q, tip_frames)
    np.testing.assert_allclose(tips, hand.fingertip_positions(q)[: len(tips)], atol=1e-12)
    assert len(segments) == hand.model.njoints - 1 + len(tips)
    img = read_png(viz.save_grasp_png(tmp_path / "paper.png", width=500, height=400, hand=hand, q=q))
    assert img.shape[:2] == (400, 500)
    assert count_colour(img, matplotlib.colors.to_rgb("tab:purple")) > 200
