"""Object library: hand-sized trimesh primitives and real meshes shipped with ``pybullet_data``.

Every object is a :class:`trimesh.Trimesh` in metres, expressed in its own object frame. By default
the frame origin is the centre of mass (the bounding-box centre for a mesh that does not enclose a
volume), so an object pose ``T`` (4, 4) places the centre of mass at ``T[:3, 3]``.

Names
-----
``"box"``, ``"cylinder"``, ``"sphere"``, ``"capsule"``, ``"cone"``
    trimesh primitives with hand-sized defaults (50-70 mm); their keyword arguments change the size.
``"duck"``, ``"bunny"``, ``"teddy"``, ``"mug"``
    real meshes from ``pybullet_data`` at the scale their URDF gives (the bunny has no URDF: 0.04).
``"random/NNN"``
    the random objects ``random_urdfs/000`` ... ``999`` at their URDF scale (about 9 cm). The project's
    own tests and benchmarks use 000-499.
any path
    a mesh file trimesh can read (``.obj``, ``.stl``, ``.ply``, ...).

The pip package ``pybullet`` (optional extra ``graspopt[data]``) provides ``pybullet_data``; it is
imported only when a real mesh is asked for.

Truth normals follow the package convention, pointing INTO the object: :func:`true_normal` is the
analytic normal on the sphere, cylinder and capsule primitives and, on any other mesh, the inward
normal of the face closest to the point.
"""

from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET

import numpy as np

from ._optional import require
from ._validate import as_count, as_float_array
from .errors import GraspError

PRIMITIVE_NAMES = ("box", "cylinder", "sphere", "capsule", "cone")
MESH_NAMES = ("duck", "bunny", "teddy", "mug")
RANDOM_COUNT = 1000

#: Valid object names; ``"random/NNN"`` stands for any of ``random/000`` ... ``random/999``.
OBJECT_NAMES = (*PRIMITIVE_NAMES, *MESH_NAMES, "random/NNN")

# Hand-sized defaults, metres.
_PRIMITIVE_DEFAULTS = {
    "box": {"extents": (0.06, 0.05, 0.04)},
    "cylinder": {"radius": 0.03, "height": 0.07, "sections": 256},
    "sphere": {"radius": 0.03, "subdivisions": 4},
    "capsule": {"radius": 0.025, "height": 0.03, "count": (64, 64)},
    "cone": {"radius": 0.03, "height": 0.06, "sections": 128},
}

# name -> (URDF or mesh file inside pybullet_data, default scale when no URDF gives one)
_MESH_FILES = {
    "duck": ("duck_vhacd.urdf", None),
    "bunny": ("bunny.obj", 0.04),
    "teddy": ("teddy_vhacd.urdf", None),
    "mug": ("objects/mug.urdf", None),
}

_MESH_KWARGS = ("scale", "center")
# Budgets on the primitives' resolution: an icosphere has 20 * 4^k faces (7: 327,680).
_MAX_SUBDIVISIONS = 7
_MAX_SECTIONS = 4096


def _pybullet_data_path() -> str:
    pybullet_data = require("pybullet_data", "data", "real meshes (the pip package pybullet's data)")
    return pybullet_data.getDataPath()


def _urdf_mesh(urdf_path: str) -> tuple[str, np.ndarray]:
    """Mesh file and (3,) scale of the first visual mesh in a URDF."""
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError as exc:
        raise GraspError(f"URDF {urdf_path!r} is not valid XML: {exc}") from None
    node = root.find(".//visual/geometry/mesh")
    if node is None:
        node = root.find(".//mesh")
    if node is None or "filename" not in node.attrib:
        raise GraspError(f"URDF {urdf_path!r} has no <mesh filename=...> element")
    try:
        scale = np.array([float(s) for s in node.attrib.get("scale", "1 1 1").split()], dtype=float)
    except ValueError:
        raise GraspError(f"URDF {urdf_path!r}: mesh scale {node.attrib['scale']!r} is not numbers") from None
    if scale.size not in (1, 3) or not (np.isfinite(scale) & (scale > 0)).all():
        raise GraspError(f"URDF {urdf_path!r}: mesh scale {scale.tolist()} must be 1 or 3 numbers > 0")
    if scale.size == 1:
        scale = np.repeat(scale, 3)
    # The mesh must lie in the URDF's folder (or below it): a filename such as "../../x" or
    # "/etc/shadow" would otherwise open any file on disk.
    folder = os.path.realpath(os.path.dirname(urdf_path))
    path = os.path.realpath(os.path.join(folder, node.attrib["filename"]))
    if os.path.commonpath([folder, path]) != folder:
        raise GraspError(
            f"URDF {urdf_path!r}: mesh filename {node.attrib['filename']!r} points outside "
            f"the URDF's folder {folder!r}"
        )
    return path, scale


def _read_mesh(path: str):
    import trimesh

    if not os.path.isfile(path):
        raise GraspError(f"mesh file {path!r} does not exist; valid object names: {', '.join(OBJECT_NAMES)}")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise GraspError(f"trimesh cannot read {path!r}: {exc}") from exc
    if not isinstance(mesh, trimesh.Trimesh):
        raise GraspError(f"{path!r} holds no triangle mesh")
    if len(mesh.faces) == 0:  # trimesh reads a text or garbage .stl/.obj as an empty mesh
        raise GraspError(f"trimesh read no triangles from {path!r}: not a mesh file, or an empty mesh")
    # OBJ files split vertices along texture seams; merging them recovers the closed surface.
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    return trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, process=True)


def _primitive(name: str, params: dict):
    import trimesh

    if name == "box":
        extents = as_float_array(params["extents"], "extents")
        if extents.shape != (3,):
            raise GraspError(f"box extents must have shape (3,), got {extents.shape}")
        _check_positive("extents", extents)
        return trimesh.creation.box(extents=extents), {"kind": "box", "extents": extents.tolist()}
    if name == "sphere":
        radius = _check_positive("radius", params["radius"])
        subdivisions = as_count(params["subdivisions"], "subdivisions", high=_MAX_SUBDIVISIONS)
        mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
        return mesh, {"kind": "sphere", "radius": radius}
    if name == "cylinder":
        radius = _check_positive("radius", params["radius"])
        height = _check_positive("height", params["height"])
        sections = as_count(params["sections"], "sections", low=3, high=_MAX_SECTIONS)
        mesh = trimesh.creation.cylinder(radius=radius, height=height, sections=sections)
        return mesh, {"kind": "cylinder", "radius": radius, "height": height}
    if name == "capsule":
        radius = _check_positive("radius", params["radius"])
        height = _check_positive("height", params["height"])
        # trimesh's height is the distance between the two hemisphere centres, at z = -+height/2.
        count = params["count"]
        if not (isinstance(count, (tuple, list)) and len(count) == 2):
            raise GraspError(f"count must be two integers (around, along), got {count!r}")
        count = [as_count(k, f"count[{i}]", low=3, high=_MAX_SECTIONS) for i, k in enumerate(count)]
        mesh = trimesh.creation.capsule(height=height, radius=radius, count=count)
        return mesh, {"kind": "capsule", "radius": radius, "height": height}
    radius = _check_positive("radius", params["radius"])
    height = _check_positive("height", params["height"])
    sections = as_count(params["sections"], "sections", low=3, high=_MAX_SECTIONS)
    mesh = trimesh.creation.cone(radius=radius, height=height, sections=sections)
    return mesh, {"kind": "cone", "radius": radius, "height": height}


def _check_positive(field: str, value) -> float | np.ndarray:
    arr = as_float_array(value, field)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise GraspError(f"{field} must be positive and finite, got {arr.tolist()}")
    return float(arr) if arr.ndim == 0 else arr


def _resolve_mesh_path(name: str) -> tuple[str, np.ndarray | None]:
    """Mesh file and URDF scale (None when the file carries no scale) for a non-primitive name."""
    if name in _MESH_FILES:
        rel, default_scale = _MESH_FILES[name]
        path = os.path.join(_pybullet_data_path(), rel)
        if path.endswith(".urdf"):
            return _urdf_mesh(path)
        return path, np.full(3, default_scale)
    if name.startswith("random/"):
        index = name.split("/", 1)[1]
        if not (index.isdigit() and len(index) == 3 and int(index) < RANDOM_COUNT):
            raise GraspError(f"random object name must be 'random/000' ... 'random/999', got {name!r}")
        return _urdf_mesh(os.path.join(_pybullet_data_path(), "random_urdfs", index, f"{index}.urdf"))
    path_like = os.path.splitext(name)[1] != "" or os.sep in name
    if path_like and not os.path.exists(name):
        raise GraspError(f"mesh file not found: {name}")
    if not path_like:
        raise GraspError(
            f"unknown object {name!r}; valid names: {', '.join(OBJECT_NAMES)} or a mesh file path"
        )
    if name.endswith(".urdf"):
        return _urdf_mesh(name)
    return name, None


def load_object(name: str, **kwargs):
    """Load an object mesh by name, in metres, in its object frame.

    Parameters
    ----------
    name : str
        One of :data:`OBJECT_NAMES` (``"random/NNN"`` with ``NNN`` in 000-999) or a mesh/URDF file path.
    **kwargs
        Primitives take their size: ``box(extents)``, ``sphere(radius, subdivisions)``,
        ``cylinder(radius, height, sections)``, ``capsule(radius, height, count)``,
        ``cone(radius, height, sections)``. Every object takes ``center`` (bool, default True: move
        the centre of mass to the origin); meshes also take ``scale`` (float or (3,), overriding the
        URDF's scale).

    Returns
    -------
    trimesh.Trimesh
        The mesh; ``mesh.metadata["graspopt"]`` records the name and, for primitives, the analytic
        shape used by :func:`true_normal`.

    Raises
    ------
    GraspError
        Unknown name or keyword, missing ``pybullet``, unreadable or empty mesh.

    Warns
    -----
    UserWarning
        When the mesh is not watertight: inside and outside, hence normal directions, may be ambiguous.
    """
    if not isinstance(name, str):
        raise GraspError(f"object name must be a string, got {type(name).__name__}")
    center = bool(kwargs.pop("center", True))
    if name in PRIMITIVE_NAMES:
        params = dict(_PRIMITIVE_DEFAULTS[name])
        unknown = set(kwargs) - set(params)
        if unknown:
            raise GraspError(
                f"{name}: unknown keyword(s) {sorted(unknown)}; valid: {sorted([*params, 'center'])}"
            )
        params.update(kwargs)
        mesh, shape = _primitive(name, params)
    else:
        unknown = set(kwargs) - set(_MESH_KWARGS)
        if unknown:
            raise GraspError(f"{name}: unknown keyword(s) {sorted(unknown)}; valid: {list(_MESH_KWARGS)}")
        path, scale = _resolve_mesh_path(name)
        mesh = _read_mesh(path)
        if "scale" in kwargs:
            scale = as_float_array(kwargs["scale"], "scale")
            if scale.shape not in ((), (1,), (3,)):
                raise GraspError(f"scale must be a float or (3,) floats, got shape {scale.shape}")
            scale = np.broadcast_to(_check_positive("scale", scale), (3,)).copy()
        if scale is not None:
            mesh.apply_transform(np.diag([*scale, 1.0]))
        shape = {"kind": "mesh", "path": path}
    check_mesh(mesh, name)
    if center and shape["kind"] not in ("sphere", "cylinder", "capsule", "box"):
        origin = mesh.center_mass if mesh.is_volume else mesh.bounds.mean(axis=0)
        mesh.apply_translation(-origin)
    mesh.metadata["graspopt"] = {"name": name, **shape}
    return mesh


def check_mesh(mesh, name: str = "mesh") -> None:
    """Raise :class:`GraspError` on an empty mesh, warn when it is not watertight."""
    if not (hasattr(mesh, "faces") and hasattr(mesh, "vertices")):
        raise GraspError(f"{name} must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if len(mesh.faces) == 0 or len(mesh.vertices) == 0:
        raise GraspError(f"{name}: the mesh is empty (no faces)")
    if not np.all(np.isfinite(mesh.vertices)):
        raise GraspError(f"{name}: the mesh has non-finite vertices")
    if not mesh.is_watertight:
        warnings.warn(
            f"{name}: the mesh is not watertight; inside/outside and so normal directions may be ambiguous",
            UserWarning,
            stacklevel=3,
        )


def true_normal(mesh, points, pose=None) -> np.ndarray:
    """Truth surface normals at points on an object, pointing INTO the object.

    Analytic on the primitives ``sphere`` (``-p/|p|``), ``cylinder`` (radial on the side, axial on
    the caps) and ``capsule`` (towards the closest point of its axis segment); on any other mesh the
    inward normal of the closest face, ``-n_face``.

    Parameters
    ----------
    mesh : trimesh.Trimesh
        The object in its own frame (as returned by :func:`load_object`).
    points : (n, 3) or (3,) float
        Points on the surface, in the frame where the object has pose ``pose``.
    pose : (4, 4) float, optional
        Object pose in the points' frame; identity by default.

    Returns
    -------
    (n, 3) or (3,) float
        Unit inward normals in the points' frame.
    """
    pts = np.asarray(points, dtype=float)
    single = pts.ndim == 1
    pts = np.atleast_2d(pts)
    if pts.shape[1] != 3 or not np.all(np.isfinite(pts)):
        raise GraspError(f"points must be finite with shape (n, 3), got {np.shape(points)}")
    T = np.eye(4) if pose is None else np.asarray(pose, dtype=float)
    if T.shape != (4, 4):
        raise GraspError(f"pose must have shape (4, 4), got {T.shape}")
    R, t = T[:3, :3], T[:3, 3]
    local = (pts - t) @ R
    shape = mesh.metadata.get("graspopt", {})
    kind = shape.get("kind")
    if kind == "sphere":
        outward = local
    elif kind == "capsule":
        half = 0.5 * shape["height"]
        axis_point = np.zeros_like(local)
        axis_point[:, 2] = np.clip(local[:, 2], -half, half)
        outward = local - axis_point
    elif kind == "cylinder":
        radial = local.copy()
        radial[:, 2] = 0.0
        side_gap = np.abs(np.linalg.norm(radial, axis=1) - shape["radius"])
        cap_gap = np.abs(np.abs(local[:, 2]) - 0.5 * shape["height"])
        cap = np.zeros_like(local)
        cap[:, 2] = np.sign(local[:, 2])
        outward = np.where((cap_gap < side_gap)[:, None], cap, radial)
    else:
        _, _, faces = mesh.nearest.on_surface(local)
        outward = mesh.face_normals[faces]
    inward = -outward / np.linalg.norm(outward, axis=1, keepdims=True)
    out = inward @ R.T
    return out[0] if single else out
