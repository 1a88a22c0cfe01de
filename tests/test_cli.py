"""The ``graspopt`` command: one-line failures with their exit status, the report, the options."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import types
import urllib.request
import warnings

import numpy as np
import pytest
import trimesh

import graspopt
from graspopt import cli
from graspopt.objects import MESH_NAMES, PRIMITIVE_NAMES
from graspopt.plan_file import load_plan


def _run(*args, module="graspopt"):
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=300)


def _one_line_failure(run, status: int) -> str:
    """The failure's single stderr line, after checking the status and that no traceback leaked."""
    assert run.returncode == status, (run.returncode, run.stderr)
    assert "Traceback" not in run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1, run.stderr
    return lines[0]


def _main(capsys, *argv):
    status = cli.main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


# ---------------------------------------------------------------------------------------------
# Failures.


@pytest.mark.parametrize("command", ["plan", "demo"])
def test_negative_seed(command):
    args = ["plan", "--object", "box"] if command == "plan" else ["demo"]
    line = _one_line_failure(_run(*args, "--seed", "-1"), 2)
    assert "--seed" in line and ">= 0" in line


@pytest.mark.parametrize(
    "option, value",
    [
        ("--mass", "0"),
        ("--mu", "nan"),
        ("--scale", "-2"),
        ("--candidates", "0"),
        ("--mass", "heavy"),
        ("--mass", "1e400"),
    ],
)
def test_bad_numbers(capsys, option, value):
    with pytest.raises(SystemExit) as exit_:
        cli.main(["plan", "--object", "box", option, value])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0]


def test_out_is_an_existing_file(tmp_path):
    target = tmp_path / "taken"
    target.write_text("")
    run = _run("plan", "--object", "box", "--out", str(target))
    line = _one_line_failure(run, 2)
    assert str(target) in line and "not a folder" in line
    assert run.stdout == ""  # checked before planning: no report


def test_out_cannot_be_created(tmp_path):
    (tmp_path / "file").write_text("")
    target = tmp_path / "file" / "sub"
    line = _one_line_failure(_run("demo", "--out", str(target)), 2)
    assert str(target) in line and "cannot create" in line


def test_missing_file_and_unknown_name_are_told_apart(tmp_path):
    missing = tmp_path / "nothing.stl"
    assert (
        _one_line_failure(_run("plan", "--object", str(missing)), 2)
        == f"graspopt: error: file not found: {missing}"
    )
    line = _one_line_failure(_run("plan", "--object", "teapot"), 2)
    assert line.startswith("graspopt: error: unknown object 'teapot' (valid: box, cylinder")


def test_folders_empty_names_and_non_meshes_fail_by_name(tmp_path, capsys):
    """Before: a folder was an "unknown object", or "file not found" with a mesh suffix; a text file
    named .stl "an empty mesh"; `view FOLDER` "file not found"; `dataset FILE` "folder not found"."""
    folder = tmp_path / "parts.stl"
    folder.mkdir()
    text = tmp_path / "notes.stl"
    text.write_text("not a mesh\n")
    cases = [
        (["plan", "--object", str(folder)], f"--object {folder}: a folder, not a mesh file"),
        (["plan", "--object", str(tmp_path)], f"--object {tmp_path}: a folder, not a mesh file"),
        (["plan", "--object", str(text)], f"trimesh read no triangles from {str(text)!r}: not a mesh file"),
        (["view", str(tmp_path)], f"{tmp_path}: a folder, not a grasp file"),
        (["dataset", str(text), "--out", str(tmp_path / "o")], f"{text}: a file, not a folder of meshes"),
        # Before: an empty name was the current folder ("a folder"), an empty --out wrote nothing.
        (["plan", "--object", ""], "--object: the name is empty"),
        (["plan", "--object", "box", "--out", ""], "--out: the folder name is empty"),
        (["demo", "--out", " "], "--out: the folder name is empty"),
    ]
    for argv, expected in cases:
        status, out, err = _main(capsys, *argv)
        assert (status, out) == (2, ""), (argv, err)
        assert err.startswith(f"graspopt: error: {expected}") and err.count("\n") == 1, err


def test_bad_hands(tmp_path):
    assert "unknown hand 'robotiq'" in _one_line_failure(
        _run("plan", "--object", "box", "--hand", "robotiq"), 2
    )
    urdf = tmp_path / "h.urdf"
    urdf.write_text("<robot name='h'><link name='a'/></robot>")
    assert "--fingers" in _one_line_failure(_run("plan", "--object", "box", "--hand", str(urdf)), 2)
    assert "--fingers goes with" in _one_line_failure(
        _run("plan", "--object", "box", "--fingers", "x.toml"), 2
    )


def test_no_grasp_exits_1_with_one_line():
    # 1.2 m across is too large for the paper hand (and below the millimetre guess).
    run = _run("plan", "--object", "box", "--scale", "20", "--no-vision")
    line = _one_line_failure(run, 1)
    assert line.startswith("graspopt: error: no grasp found: object too large")
    assert line.endswith("(the mesh scaled by 20; if it is not in metres, give --units or --scale)")
    assert "graspopt plan: hand paper" in run.stdout


def test_absurd_scales_are_one_line(capsys):
    """Before: --scale 1e-9 (a 60 nm box) ended in trimesh's TypeError from its oriented box, and
    --scale 1e150 in an OverflowError, both as "internal error"; now too small, and bad input."""
    status, _, err = _main(capsys, "plan", "--object", "box", "--scale", "1e-9", "--no-vision")
    assert status == 1 and err.count("\n") == 1
    assert err.startswith("graspopt: error: no grasp found: object too small: ")
    status, out, err = _main(
        capsys, "plan", "--object", "box", "--scale", "1e150", "--units", "m", "--no-vision"
    )
    assert (status, out) == (2, "")
    assert err == (
        "graspopt: error: mesh is 6e+148 m across: too large to compute its volume and inertia "
        "(is it in metres?)\n"
    )


def test_no_grasp_names_the_fingers_as_the_report_does(capsys):
    """Before: the failure line said "friction cone at contact 2" where the report says finger3."""
    status, _, err = _main(
        capsys, *"plan --object box --no-vision --mu 0.05 --candidates 300 --evaluations 5".split()
    )
    assert status == 1 and err.startswith("graspopt: error: no grasp found: ") and err.count("\n") == 1
    assert "friction cone at finger" in err and not re.search(r"contact \d", err)


def test_no_command_is_one_line():
    line = _one_line_failure(_run(), 2)
    assert line == "graspopt: error: give a command: demo, plan, view, dataset, objects (see graspopt --help)"


def test_incircle_report_names_the_bounds_by_finger(capsys):
    """g_min and g_max name the finger cone or the joint that binds them, the fingers by name."""
    status, out, err = _main(capsys, "plan", "--object", "box", "--no-vision", "--candidates", "1000")
    assert status == 0, err
    fingers = graspopt.load_hand("paper").grasping_fingers
    for bound in ("g_min", "g_max"):
        binding = re.search(rf"{bound} = \S+ N \((.*)\)", out).group(1)
        cone = re.fullmatch(r"friction cone at (\w+)", binding)
        assert (cone and cone.group(1) in fingers) or binding.startswith("torque limit of joint"), binding


def test_internal_error_is_one_line_and_debug_shows_it(capsys, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("the planner broke\nsecond line")

    monkeypatch.setattr("graspopt.planner.plan", broken)
    status, _, err = _main(capsys, "plan", "--object", "box", "--no-vision")
    assert status == 1
    assert err.strip().splitlines() == [
        "graspopt: error: internal error (RuntimeError: the planner broke); "
        "rerun with --debug for the traceback"
    ]
    status, _, err = _main(capsys, "plan", "--object", "box", "--no-vision", "--debug")
    assert status == 1 and "Traceback" in err and "RuntimeError" in err


def test_view_without_a_viewer(tmp_path, capsys, monkeypatch):
    status, _, _ = _main(
        capsys, "plan", "--object", "box", "--no-vision", "--candidates", "500", "--out", str(tmp_path)
    )
    assert status == 0
    monkeypatch.setitem(sys.modules, "graspopt.viewer", None)  # import fails as if not installed
    status, _, err = _main(capsys, "view", str(tmp_path / "plan.json"))
    assert status == 1
    assert err.strip().splitlines() == [
        "graspopt: error: the interactive viewer (graspopt.viewer) is not part of this installation"
    ]


@pytest.fixture()
def fake_view(monkeypatch, capsys):
    """``fake_view(*argv)`` runs ``graspopt view *argv`` with ``graspopt.viewer.view`` replaced by a
    recorder of its calls (``fake_view.calls``) and Ctrl-C at once; returns ``(status, out, err)``."""
    calls = []

    def view(hand, mesh, grasp=None, *, object_pose=None, port=8080, host="127.0.0.1", block=True):
        calls.append((hand, mesh, grasp, object_pose, port, host))
        return types.SimpleNamespace(url=f"http://{host}:{port}", stop=lambda: calls.append("stopped"))

    def interrupt(_):
        raise KeyboardInterrupt

    def run(*argv):
        with monkeypatch.context() as patch:
            patch.setitem(sys.modules, "graspopt.viewer", types.SimpleNamespace(view=view))
            patch.setattr("time.sleep", interrupt)
            return _main(capsys, "view", *argv)

    run.calls = calls
    return run


def test_view_opens_the_file_in_the_viewer(tmp_path, capsys, fake_view):
    status, _, _ = _main(
        capsys, "plan", "--object", "box", "--no-vision", "--candidates", "500", "--out", str(tmp_path)
    )
    assert status == 0
    status, out, _ = fake_view(str(tmp_path / "plan.json"), "--port", "8123")
    assert status == 0 and "http://127.0.0.1:8123" in out
    (hand, mesh, grasp, pose, port, _), stopped = fake_view.calls
    saved = load_plan(tmp_path / "plan.json").result[0]
    assert hand.name == "paper" and port == 8123 and stopped == "stopped"
    assert np.array_equal(grasp.q, saved.q) and np.array_equal(pose, saved.object_pose)
    assert np.allclose(mesh.extents, [0.06, 0.05, 0.04])
    line = _one_line_failure(_run("view", str(tmp_path / "plan.json"), "--grasp", "99"), 2)
    assert "--grasp 99" in line


def test_view_without_a_file_opens_the_demos_plan(tmp_path, capsys, fake_view, monkeypatch):
    """`graspopt view` alone opens the plan `graspopt demo` writes (graspopt-out/plan.json), and where
    there is none says how to make one, in one line."""
    monkeypatch.chdir(tmp_path)
    line = _one_line_failure(_run("view"), 2)
    assert "no FILE given" in line and "graspopt demo" in line and "graspopt-out/plan.json" in line
    status, _, _ = _main(
        capsys, "plan", "--object", "box", "--no-vision", "--candidates", "500", "--out", "graspopt-out"
    )
    assert status == 0
    status, out, _ = fake_view()
    assert status == 0 and "http://127.0.0.1:" in out
    (_, _, grasp, _, _, _), _ = fake_view.calls
    assert np.array_equal(grasp.q, load_plan(tmp_path / "graspopt-out" / "plan.json").result[0].q)


def test_view_on_a_host_it_cannot_serve_is_one_line(tmp_path, capsys):
    """Before: viser retried the next port for ever on an address that is not this machine's."""
    pytest.importorskip("viser")
    status, _, err = _main(
        capsys, "plan", "--object", "box", "--no-vision", "--candidates", "500", "--out", str(tmp_path)
    )
    assert status == 0, err
    run = _run("view", str(tmp_path / "plan.json"), "--host", "192.0.2.1", "--timeout", "1")  # TEST-NET-1
    assert _one_line_failure(run, 2).startswith("graspopt: error: cannot serve on host '192.0.2.1': ")
    assert run.stdout == ""


def test_view_serves_the_file_and_stops(tmp_path):
    """`graspopt view FILE --port 0 --timeout`: the real viewer serves a page, then stops, exit 0."""
    pytest.importorskip("graspopt.viewer")
    pytest.importorskip("viser")
    run = _run("plan", "--object", "box", "--no-vision", "--candidates", "500", "--out", str(tmp_path))
    assert run.returncode == 0, run.stderr
    command = ["view", str(tmp_path / "plan.json"), "--port", "0", "--timeout", "8"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "graspopt", *command],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        url = re.search(r"Viewer at (http://\S+) \(it stops after 8 s", line)
        assert url, line
        with urllib.request.urlopen(url.group(1), timeout=5) as page:
            assert page.status == 200 and b"<html" in page.read().lower()
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0 and "Traceback" not in err, err


@pytest.mark.parametrize("name", ["open_box.stl", "mug"])
def test_warnings_become_report_notes(tmp_path, capsys, name):
    """A non-watertight mesh (a file, or the library's mug): trimesh's and graspopt's warnings are one
    line each in the output. Before, the mug's was printed twice on stderr with its source line."""
    if name == "mug":
        pytest.importorskip("pybullet_data")
        obj = "mug"
    else:
        box = trimesh.creation.box(extents=(0.06, 0.05, 0.04))
        trimesh.Trimesh(box.vertices, box.faces[:-2]).export(tmp_path / name)  # one side missing
        obj = str(tmp_path / name)
    options = ["--no-vision", "--candidates", "500", "--evaluations", "10"]
    run = _run("plan", "--object", obj, *options, "--json")
    assert run.returncode in (0, 1), run.stderr
    assert "Traceback" not in run.stderr and "warn" not in run.stderr.lower()
    notes = json.loads(run.stdout)["notes"]
    watertight = [n for n in notes if "watertight" in n]
    assert len(watertight) == 1 and "\n" not in watertight[0]
    assert watertight[0].startswith(f"UserWarning: {obj}: the mesh is not watertight")
    # The report prints the same note once, and stderr stays empty of warnings.
    _, out, err = _main(capsys, "plan", "--object", obj, *options)
    assert "warn" not in err.lower() and "Traceback" not in err
    assert [line for line in out.splitlines() if "watertight" in line] == [f"  note: {watertight[0]}"]


def test_view_notes_mesh_warnings_once_and_names_a_missing_mesh(tmp_path, capsys, fake_view):
    """Before: `view` of a non-watertight mesh's plan printed trimesh's warning with its source line."""
    box = trimesh.creation.box(extents=(0.06, 0.05, 0.04))
    path = tmp_path / "open_box.stl"
    trimesh.Trimesh(box.vertices, box.faces[:-2]).export(path)
    status, _, err = _main(capsys, "plan", "--object", str(path), "--no-vision", "--out", str(tmp_path))
    assert status == 0, err
    with warnings.catch_warnings(record=True) as escaped:
        warnings.simplefilter("always")
        status, out, err = fake_view(str(tmp_path / "plan.json"))
    assert status == 0 and err == "" and not escaped
    notes = [line for line in out.splitlines() if "watertight" in line]
    assert notes == [f"note: UserWarning: {path}: the mesh is not watertight; {notes[0].split('; ', 1)[1]}"]
    assert fake_view.calls[-1] == "stopped"
    # Before: the mesh gone from where it was planned was an "unknown object; valid names: ...".
    path.unlink()
    status, out, err = fake_view(str(tmp_path / "plan.json"))
    assert (status, out) == (2, "")
    assert err == f"graspopt: error: {tmp_path / 'plan.json'}: mesh file not found: {path}\n"


# ---------------------------------------------------------------------------------------------
# Options and output.


def test_version_help_and_module_entry():
    for module in ("graspopt", "graspopt.cli"):
        run = _run("--version", module=module)
        assert run.returncode == 0 and run.stdout.strip() == f"graspopt {graspopt.__version__}"
    helptext = _run("plan", "--help").stdout
    for option in ("--mass", "--mu", "--scale", "--units", "--method", "--seed", "--candidates", "--out"):
        assert option in helptext
    assert "(default: 0.1)" in helptext and "(default: incircle)" in helptext and "qp" in helptext


def test_objects_lists_the_library(capsys, monkeypatch):
    run = _run("objects")
    assert run.returncode == 0
    for name in (*PRIMITIVE_NAMES, *MESH_NAMES, "random/000"):
        assert name in run.stdout
    # Without pybullet the meshes are still listed, with the extra that installs them.
    monkeypatch.setitem(sys.modules, "pybullet_data", None)  # import fails as if not installed
    status, out, _ = _main(capsys, "objects")
    meshes = next(line for line in out.splitlines() if line.startswith("Meshes"))
    assert status == 0 and meshes == (
        "Meshes from pybullet_data (need the data extra: pip install 'graspopt[data]'): "
        + ", ".join(MESH_NAMES)
    )


def test_millimetre_mesh_is_guessed_and_scaled(tmp_path):
    path = tmp_path / "box_mm.stl"
    trimesh.creation.box(extents=(60.0, 50.0, 40.0)).export(path)  # a box exported in millimetres
    run = _run("plan", "--object", str(path), "--no-vision", "--candidates", "1000", "--json")
    assert run.returncode == 0, run.stderr
    doc = json.loads(run.stdout)
    assert doc["inputs"]["scale"] == 0.001
    assert any("millimetres" in note for note in doc["notes"])
    points = np.array(doc["grasps"][0]["contacts"]["points"])
    pose = np.array(doc["grasps"][0]["object_pose"])
    local = (points - pose[:3, 3]) @ pose[:3, :3]  # the contacts lie on the 60 x 50 x 40 mm box's faces
    assert np.allclose(np.abs(local).max(axis=0) <= [0.03 + 1e-9, 0.025 + 1e-9, 0.02 + 1e-9], True)
    assert np.all(np.isclose(np.abs(local), [0.03, 0.025, 0.02], atol=1e-9).any(axis=1))
    # --units m keeps the numbers: a 60 m box is too large to grasp.
    run = _run("plan", "--object", str(path), "--no-vision", "--units", "m")
    assert "object too large" in _one_line_failure(run, 1)


def test_socp_report_on_allegro(tmp_path, capsys):
    """The report of `plan --hand allegro --method socp`: the SOCP's own results, finger names."""
    status, out, err = _main(
        capsys, "plan", "--object", "box", "--hand", "allegro", "--method", "socp", "--out", str(tmp_path)
    )
    assert status == 0, err
    lines = out.splitlines()
    assert (
        lines[0] == "graspopt plan: hand allegro (grasping fingers thumb, index, middle; not grasping: ring)"
    )
    assert "method socp" in out and "mass 100 g" in out and "scale 1" in out
    for absent in ("demo", "paper", "chosen g", "g_max", "Grasp centre", "contact 0", "finger1"):
        assert absent not in out, absent
    grasp = load_plan(tmp_path / "plan.json").result[0]
    sol = grasp.solution
    assert sol.method == "socp" and sol.extras["objective_name"] == "max_margin"
    # The printed objective is the SOCP's optimum: the smallest friction margin of its forces.
    objective = float(re.search(r"optimal objective (\S+) N \(the smallest friction margin", out).group(1))
    assert objective == pytest.approx(grasp.contacts.friction_margin(grasp.forces).min(), rel=1e-3)
    # The force table names the fingers and prints the planned forces, which balance the weight.
    for i, finger in enumerate(("thumb", "index", "middle")):
        row = next(line for line in lines if line.startswith(f"  {finger:<10} (") and "normal" in line)
        printed = [float(x) for x in row.split("(")[1].split(")")[0].split(",")]
        assert printed == pytest.approx(grasp.forces[i], abs=1e-3)
    assert sol.equilibrium_residual() < 1e-9 and sol.cone_violation() < 1e-7
    assert f"worst joint-torque use {sol.torque_ratio():.1%}" in out


def test_json_and_out_write_one_schema(tmp_path, capsys):
    status, out, _ = _main(
        capsys,
        "plan",
        "--object",
        "box",
        "--no-vision",
        "--candidates",
        "1000",
        "--json",
        "--out",
        str(tmp_path),
    )
    assert status == 0
    printed, saved = json.loads(out), json.loads((tmp_path / "plan.json").read_text())
    assert printed["schema"] == saved["schema"] == "graspopt.plan/1"
    printed.pop("versions"), saved.pop("versions")
    assert printed == saved
    assert saved["hand"]["joint_names"] == list(graspopt.load_hand("paper").joint_names)
    assert saved["grasps"][0]["fingers"] == ["finger1", "finger2", "finger3"]
    assert saved["units"]["force"] == "N" and saved["inputs"]["method"] == "incircle"
    assert (tmp_path / "best_grasp.png").stat().st_size > 10_000


def test_progress_bar_ends_full(capsys):
    """The planner's bar ends at 100 % when it stops early with its grasps."""
    result = graspopt.plan(
        graspopt.load_hand("paper"), "box", use_vision=False, n_candidates=1000, progress=True
    )
    assert result
    last = capsys.readouterr().err.replace("\r", "\n").strip().splitlines()[-1]
    done = re.search(r"(\d+)/(\d+)", last)
    assert "100%" in last and done.group(1) == done.group(2) == str(result.stats["evaluated"])


def test_dataset_scheduler_that_is_not_an_address(tmp_path, capsys):
    """Before: "internal error (ValueError: missing port number ...)", exit 1."""
    pytest.importorskip("distributed")
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=(0.06, 0.05, 0.04)).export(tmp_path / "meshes" / "box.stl")
    argv = ["dataset", str(tmp_path / "meshes"), "--out", str(tmp_path / "out"), "--scheduler", "nonsense"]
    status, out, err = _main(capsys, *argv)
    assert (status, out) == (2, "") and err.count("\n") == 1
    assert err.startswith("graspopt: error: scheduler address 'nonsense': missing port number")


def test_dataset_guesses_millimetres_as_plan_does(tmp_path, capsys):
    """A box exported in millimetres (60 x 40 x 30) in a dataset folder: before, `dataset` planned a
    60 m box and found no grasp; now it reads it in mm as `plan` does, says so, and records it."""
    pytest.importorskip("distributed")
    pq = pytest.importorskip("pyarrow.parquet")
    (tmp_path / "meshes").mkdir()
    trimesh.creation.box(extents=(60.0, 40.0, 30.0)).export(tmp_path / "meshes" / "box_mm.stl")
    argv = ["dataset", str(tmp_path / "meshes"), "--out", str(tmp_path / "out"), "--workers", "1"]
    status, out, err = _main(capsys, *argv, "--no-vision", "--candidates", "1000", "--max-grasps", "1")
    assert status == 0, err
    note, summary_line = out.strip().splitlines()
    assert note.startswith("note: 1 of 1 meshes over 2 units across taken to be in millimetres")
    assert "box_mm.stl" in note and summary_line.startswith("graspopt dataset: 1 meshes")
    meta = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert meta["settings"]["units"] == "auto" and meta["millimetres"] == ["box_mm.stl"]
    assert meta["objects"]["box_mm.stl"]["scale"] == 1e-3 and meta["objects"]["box_mm.stl"]["grasps"] == 1
    (row,) = pq.read_table(tmp_path / "out" / "grasps.parquet").to_pylist()
    pose = np.reshape(row["object_pose"], (4, 4))
    local = (np.reshape(row["points"], (3, 3)) - pose[:3, 3]) @ pose[:3, :3]
    assert np.all(np.abs(local) <= np.array([0.03, 0.02, 0.015]) + 1e-9)  # on the 60 x 40 x 30 mm box


def test_dataset_calls_build_dataset(tmp_path, capsys, monkeypatch):
    """`graspopt dataset` hands its options to graspopt.dataset.build_dataset and reports the summary."""
    calls = []

    def build_dataset(mesh_dir, out_dir, settings, *, scheduler=None, workers=None, progress=True):
        calls.append((mesh_dir, out_dir, settings, scheduler, workers))
        return types.SimpleNamespace(
            meshes=3,
            planned=2,
            skipped=1,
            with_grasp=2,
            grasps=7,
            failed=["bad.obj"],
            millimetres=[],
            seconds=1.25,
            out_dir=out_dir,
        )

    fake = types.SimpleNamespace(DatasetSettings=lambda **kw: kw, build_dataset=build_dataset)
    (tmp_path / "meshes").mkdir()
    with monkeypatch.context() as patch:
        patch.setitem(sys.modules, "graspopt.dataset", fake)
        status, out, _ = _main(
            capsys,
            "dataset",
            str(tmp_path / "meshes"),
            "--out",
            str(tmp_path / "ds"),
            "--workers",
            "2",
            "--method",
            "socp",
            "--no-vision",
            "--max-grasps",
            "3",
        )
        assert status == 0
        ((mesh_dir, out_dir, settings, scheduler, workers),) = calls
        assert mesh_dir == tmp_path / "meshes"
        assert workers == 2 and scheduler is None and out_dir == tmp_path / "ds"
        assert (
            settings["method"] == "socp" and settings["use_vision"] is False and settings["max_grasps"] == 3
        )
        assert settings["units"] == "auto"
        assert "3 meshes" in out and "7 grasps" in out and "bad.obj" in out
        status, _, err = _main(capsys, "dataset", str(tmp_path / "none"), "--out", str(tmp_path / "ds"))
        assert status == 2 and err.strip() == f"graspopt: error: folder not found: {tmp_path / 'none'}"
    monkeypatch.setitem(sys.modules, "graspopt.dataset", None)
    status, _, err = _main(capsys, "dataset", str(tmp_path / "meshes"), "--out", str(tmp_path / "ds"))
    assert status == 1 and len(err.strip().splitlines()) == 1 and "graspopt.dataset" in err
