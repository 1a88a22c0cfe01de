"""The ``graspopt`` command: ``demo``, ``plan``, ``view``, ``dataset`` and ``objects``.

Exit status: 0 on success, 1 when no grasp was found (or a computation failed), 2 on bad input.
Every failure is one line on stderr, ``graspopt: error: ...``; ``--debug`` shows the traceback.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import re
import sys
import time
import traceback
import warnings
from pathlib import Path

import numpy as np

from .errors import GraspError, GraspoptError, MissingDependency, SolverError
from .units import MESH_UNITS, MM_GUESS_EXTENT

DEMO_OBJECT = "box"
DEMO_MASS = 0.1
DEMO_OUT = "graspopt-out"
# What `graspopt view` opens without a FILE: the plan `graspopt demo` writes.
_DEMO_PLAN = f"{DEMO_OUT}/plan.json"
HAND_CHOICES = ("paper", "allegro", "trifinger")
METHOD_CHOICES = ("incircle", "socp", "qp")
# What the SOCP's and QP's objective values measure.
_OBJECTIVES = {
    "max_margin": " N (the smallest friction margin, maximised)",
    "min_max_normal": " N (the largest normal force, minimised)",
    "min_torque_ratio": " (the largest |tau|/tau_max, minimised)",
    "max_intensity": " (the grasp intensity, maximised)",
    "min_norm": " (the size of the forces, minimised)",
}
# The non-grasping fingers that carry the cross-laser sensor (the others only stay out of the way).
_SENSING_FINGERS = ("eye", "laser")


class _Failure(Exception):
    """A CLI failure: one line and an exit status (1 no grasp or a failed computation, 2 bad input)."""

    def __init__(self, message: str, status: int = 2):
        super().__init__(message)
        self.status = status


# ---------------------------------------------------------------------------------------------
# Formatting.


def _mm(v) -> str:
    return "(" + ", ".join(f"{x * 1e3:7.2f}" for x in np.asarray(v)) + ")"


def _vec(v, fmt="6.3f") -> str:
    return "(" + ", ".join(f"{x:{fmt}}" for x in np.asarray(v)) + ")"


def _named(text, fingers) -> str:
    """``"contact 2"`` -> the finger's name (e.g. ``"finger3"``), in the library's constraint labels."""
    if text is None:
        return "unbounded"
    return re.sub(r"contact (\d+)", lambda m: fingers[int(m.group(1))], text)


def _bound(value, binding, fingers) -> str:
    if value is None or not math.isfinite(value):
        return "unbounded"
    return f"{value:.4g} N ({_named(binding, fingers)})"


def _header(command: str, setup: dict, hand, mesh) -> list[str]:
    extents = " x ".join(f"{e * 1e3:.0f}" for e in np.sort(mesh.extents)[::-1])
    sensing = [f for f in hand.sensors if f in _SENSING_FINGERS]
    idle = [f for f in hand.sensors if f not in _SENSING_FINGERS]
    sensors = f"; sensing fingers {', '.join(sensing)}" if sensing else ""
    sensors += f"; not grasping: {', '.join(idle)}" if idle else ""
    vision = "on (the cross-laser measures the normals)" if setup["use_vision"] else "off (mesh normals)"
    lines = [
        f"graspopt {command}: hand {hand.name} (grasping fingers {', '.join(hand.grasping_fingers[:3])}"
        f"{sensors})",
        f"  object {setup['object']}: {extents} mm, scale {setup['scale']:g}, "
        f"mass {setup['mass'] * 1e3:.4g} g, mu {setup['mu']:.2f}, gravity along -z of the hand frame",
        f"  method {setup['method']}, vision {vision}, seed {setup['seed']}",
    ]
    lines += [f"  note: {note}" for note in setup["notes"]]
    return lines


def _contact_lines(grasp, fingers) -> list[str]:
    c, m = grasp.contacts, grasp.metrics
    lines = [
        "Contacts of the best grasp (hand frame, mm) and their normals (into the object):",
        f"  {'finger':<10} {'point':<28} {'normal used':<26} {'true normal':<26} error",
    ]
    for i, name in enumerate(fingers):
        lines.append(
            f"  {name:<10} {_mm(c.points[i]):<28} {_vec(c.normals[i]):<26} "
            f"{_vec(grasp.true_normals[i]):<26} {m['normal_error_deg'][i]:5.2f} deg"
        )
    if grasp.measurements:
        ranges = ", ".join(
            f"{name} {mm.range * 1e3:.1f}" for name, mm in zip(fingers, grasp.measurements, strict=True)
        )
        lines.append(f"  sensor ranges (laser to surface, mm): {ranges}")
    return lines


def _method_lines(grasp, fingers) -> list[str]:
    """What the chosen method computed, in its own terms."""
    sol = grasp.solution
    ex = sol.extras
    if grasp.method == "incircle":
        iv = grasp.metrics["intensity_interval"]
        lines = [
            "The paper's incircle method:",
            f"  Grasp centre G (incentre of the normals' triangle): {_mm(ex['centre'])} mm",
            "  internal forces at unit grasp intensity (N):",
        ]
        lines += [f"    {name:<10} {_vec(ex['internal'][i])}" for i, name in enumerate(fingers)]
        lines += [
            "  grasp intensity g under the friction cones and joint-torque limits:",
            f"    g_min = {_bound(iv['lo'], iv['lo_binding'], fingers)}",
            f"    g_max = {_bound(iv['hi'], iv['hi_binding'], fingers)}",
            f"    chosen g = {grasp.intensity:.4g} N (the paper's rule: the largest, times a safety factor)",
        ]
        return lines
    if grasp.method == "socp":
        lines = [
            f"The friction-cone SOCP (objective {ex.get('objective_name')}, backend {ex.get('backend')}, "
            f"status {sol.status}):",
            f"  optimal objective {sol.objective:.4g}{_OBJECTIVES.get(ex.get('objective_name'), '')}, "
            f"solved in {sol.solve_time * 1e3:.2f} ms",
        ]
    else:
        lines = [
            f"The friction-pyramid QP ({ex.get('facets')} facets, backend {ex.get('backend')}, "
            f"objective {ex.get('objective_name')}, status {sol.status}):",
            f"  optimal objective {sol.objective:.4g}{_OBJECTIVES.get(ex.get('objective_name'), '')}, "
            f"solved in {sol.solve_time * 1e3:.2f} ms",
        ]
    if "min_internal_normal" in ex:
        lines.append(f"  smallest normal force of the internal part {ex['min_internal_normal']:.4g} N")
    if sol.intensity is not None:
        lines.append(f"  grasp intensity {sol.intensity:.4g}")
    ratio = sol.torque_ratio()
    if ratio is not None:
        lines.append(f"  worst joint-torque use {ratio:.1%}")
    return lines


def _force_lines(grasp, hand, fingers) -> list[str]:
    c, sol = grasp.contacts, grasp.solution
    margins = c.friction_margin(grasp.forces)
    normal = c.normal_forces(grasp.forces)
    lines = ["Fingertip forces (N), by the fingers on the object:"]
    for i, name in enumerate(fingers):
        lines.append(
            f"  {name:<10} {_vec(grasp.forces[i], '7.3f')}   normal {normal[i]:7.3f} N, "
            f"friction margin {margins[i]:.3f} N"
        )
    lines += [
        f"  equilibrium residual {sol.equilibrium_residual():.2e} N, "
        f"worst cone violation {sol.cone_violation():.2e} N",
        "",
        "Joint torques against limits (N m):",
    ]
    limits = hand.torque_limits
    owner = {int(j): f for f in (*hand.fingers, *hand.sensors) for j in hand.finger_dofs(f)}
    for idx in np.flatnonzero(np.abs(grasp.torques) > 0):
        use = (
            f"{abs(grasp.torques[idx]) / limits[idx] * 100:5.1f} %"
            if math.isfinite(limits[idx])
            else "no limit"
        )
        joint = f"{hand.joint_names[idx]} ({owner.get(int(idx), 'no finger')})"
        lines.append(f"  {joint:<30} {grasp.torques[idx]:8.4f} / {limits[idx]:.2f}   {use}")
    wm = grasp.metrics["weight_multiple"]
    lines += [
        "",
        f"Quality: torque margin {grasp.metrics['torque_margin']:.3f}, Ferrari-Canny epsilon "
        f"{grasp.metrics['ferrari_canny']:.4f}, holds {wm['min']:.2f} x its weight in the worst axis "
        "direction",
    ]
    return lines


def _socp_comparison(grasp, hand) -> list[str]:
    """The SOCP on the incircle grasp's contacts, beside the paper's rule."""
    from .problem import GraspProblem
    from .solvers import solve

    ic, sol = grasp.solution.extras, grasp.solution
    problem = GraspProblem(grasp.contacts, sol.problem.wrench, hand=hand, q=grasp.q)
    lines = ["The SOCP on the same contacts (exact cones, torque limits, all internal forces):"]
    runs = (
        ("max_intensity", {"reference": ic["internal"]}, "strongest grasp, g in the incircle's units"),
        ("min_max_normal", {}, "smallest largest normal force, N"),
        ("min_torque_ratio", {}, "smallest largest |tau|/tau_max"),
    )
    for objective, extra, meaning in runs:
        s = solve(problem, "socp", objective=objective, **extra)
        if s.feasible:
            lines.append(
                f"  {objective:<17} {s.objective:9.4g}  ({meaning}; worst torque ratio "
                f"{s.torque_ratio():.3f}, {s.solve_time * 1e6:.0f} us)"
            )
        else:
            lines.append(f"  {objective:<17} infeasible ({s.status})")
    iv = grasp.metrics["intensity_interval"]
    lines.append(
        f"  the paper's incircle rule: g_max = {iv['hi']:.4g} N along its one internal direction, "
        f"chose g = {grasp.intensity:.4g} N"
    )
    return lines


def _rejection_line(result) -> str | None:
    top = result.rejection_codes.most_common(5)
    if not top:
        return None
    return "Rejected candidates by reason: " + ", ".join(f"{code} {n}" for code, n in top)


def report(command: str, setup: dict, hand, mesh, result, elapsed: float) -> str:
    """The readable report of a plan: the inputs used, the best grasp, what its method computed."""
    grasp = result[0]
    fingers = hand.grasping_fingers[: grasp.contacts.n]
    lines = [
        *_header(command, setup, hand, mesh),
        f"{len(result)} grasp{'' if len(result) == 1 else 's'} from {result.stats['candidates']} candidate "
        f"triples in {elapsed:.2f} s",
        "",
    ]
    lines += [*_contact_lines(grasp, fingers), ""]
    lines += [*_method_lines(grasp, fingers), ""]
    lines += _force_lines(grasp, hand, fingers)
    if grasp.method == "incircle":
        lines += ["", *_socp_comparison(grasp, hand)]
    rejected = _rejection_line(result)
    if rejected:
        lines += ["", rejected]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# Inputs.


def _out_dir(path) -> Path:
    """The output folder, created now (before planning), or a failure naming the problem."""
    if not str(path).strip():
        raise _Failure("--out: the folder name is empty")
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise _Failure(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _Failure(f"--out {out}: cannot create the folder ({exc.strerror or exc})") from None
    if not os.access(out, os.W_OK):
        raise _Failure(f"--out {out}: the folder is not writable")
    return out


def _hand(args):
    from .hands import load_hand

    if str(args.hand).endswith(".urdf"):
        if not Path(args.hand).is_file():
            raise _Failure(f"file not found: {args.hand}")
        if args.fingers is None:
            raise _Failure(f"--hand {args.hand}: a URDF hand needs --fingers SPEC.toml naming its tip frames")
        if not Path(args.fingers).is_file():
            raise _Failure(f"file not found: {args.fingers}")
        return load_hand(args.hand, fingers=args.fingers), {"urdf": args.hand, "fingers": args.fingers}
    if args.fingers is not None:
        raise _Failure("--fingers goes with --hand PATH.urdf (the built-in hands have their own)")
    if args.hand not in HAND_CHOICES:
        raise _Failure(f"unknown hand {args.hand!r} (valid: {', '.join(HAND_CHOICES)}, or PATH.urdf)")
    return load_hand(args.hand), args.hand


def _check_object(name: str) -> None:
    from .objects import MESH_NAMES, OBJECT_NAMES, PRIMITIVE_NAMES

    if not name.strip():
        raise _Failure("--object: the name is empty (see `graspopt objects`, or give a mesh file)")
    if name in PRIMITIVE_NAMES or name in MESH_NAMES or name.startswith("random/"):
        return  # load_object checks the random objects' numbers
    if Path(name).is_dir():
        raise _Failure(f"--object {name}: a folder, not a mesh file (graspopt dataset plans a folder)")
    if Path(name).suffix or os.sep in name:
        if not Path(name).is_file():
            raise _Failure(f"file not found: {name}")
        return
    raise _Failure(f"unknown object {name!r} (valid: {', '.join(OBJECT_NAMES)}, or a mesh file)")


def _mesh(name: str, scale: float, units: str, notes: list):
    """The object at its planning scale: ``scale`` times the unit factor (``--units``)."""
    from .objects import load_object
    from .plan_file import scale_mesh
    from .units import mesh_scale

    _check_object(name)
    mesh = load_object(name)
    total, _, note = mesh_scale(mesh, scale, units)
    if note:
        notes.append(note)
    return scale_mesh(mesh, total), total


@contextlib.contextmanager
def _warnings_as_notes(notes: list):
    """The library's warnings inside as one line each in ``notes``, without repeats (the same warning
    about the mesh under two names, e.g. "mug: ..." and "mesh: ...", is one)."""

    def body(line):
        return line.split(": ", 2)[-1]

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        line = f"{w.category.__name__}: {str(w.message).splitlines()[0]}"
        if all(body(line) != body(note) for note in notes):
            notes.append(line)


def _setup(args, notes) -> tuple:
    hand, hand_input = _hand(args)
    with _warnings_as_notes(notes):
        mesh, scale = _mesh(args.object, args.scale, args.units, notes)
    use_vision = args.vision and {"eye", "laser"} <= set(hand.sensors)
    if args.vision and not use_vision:
        notes.append(f"vision off: hand {hand.name} has no 'eye' and 'laser' sensing fingers")
    setup = {
        "hand": hand_input,
        "object": args.object,
        "scale": scale,
        "units": args.units,
        "mass": args.mass,
        "mu": args.mu,
        "method": args.method,
        "seed": args.seed,
        "use_vision": use_vision,
        "n_candidates": args.candidates,
        "max_evaluations": args.evaluations,
        "notes": notes,
    }
    return hand, mesh, setup


def _run_plan(hand, mesh, setup, progress: bool):
    from .planner import plan

    with _warnings_as_notes(setup["notes"]):
        t0 = time.perf_counter()
        result = plan(
            hand,
            mesh,
            mass=setup["mass"],
            method=setup["method"],
            use_vision=setup["use_vision"],
            n_candidates=setup["n_candidates"],
            seed=setup["seed"],
            mu=setup["mu"],
            max_evaluations=setup["max_evaluations"],
            progress=progress,
        )
        elapsed = time.perf_counter() - t0
    setup["notes"] += [note for note in result.notes if note not in setup["notes"]]
    return result, elapsed


def _inputs(setup: dict) -> dict:
    return {k: v for k, v in setup.items() if k != "notes"}


def _save_outputs(out: Path, result, hand, mesh, setup, elapsed, picture: str) -> list[str]:
    from .plan_file import save_plan
    from .viz import save_grasp_png

    saved = save_plan(
        result, out / "plan.json", inputs=_inputs(setup), hand=hand, notes=setup["notes"], elapsed=elapsed
    )
    lines = [f"Grasp file: {saved}"]
    if result:
        best = result[0]
        png = save_grasp_png(
            out / picture,
            mesh=mesh.copy().apply_transform(best.object_pose),
            contacts=best.contacts,
            forces=best.forces,
            hand=hand,
            q=best.q,
        )
        lines.append(f"Picture of the best grasp: {png}")
    return lines


# ---------------------------------------------------------------------------------------------
# Commands.


def _view(hand, mesh, grasp, args) -> int:
    try:
        from .viewer import view
    except ImportError:
        raise _Failure(
            "the interactive viewer (graspopt.viewer) is not part of this installation", 1
        ) from None
    handle = view(
        hand,
        mesh,
        grasp,
        object_pose=None if grasp is None else grasp.object_pose,
        port=args.port,
        host=args.host,
        block=False,
    )
    timeout = args.timeout
    until = "Ctrl-C stops it" if timeout is None else f"it stops after {timeout:g} s, or on Ctrl-C"
    deadline = None if timeout is None else time.monotonic() + timeout
    # The URL is printed inside the try: a Ctrl-C that comes as soon as the page is read (before this
    # thread runs again) is still the ordinary way to stop.
    try:
        print(f"Viewer at {handle.url} ({until})", flush=True)
        while deadline is None or time.monotonic() < deadline:
            time.sleep(3600 if deadline is None else min(0.2, max(0.0, deadline - time.monotonic())))
    except KeyboardInterrupt:
        pass
    finally:
        handle.stop()
    return 0


def _demo(args) -> int:
    from .hands import load_hand
    from .objects import load_object

    out = _out_dir(args.out)
    hand = load_hand("paper")
    notes: list[str] = []
    with _warnings_as_notes(notes):
        mesh = load_object(DEMO_OBJECT)
    setup = {
        "hand": "paper",
        "object": DEMO_OBJECT,
        "scale": 1.0,
        "units": "m",
        "mass": DEMO_MASS,
        "mu": 0.6,
        "method": "incircle",
        "seed": args.seed,
        "use_vision": True,
        "n_candidates": 5000,
        "max_evaluations": 60,
        "notes": notes,
    }
    result, elapsed = _run_plan(hand, mesh, setup, progress=_show_progress(args))
    if not result:
        print("\n".join(_header("demo", setup, hand, mesh)))
        raise _Failure(f"no grasp found: {_named(result.reason, hand.grasping_fingers)}", 1)
    print(report("demo", setup, hand, mesh, result, elapsed))
    print("\n" + "\n".join(_save_outputs(out, result, hand, mesh, setup, elapsed, "demo_grasp.png")))
    print("\n" + _hold_report(hand, mesh, result[0], seed=args.seed))
    if args.view:
        return _view(hand, mesh, result[0], args)
    return 0


def _hold_report(hand, mesh, grasp, seed: int = 0) -> str:
    """Hold the best grasp in MuJoCo at the planned torques, and again below the friction minimum."""
    from .sim import simulate_hold
    from .vision import measure_posture

    held = simulate_hold(hand, mesh, grasp, mass=DEMO_MASS)
    lines = [
        "MuJoCo check (planned joint torques, elliptic Coulomb cones, 2 s under gravity):",
        f"  at the planned g = {grasp.intensity:.4g} N: {'HELD' if held.held else 'NOT HELD'}, "
        f"object moved {held.slip_mm:.3f} mm and turned {held.rotation_deg:.3f} deg",
    ]
    if held.stable and "eye" in hand.sensors:
        # Fig. 7: the sensing fingers scan the held object where the simulation left it.
        posture = measure_posture(hand, mesh, grasp, held.settled_pose, mass=DEMO_MASS, rng=seed)
        lines.append(f"  posture after the hold, measured by the sensing fingers: {posture.summary()}")
    sim_forces = np.asarray(held.contact_forces)
    if sim_forces.shape == grasp.forces.shape:
        error = np.linalg.norm(sim_forces - grasp.forces, axis=1) / np.linalg.norm(grasp.forces, axis=1)
        errors = ", ".join(f"{name} {e:.1%}" for name, e in zip(hand.grasping_fingers, error, strict=False))
        lines.append(f"  simulator contact forces against the planned ones: {errors}")
    g_min = grasp.metrics["intensity_interval"]["lo"]
    if g_min is not None and g_min > 0:
        weak = simulate_hold(hand, mesh, grasp, mass=DEMO_MASS, intensity=0.3 * g_min)
        lines.append(
            f"  at 0.3 g_min = {0.3 * g_min:.3g} N (below the friction minimum): "
            f"{'HELD' if weak.held else 'NOT HELD'}, object moved {weak.slip_mm:.1f} mm"
        )
    return "\n".join(lines)


def _show_progress(args) -> bool:
    return not getattr(args, "json", False) and not args.no_progress and sys.stderr.isatty()


def _plan(args) -> int:
    from .plan_file import plan_document

    out = None if args.out is None else _out_dir(args.out)
    hand, mesh, setup = _setup(args, [])
    result, elapsed = _run_plan(hand, mesh, setup, progress=_show_progress(args))
    if args.json:
        document = plan_document(
            result, inputs=_inputs(setup), hand=hand, notes=setup["notes"], elapsed=elapsed
        )
        print(json.dumps(document, indent=1, allow_nan=False))
    elif result:
        print(report("plan", setup, hand, mesh, result, elapsed))
    else:
        print("\n".join(_header("plan", setup, hand, mesh)))
    if out is not None:
        saved = _save_outputs(out, result, hand, mesh, setup, elapsed, "best_grasp.png")
        if not args.json:
            print("\n" + "\n".join(saved))
    if not result:
        reason = _named(result.reason, hand.grasping_fingers)
        raise _Failure(f"no grasp found: {reason}{_hint(result, setup)}", 1)
    return 0


def _hint(result, setup: dict) -> str:
    """What to try next, by the plan's verdict (:attr:`PlanResult.reason_code`)."""
    if result.reason_code in ("object_too_large", "object_too_small"):
        return f" (the mesh scaled by {setup['scale']:g}; if it is not in metres, give --units or --scale)"
    if result.reason_code == "no_force_grasp":
        return " (a lighter --mass or a higher --mu, or another --seed or more --evaluations)"
    if result.reason_code in ("all_rejected", "none_evaluated", "no_incircle_grasp", "no_candidate"):
        vision = ", --no-vision" if setup["use_vision"] else ""
        return f" (try another --seed, more --evaluations or --candidates{vision})"
    return ""


def _view_file(args) -> int:
    from .plan_file import load_plan

    if args.file == _DEMO_PLAN and not Path(_DEMO_PLAN).is_file():
        raise _Failure(
            f"no FILE given and there is no {_DEMO_PLAN} here: run `graspopt demo` (it writes one) or "
            "`graspopt plan --object NAME --out DIR`, then `graspopt view DIR/plan.json`"
        )
    plan_file = load_plan(args.file)
    result = plan_file.result
    if not result:
        raise _Failure(f"{args.file} holds no grasp ({result.reason})", 1)
    if not 0 <= args.grasp < len(result):
        raise _Failure(f"--grasp {args.grasp}: {args.file} holds grasps 0 to {len(result) - 1}")
    notes: list[str] = []
    try:
        with _warnings_as_notes(notes):
            mesh = plan_file.load_mesh()
    except GraspError as exc:  # the mesh it was planned on moved, or was deleted
        raise _Failure(f"{args.file}: {exc}") from None
    for note in notes:
        print(f"note: {note}")
    return _view(plan_file.load_hand(), mesh, result[args.grasp], args)


def _dataset(args) -> int:
    try:
        from .dataset import DatasetSettings, build_dataset
    except ImportError:
        raise _Failure("grasp datasets (graspopt.dataset) are not part of this installation", 1) from None
    mesh_dir = Path(args.mesh_dir)
    if mesh_dir.is_file():
        raise _Failure(f"{mesh_dir}: a file, not a folder of meshes (graspopt plan --object FILE plans one)")
    if not mesh_dir.is_dir():
        raise _Failure(f"folder not found: {mesh_dir}")
    out = _out_dir(args.out)
    settings = DatasetSettings(
        hand=args.hand,
        method=args.method,
        mass=args.mass,
        mu=args.mu,
        use_vision=args.vision,
        seed=args.seed,
        scale=args.scale,
        units=args.units,
        max_grasps=args.max_grasps,
        n_candidates=args.candidates,
    )
    summary = build_dataset(
        mesh_dir, out, settings, scheduler=args.scheduler, workers=args.workers, progress=_show_progress(args)
    )
    if args.units == "auto" and summary.millimetres:
        mm = summary.millimetres
        listed = ", ".join(mm[:5]) + (f" and {len(mm) - 5} more" if len(mm) > 5 else "")
        print(
            f"note: {len(mm)} of {summary.meshes} meshes over {MM_GUESS_EXTENT:g} units across taken to be "
            f"in millimetres (scale x 0.001): {listed}; --units m keeps metres"
        )
    failed = f", {len(summary.failed)} failed ({', '.join(summary.failed)})" if summary.failed else ""
    print(
        f"graspopt dataset: {summary.meshes} meshes ({summary.planned} planned now, {summary.skipped} done "
        f"before): {summary.with_grasp} with a grasp, {summary.grasps} grasps{failed}, in "
        f"{summary.seconds:.1f} s -> {summary.out_dir}"
    )
    if summary.with_grasp == 0:
        raise _Failure(f"no grasp found for any of the {summary.meshes} meshes in {mesh_dir}", 1)
    return 0


def _objects(args) -> int:
    from ._optional import require
    from .objects import MESH_NAMES, PRIMITIVE_NAMES

    try:
        require("pybullet_data", "data", "the library's meshes")
        meshes = "installed"
    except MissingDependency as missing:  # listed all the same, with the extra that installs them
        meshes = f"need the {missing.extra} extra: pip install 'graspopt[{missing.extra}]'"
    print("Primitives (hand-sized, 50-70 mm): " + ", ".join(PRIMITIVE_NAMES))
    print(f"Meshes from pybullet_data ({meshes}): " + ", ".join(MESH_NAMES))
    print(f"Random objects ({meshes}): random/000 ... random/999 (about 9 cm)")
    print("Or any mesh file trimesh reads (.obj, .stl, .ply, ...) or a URDF naming one.")
    return 0


# ---------------------------------------------------------------------------------------------
# Arguments.


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (the usage is one ``--help`` away)."""

    def error(self, message):
        if message.endswith("required: command"):
            message = f"give a command: {', '.join(_COMMANDS)} (see {self.prog} --help)"
        self.exit(2, f"{self.prog}: error: {message}\n")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown on every option that has one (not on flags, nor twice)."""

    def _get_help_string(self, action):
        help_ = action.help or ""
        if action.default is None or isinstance(action.default, bool) or "(default" in help_:
            return help_
        return super()._get_help_string(action)


def _number(kind, low, inclusive=True, what=""):
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{text!r} is not {'an integer' if kind is int else 'a number'}"
            ) from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number")
        if not (value >= low if inclusive else value > low):
            raise argparse.ArgumentTypeError(f"{text} must be {'>=' if inclusive else '>'} {low}{what}")
        return value

    return parse


_SEED = _number(int, 0, what=" (a random seed)")


def _port(text):
    port = _number(int, 0, what=" (a TCP port)")(text)
    if port > 65535:
        raise argparse.ArgumentTypeError(f"{text} must be <= 65535 (a TCP port)")
    return port


def _planning_options() -> argparse.ArgumentParser:
    """The options `plan` and `dataset` share: the force method, the load, friction, budgets."""
    opts = argparse.ArgumentParser(add_help=False)
    opts.add_argument("--method", default="incircle", choices=METHOD_CHOICES, help="force method")
    opts.add_argument("--mass", type=_number(float, 0, False), default=0.1, help="object mass, kg")
    opts.add_argument("--mu", type=_number(float, 0, False), default=0.6, help="friction coefficient")
    opts.add_argument("--scale", type=_number(float, 0, False), default=1.0, help="scale factor of the mesh")
    opts.add_argument(
        "--units",
        choices=MESH_UNITS,
        default="auto",
        help="the mesh file's length unit (--scale applies after it); auto takes a mesh over "
        f"{MM_GUESS_EXTENT:g} m across to be in mm",
    )
    opts.add_argument("--seed", type=_SEED, default=0, help="seed of every random choice")
    opts.add_argument(
        "--candidates", type=_number(int, 1), default=5000, help="candidate contact triples drawn"
    )
    opts.add_argument(
        "--no-vision",
        dest="vision",
        action="store_false",
        help="use the mesh normals instead of the simulated cross-laser sensor",
    )
    opts.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (it is shown only when stderr is a terminal)",
    )
    return opts


def _add_commands(sub, fmt, common) -> None:
    view_opts = argparse.ArgumentParser(add_help=False)
    view_opts.add_argument("--port", type=_port, default=8080, help="viewer port (0 picks a free one)")
    view_opts.add_argument("--host", default="127.0.0.1", help="viewer host address")
    view_opts.add_argument(
        "--timeout",
        type=_number(float, 0, False),
        default=None,
        metavar="SECONDS",
        help="stop the viewer after this long (default: serve until Ctrl-C)",
    )
    planning = _planning_options()

    demo = sub.add_parser(
        "demo",
        help="plan a grasp of a box on the paper's hand and print a report",
        formatter_class=fmt,
        parents=[common, view_opts],
    )
    demo.add_argument("--out", default=DEMO_OUT, help="folder for plan.json and the picture")
    demo.add_argument("--seed", type=_SEED, default=0, help="seed of every random choice")
    demo.add_argument("--view", action="store_true", help="open the best grasp in the interactive viewer")
    demo.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar (it is shown only when stderr is a terminal)",
    )

    p = sub.add_parser(
        "plan", help="plan grasps of an object", formatter_class=fmt, parents=[common, planning]
    )
    p.add_argument("--object", required=True, help="an object name (see `graspopt objects`) or a mesh file")
    p.add_argument("--hand", default="paper", help=f"{' | '.join(HAND_CHOICES)} | PATH.urdf (with --fingers)")
    p.add_argument(
        "--fingers",
        default=None,
        metavar="SPEC.toml",
        help="finger spec of a URDF hand: tip frames, radius, torque limits, sensors",
    )
    p.add_argument(
        "--evaluations", type=_number(int, 1), default=60, help="candidates fully evaluated at most"
    )
    p.add_argument("--json", action="store_true", help="print the plan as JSON (schema graspopt.plan/1)")
    p.add_argument(
        "--out",
        default=None,
        help="folder for plan.json (schema graspopt.plan/1) and a picture (default: none, nothing written)",
    )

    v = sub.add_parser(
        "view",
        help="open a grasp file in the interactive viewer",
        formatter_class=fmt,
        parents=[common, view_opts],
    )
    v.add_argument(
        "file",
        nargs="?",
        default=_DEMO_PLAN,
        help=f"a plan.json written by `graspopt plan --out` (default: {_DEMO_PLAN}, the demo's)",
    )
    v.add_argument("--grasp", type=_number(int, 0), default=0, help="which grasp of the file (0 is the best)")

    d = sub.add_parser(
        "dataset",
        help="plan every mesh of a folder on a Dask cluster into a grasp table",
        formatter_class=fmt,
        parents=[common, planning],
    )
    d.add_argument("mesh_dir", help="a folder of mesh files (searched recursively)")
    d.add_argument(
        "--out", required=True, help="folder for grasps.parquet and summary.json (a rerun resumes)"
    )
    d.add_argument(
        "--scheduler", default=None, help="address of a running Dask scheduler (default: a local cluster)"
    )
    d.add_argument(
        "--workers", type=_number(int, 1), default=None, help="local cluster size (default: one per CPU)"
    )
    d.add_argument("--hand", default="paper", choices=HAND_CHOICES, help="the hand")
    d.add_argument("--max-grasps", type=_number(int, 1), default=5, help="grasps kept per mesh")

    sub.add_parser("objects", help="list the object library's names", formatter_class=fmt, parents=[common])


def _parser() -> argparse.ArgumentParser:
    from . import __version__

    fmt = _Help
    common = argparse.ArgumentParser(add_help=False)
    # SUPPRESS: a subcommand's unset flag must not undo `graspopt --debug plan ...`.
    common.add_argument(
        "--debug", action="store_true", default=argparse.SUPPRESS, help="show the traceback of a failure"
    )
    parser = _Parser(
        prog="graspopt",
        description="Grasp planning for multifingered hands.",
        formatter_class=fmt,
        parents=[common],
    )
    parser.add_argument("--version", action="version", version=f"graspopt {__version__}")
    _add_commands(parser.add_subparsers(dest="command", required=True, parser_class=_Parser), fmt, common)
    return parser


_COMMANDS = {"demo": _demo, "plan": _plan, "view": _view_file, "dataset": _dataset, "objects": _objects}


def main(argv=None) -> int:
    """Run the ``graspopt`` command; returns the exit status."""
    args = _parser().parse_args(argv)
    try:
        return _COMMANDS[args.command](args)
    except KeyboardInterrupt:
        print("graspopt: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # every failure ends in one line; --debug shows where
        if getattr(args, "debug", False):
            traceback.print_exc()
        status, message = _status(exc)
        print(f"graspopt: error: {message}", file=sys.stderr)
        return status


def _status(exc: Exception) -> tuple[int, str]:
    """Exit status and one-line message of a failure."""
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if isinstance(exc, _Failure):
        return exc.status, first
    if isinstance(exc, SolverError):
        return 1, f"solver failure: {first}"
    if isinstance(exc, (GraspError, GraspoptError)):
        return 2, first
    if isinstance(exc, FileNotFoundError):
        return 2, f"file not found: {exc.filename}"
    if isinstance(exc, OSError):
        return 2, f"{exc.filename}: {exc.strerror}" if exc.filename else first
    return 1, f"internal error ({type(exc).__name__}: {first}); rerun with --debug for the traceback"


if __name__ == "__main__":
    sys.exit(main())
