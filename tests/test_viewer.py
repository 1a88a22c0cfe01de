"""The interactive viewer: its scene's physics on the server, and the page in a real headless Chromium.

The grasp is the demo's: `graspopt demo` is run and its grasp file read back, as `graspopt view
graspopt-out/plan.json` reads it (the paper hand on the box, measured normals). The browser test
loads the page from the viewer's own server with every request to another host aborted and
recorded, waits for the client to connect and to list the scene's nodes, and checks a screenshot.

Without Debian's Chromium the browser test is skipped, unless GRASPOPT_REQUIRE_BROWSER=1 (set by
`.ci/run`), which makes it fail: CI cannot pass without the browser. GRASPOPT_VIEWER_SCREENSHOT=PATH
copies the screenshot there (docs/img/viewer_demo.png is made so).
"""

from __future__ import annotations

import math
import os
import shutil
import time
from pathlib import Path
from urllib.parse import urlparse

import numpy as np
import pytest

pytest.importorskip("viser")
pin = pytest.importorskip("pinocchio")

from graspopt import GraspError, grasp_matrix, in_friction_cone, load_hand, load_plan, plan  # noqa: E402
from graspopt.cli import DEMO_MASS, main  # noqa: E402
from graspopt.viz import torque_use_colours  # noqa: E402

CHROMIUM = next((p for p in ("/usr/lib/chromium/chromium", "/usr/bin/chromium") if os.path.exists(p)), None)
REQUIRE_BROWSER = os.environ.get("GRASPOPT_REQUIRE_BROWSER") == "1"
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The best grasp of `graspopt demo`, its hand and mesh, read back from the demo's grasp file."""
    out = tmp_path_factory.mktemp("demo")
    assert main(["demo", "--out", str(out), "--no-progress"]) == 0
    plan_file = load_plan(out / "plan.json")
    return plan_file.load_hand(), plan_file.load_mesh(), plan_file.result[0]


@pytest.fixture(scope="module")
def viewer(demo):
    import graspopt

    hand, mesh, grasp = demo
    v = graspopt.view(hand, mesh, grasp, port=0, block=False)
    yield v
    v.stop()


def expected_nodes(hand, grasp):
    names = ["/object", "/centre", "/grasp_triangle", "/sensors/camera_frustum"]
    names += [f"/sensors/laser_plane_{k}" for k in (0, 1)]
    names += [f"/hand/{obj.name}" for obj in hand.visual_model.geometryObjects]
    names += [f"/joints/{hand.model.names[j]}" for j in range(1, hand.model.njoints)]
    for i in range(grasp.contacts.n):
        names += [f"/{root}/{i}" for root in ("contacts", "cones", "forces", "internal", "manipulating")]
        names += [f"/normals/true/{i}", f"/normals/measured/{i}"]
    return names


def test_scene_holds_the_documented_nodes(viewer, demo):
    hand, _, grasp = demo
    assert sorted(viewer.nodes) == sorted(expected_nodes(hand, grasp))
    # the server's own scene tree has every one of them
    scene_names = set(viewer.server.scene._handle_from_node_name)
    assert set(viewer.nodes) <= scene_names
    assert viewer.url == f"http://127.0.0.1:{viewer.server.get_port()}"


def test_link_geometry_is_placed_by_pinocchio(viewer, demo):
    hand, _, grasp = demo
    model, geometry = hand.model, hand.visual_model
    data, geometry_data = model.createData(), geometry.createData()
    pin.forwardKinematics(model, data, grasp.q)
    pin.updateGeometryPlacements(model, data, geometry, geometry_data)
    for k, obj in enumerate(geometry.geometryObjects):
        handle = viewer.server.scene._handle_from_node_name[f"/hand/{obj.name}"]
        placement = geometry_data.oMg[k]
        np.testing.assert_allclose(handle.position, placement.translation, atol=1e-6)
        rotation = pin.Quaternion(placement.rotation)
        w, x, y, z = handle.wxyz
        assert abs(abs(np.dot([w, x, y, z], [rotation.w, rotation.x, rotation.y, rotation.z])) - 1) < 1e-6
    # a fingertip sphere is centred on its fingertip frame
    tips = hand.fingertip_positions(grasp.q)
    tip = viewer.server.scene._handle_from_node_name["/hand/finger1_tip_0"]
    np.testing.assert_allclose(tip.position, tips[0], atol=1e-9)


def test_intensity_slider_moves_forces_along_the_internal_family(viewer, demo):
    hand, _, grasp = demo
    problem = grasp.solution.problem
    wrench = np.asarray(problem.wrench, dtype=float)
    c = grasp.contacts
    interval = grasp.metrics["intensity_interval"]
    lo, hi = interval["lo"], interval["hi"]
    # at the grasp's own intensity the viewer shows the planned forces
    viewer.set_intensity(grasp.intensity)
    np.testing.assert_allclose(viewer.forces, grasp.forces, atol=1e-9)
    np.testing.assert_allclose(viewer.torques, grasp.torques, atol=1e-9)
    scale = viewer.force_scale * 1e-3
    for g in (lo, 0.5 * (lo + hi), hi):
        viewer.set_intensity(g)
        assert viewer.intensity == pytest.approx(g)
        f = viewer.forces
        # every intensity balances the load ...
        residual = grasp_matrix(c.points) @ f.ravel() + wrench
        assert np.abs(residual).max() < 1e-9
        # ... stays in the friction cones inside the interval, and the torques are tau = g(q) + J^T f
        assert in_friction_cone(f, c.normals, c.mu, tol=1e-7).all()
        np.testing.assert_allclose(viewer.torques, problem.torques(f), atol=1e-10)
        # the arrows start at the contacts and are force_scale mm per N long
        for i in range(c.n):
            points = viewer.server.scene._handle_from_node_name[f"/forces/{i}"].points
            np.testing.assert_allclose(points[0, 0], c.points[i], atol=1e-6)
            np.testing.assert_allclose(points[0, 1] - points[0, 0], scale * f[i], atol=1e-6)
    # at g_max the binding joint is at its limit and coloured red
    binding = interval["hi_binding"].split("'")[1]
    k = hand.joint_names.index(binding)
    assert abs(viewer.torques[k]) / hand.torque_limits[k] == pytest.approx(1.0, abs=1e-6)
    colour = viewer.server.scene._handle_from_node_name[f"/joints/{binding}"].color
    np.testing.assert_allclose(colour, np.round(255 * torque_use_colours([1.0])[0]), atol=1)
    assert f"{viewer.force_scale:g} mm per N" in viewer._legend_handle.content
    viewer.set_intensity(grasp.intensity)


def test_centre_parts_normals_and_light_planes_are_where_the_physics_puts_them(viewer, demo):
    from graspopt import incircle_grasp
    from graspopt.viz import sensor_poses

    hand, _, grasp = demo
    handles = viewer.server.scene._handle_from_node_name
    c = grasp.contacts
    np.testing.assert_allclose(handles["/centre"].position, incircle_grasp(c).centre, atol=1e-6)
    viewer.set_intensity(grasp.intensity)
    scale = viewer.force_scale * 1e-3
    for i in range(c.n):
        internal, manipulating = (handles[f"/{root}/{i}"].points[0] for root in ("internal", "manipulating"))
        # the parts add up to the force: g f_g + f_m, drawn from the contact at the same scale
        np.testing.assert_allclose(
            internal[1] - internal[0] + manipulating[1] - manipulating[0], scale * grasp.forces[i], atol=1e-6
        )
        np.testing.assert_allclose(
            manipulating[1] - manipulating[0], scale * grasp.solution.problem.manipulating[i], atol=1e-6
        )
        # normals drawn outward from the contact: the mesh's, and the sensor's that the plan used
        for kind, normal in (("true", grasp.true_normals[i]), ("measured", c.normals[i])):
            start, end = handles[f"/normals/{kind}/{i}"].points[0]
            np.testing.assert_allclose(start, c.points[i], atol=1e-6)
            np.testing.assert_allclose((end - start) / np.linalg.norm(end - start), -normal, atol=1e-6)
    assert not np.allclose(grasp.true_normals, c.normals)  # measured normals differ from the mesh's
    # the laser's light planes: x-z and y-z of the laser frame, from its origin
    laser = sensor_poses(hand, grasp.q)["laser"]
    for k, plane_normal in enumerate((laser[:3, 1], laser[:3, 0])):
        vertices = handles[f"/sensors/laser_plane_{k}"].vertices
        np.testing.assert_allclose(vertices[0], laser[:3, 3], atol=1e-6)
        np.testing.assert_allclose((vertices - laser[:3, 3]) @ plane_normal, 0.0, atol=1e-6)
        assert ((vertices[1:] - laser[:3, 3]) @ laser[:3, 2] > 0).all()  # fanned out along the beam
    frustum = handles["/sensors/camera_frustum"]
    np.testing.assert_allclose(frustum.position, sensor_poses(hand, grasp.q)["camera"][:3, 3], atol=1e-6)


def test_toggles_show_and_hide_their_nodes(viewer):
    handles = viewer.server.scene._handle_from_node_name
    internal = [n for n in viewer.nodes if n.startswith(("/internal/", "/manipulating/"))]
    assert internal and not any(handles[n].visible for n in internal)  # hidden at first
    viewer.toggles["internal parts"].value = True
    viewer.toggles["manipulating parts"].value = True
    assert all(handles[n].visible for n in internal)
    viewer.toggles["forces"].value = False
    assert not any(handles[f"/forces/{i}"].visible for i in range(3))
    for label in ("internal parts", "manipulating parts"):
        viewer.toggles[label].value = False
    viewer.toggles["forces"].value = True
    assert handles["/forces/0"].visible and not handles["/internal/0"].visible


def test_viewer_without_a_grasp_shows_the_hand_at_neutral(demo, capsys):
    import graspopt

    hand, mesh, _ = demo
    capsys.readouterr()
    v = graspopt.view(hand, mesh, port=0, block=False)
    try:
        roots = {name.split("/")[1] for name in v.nodes}
        assert roots == {"object", "hand", "sensors"}
        assert v.slider is None and v.forces is None
        tip = v.server.scene._handle_from_node_name["/hand/finger1_tip_0"]
        np.testing.assert_allclose(tip.position, hand.fingertip_positions(hand.neutral())[0], atol=1e-9)
        with pytest.raises(GraspError, match="no grasp"):
            v.set_intensity(1.0)
    finally:
        v.stop()
    assert capsys.readouterr().out == ""  # neither viser's banner nor its "Server stopped"


def test_socp_grasp_slider_scales_its_own_internal_part(demo):
    import graspopt

    hand, mesh, _ = demo
    grasp = plan(hand, mesh, mass=DEMO_MASS, method="socp", use_vision=False, max_grasps=1, seed=0)[0]
    assert grasp.intensity is None
    v = graspopt.view(hand, mesh, grasp, port=0, block=False)
    try:
        np.testing.assert_allclose(v.forces, grasp.forces, atol=1e-9)  # as planned at first
        f_m = grasp.solution.problem.manipulating
        assert v.intensity == pytest.approx(np.linalg.norm(grasp.forces - f_m))
        v.set_intensity(0.0)
        np.testing.assert_allclose(v.forces, f_m, atol=1e-12)
        v.set_intensity(2 * np.linalg.norm(grasp.forces - f_m))
        np.testing.assert_allclose(v.forces, f_m + 2 * (grasp.forces - f_m), atol=1e-9)
        assert "own internal part" in v._legend_handle.content
    finally:
        v.stop()


def test_cones_have_the_friction_half_angle(viewer, demo):
    _, _, grasp = demo
    c = grasp.contacts
    for i in range(c.n):
        vertices = viewer.server.scene._handle_from_node_name[f"/cones/{i}"].vertices
        apex, rim = vertices[0], vertices[1:]
        np.testing.assert_allclose(apex, c.points[i], atol=1e-6)
        generators = (rim - apex) / np.linalg.norm(rim - apex, axis=1, keepdims=True)
        angles = np.arccos(np.clip(generators @ c.normals[i], -1, 1))
        np.testing.assert_allclose(angles, math.atan(c.mu[i]), atol=1e-5)


def test_bad_input_is_refused(demo):
    import graspopt

    hand, mesh, grasp = demo
    with pytest.raises(GraspError, match=r"hand must be a graspopt\.Hand"):
        graspopt.view(object(), mesh, block=False)
    with pytest.raises(GraspError, match="mesh"):
        graspopt.view(hand, np.zeros((3, 3)), block=False)
    with pytest.raises(GraspError, match=r"grasp must be a graspopt\.Grasp"):
        graspopt.view(hand, mesh, grasp=object(), block=False)
    with pytest.raises(GraspError, match="q"):  # the paper hand's grasp on another hand
        graspopt.view(load_hand("trifinger"), mesh, grasp=grasp, block=False)
    with pytest.raises(GraspError, match="object_pose"):
        graspopt.view(hand, mesh, object_pose=np.ones((4, 4)), block=False)
    with pytest.raises(GraspError, match="port"):
        graspopt.view(hand, mesh, port=70000, block=False)


def test_served_page_names_no_other_host(viewer):
    """The client comes from viser's wheel, inlined in one page; the only URL in it is an SVG namespace."""
    import re
    import urllib.request

    with urllib.request.urlopen(viewer.url, timeout=10) as response:
        html = response.read().decode("utf-8", errors="replace")
    assert "<script" in html and len(html) > 100_000  # the whole client, not a loader
    hosts = set(re.findall(r"https?://([A-Za-z0-9.-]+)", html))
    assert hosts <= {"www.w3.org"}, hosts
    assert not re.search(r"<(script|link)[^>]+(src|href)=[\"']https?://", html)


def test_demo_view_serves_the_demo_grasp(tmp_path, demo):
    """`graspopt demo --view`: the report, then the best grasp in the viewer; Ctrl-C ends it with 0."""
    import re
    import signal
    import subprocess
    import sys
    import urllib.request

    command = ["demo", "--view", "--port", "0", "--timeout", "120", "--out", str(tmp_path), "--no-progress"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspopt", *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines = []
        while not (lines and lines[-1].startswith("Viewer at")) and proc.poll() is None:
            lines.append(proc.stdout.readline())
        url = re.match(r"Viewer at (http://\S+) ", lines[-1])
        assert url, "".join(lines)
        with urllib.request.urlopen(url.group(1), timeout=10) as page:
            assert page.status == 200 and b"<script" in page.read()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0 and "Traceback" not in err, err
    report = "".join(lines)
    assert f"chosen g = {demo[2].intensity:.4g} N" in report  # the viewer tests' grasp, as the CLI prints it
    assert out.strip() == ""  # nothing after the URL: no viser banner, no "Server stopped"


def hue_pixels(img, rgb, tol=40):
    """Pixels whose colour, normalised by brightness, is near ``rgb``'s (shading keeps the hue)."""
    pix = img[..., :3].astype(float)
    target = np.asarray(rgb, dtype=float)
    scale = pix.max(axis=2, keepdims=True) / max(target.max(), 1)
    near = np.abs(pix - scale * target).max(axis=2) < tol
    return int((near & (pix.max(axis=2) > 60) & (np.ptp(pix, axis=2) > 40)).sum())


def steady_screenshot(page, path, tries: int = 12):
    """A screenshot once the scene stopped changing (the client fades new objects in), as (h, w, 3) uint8."""
    import matplotlib.image

    previous = None
    for _ in range(tries):
        page.wait_for_timeout(500)
        page.screenshot(path=str(path), timeout=90_000)
        img = (matplotlib.image.imread(path)[..., :3] * 255).astype(np.uint8)
        if previous is not None and np.abs(img.astype(int) - previous).mean() < 0.2:
            return img
        previous = img
    return img


def _browser():
    """playwright's sync API, once Chromium is there; a skip without them, a failure when CI requires them."""
    missing = None
    if CHROMIUM is None:
        missing = "Debian's chromium is not installed (apt-get install chromium)"
    else:
        try:
            from playwright import sync_api
        except ImportError:
            missing = "playwright is not installed (the test extra)"
    if missing is None:
        return sync_api
    if REQUIRE_BROWSER:
        pytest.fail(f"GRASPOPT_REQUIRE_BROWSER=1 but {missing}")
    pytest.skip(missing)


def test_page_in_headless_chromium(viewer, tmp_path):
    playwright = _browser()
    from graspopt.viz import SENSOR_COLOURS

    local = urlparse(viewer.url).netloc
    external = []

    def only_local(route):
        url = urlparse(route.request.url)
        if url.scheme in ("blob", "data") or url.netloc == local:
            route.continue_()
        else:
            external.append(route.request.url)
            route.abort()

    with playwright.sync_playwright() as p:
        # launch() runs the browser on a fresh temporary profile (its own --user-data-dir)
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1200, "height": 800})
            page.route("**/*", only_local)
            clients_before = len(viewer.server.get_clients())
            page.goto(viewer.url)
            deadline = time.monotonic() + 20
            while len(viewer.server.get_clients()) <= clients_before and time.monotonic() < deadline:
                time.sleep(0.1)
            assert len(viewer.server.get_clients()) > clients_before, "the page never connected"
            # the client lists the top-level nodes in its (folded) scene-tree panel once they arrived
            roots = sorted({"/" + name.split("/")[1] for name in viewer.nodes})
            page.wait_for_function(
                """roots => roots.every(root => Array.from(document.querySelectorAll('div'))
                    .some(d => d.textContent === root))""",
                arg=roots,
                timeout=40_000,
            )
            # software WebGL makes the client show a notice over the scene: hide it for the picture
            page.add_style_tag(content=".mantine-Notifications-root { display: none !important; }")
            shot = tmp_path / "viewer.png"
            img = steady_screenshot(page, shot)
            resources = page.evaluate("performance.getEntriesByType('resource').map(e => e.name)")
        finally:
            browser.close()
    assert external == [], f"the page fetched from other hosts: {external}"
    assert all(urlparse(u).netloc in (local, "") for u in resources), resources
    assert img.shape[:2] == (800, 1200)
    scene = img[:, :800]  # left of the GUI panel
    assert scene.std() > 10, "blank screenshot"
    # the hand's sensing fingers, its fingertips and the translucent object are in their colours
    eye = [round(255 * x) for x in SENSOR_COLOURS["eye"][:3]]
    laser = [round(255 * x) for x in SENSOR_COLOURS["laser"][:3]]
    assert hue_pixels(scene, eye) > 500
    assert hue_pixels(scene, laser) > 500
    assert hue_pixels(scene, (230, 102, 51)) > 200  # fingertip spheres
    bluish = (scene[..., 2].astype(int) - scene[..., 0] > 20) & (scene[..., 2] > 150)
    assert bluish.sum() > 2000  # the object
    if os.environ.get("GRASPOPT_VIEWER_SCREENSHOT"):
        shutil.copy(shot, Path(os.environ["GRASPOPT_VIEWER_SCREENSHOT"]))
