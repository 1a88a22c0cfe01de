r"""Pictures of a grasp: the object, the contacts, their friction cones and forces, and the hand.

Everything is drawn in the contacts' (the hand's) frame, converted to millimetres for the axes.
Matplotlib is imported only inside the functions, and no global backend is set: figures are
standalone :class:`matplotlib.figure.Figure` objects rendered by the Agg canvas, so the module works
headless and leaves an interactive session's backend alone. To draw into an interactive window,
pass ``ax`` from ``plt.figure().add_subplot(projection="3d")``.

What is drawn
-------------
* the object mesh as shaded, translucent triangles (vertex-clustered down to ``max_faces``);
* each contact point ``p_i``;
* its friction cone, half-angle :math:`\operatorname{atan}\mu_i`, drawn as a wireframe with its
  apex at ``p_i`` and opening along :math:`-a_i`, on the finger's side of the surface. The cone of
  admissible finger forces is around :math:`+a_i` (into the object); the drawn cone is the set of
  lines of action of those forces on the finger's side, where it is not hidden by the object;
* each force ``f_i`` as an arrow whose head is at ``p_i``: the finger pushing on the object;
* the grasp centre ``G``;
* the hand as a stick figure from Pinocchio's forward kinematics: a segment from each joint's
  parent joint origin to its own, a segment from each fingertip frame's joint to the frame, and a
  sphere of the fingertip radius around each fingertip frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .contacts import Contacts
from .errors import GraspError

__all__ = ["decimate", "hand_skeleton", "plot_grasp", "save_grasp_png"]

_MM = 1000.0  # metres -> millimetres on the axes
_CONE_EDGES = 12  # generator lines per drawn cone
_HAND_COLOUR = "tab:purple"


def decimate(vertices, faces, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex-clustering decimation to at most ``max_faces`` triangles, for drawing.

    Vertices are snapped to a cubic grid, each cell's vertices merged into their mean, and the
    triangles that collapse or repeat are dropped; the grid coarsens until few enough remain.
    Unlike keeping a subset of faces this leaves no holes in a closed surface.

    Parameters
    ----------
    vertices : (V, 3) float
    faces : (F, 3) int
    max_faces : int

    Returns
    -------
    vertices : (V', 3) float
    faces : (F', 3) int
        ``F' <= max_faces``.
    """
    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=int)
    if len(f) <= max_faces:
        return v, f
    extent = float(np.ptp(v, axis=0).max())
    # a closed surface of F triangles has about F/2 vertices spread over its area: start near the
    # cell size that gives max_faces and coarsen geometrically
    cells = np.sqrt(max_faces / 2.0)
    while True:
        key = np.floor((v - v.min(axis=0)) / (extent / cells)).astype(np.int64)
        _, cluster, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        cluster = cluster.ravel()
        merged = np.zeros((len(counts), 3))
        np.add.at(merged, cluster, v)
        merged /= counts[:, None]
        g = cluster[f]
        keep = (g[:, 0] != g[:, 1]) & (g[:, 1] != g[:, 2]) & (g[:, 0] != g[:, 2])
        g = np.unique(g[keep], axis=0)
        if len(g) <= max_faces:
            return merged, g
        cells *= 0.8


def hand_skeleton(model, q, tip_frames=()) -> tuple[np.ndarray, np.ndarray]:
    """Segments of a Pinocchio model's stick figure at ``q``, and its tip frames' positions.

    Parameters
    ----------
    model : pinocchio.Model
    q : (nq,) float
    tip_frames : sequence of str
        Frame names (fingertips) to place; each also adds a segment from its parent joint.

    Returns
    -------
    segments : (k, 2, 3) float
        Start and end of each segment, metres: parent joint origin -> joint origin for every joint,
        then joint origin -> tip frame.
    tips : (len(tip_frames), 3) float
    """
    import pinocchio as pin

    qv = np.asarray(q, dtype=float)
    if qv.shape != (model.nq,) or not np.isfinite(qv).all():
        raise GraspError(f"q must be a finite ({model.nq},) vector for this hand, got shape {qv.shape}")
    data = model.createData()
    pin.forwardKinematics(model, data, qv)
    pin.updateFramePlacements(model, data)
    joints = [data.oMi[j].translation.copy() for j in range(model.njoints)]
    segments = [(joints[model.parents[j]], joints[j]) for j in range(1, model.njoints)]
    tips = []
    for name in tip_frames:
        if not model.existFrame(name):
            raise GraspError(f"tip frame {name!r} is not a frame of the hand's model")
        frame_id = model.getFrameId(name)
        tip = data.oMf[frame_id].translation.copy()
        segments.append((joints[model.frames[frame_id].parentJoint], tip))
        tips.append(tip)
    return np.array(segments).reshape(-1, 2, 3), np.array(tips).reshape(-1, 3)


def _hand_model_and_tips(hand):
    import pinocchio as pin

    if isinstance(hand, pin.Model):
        return hand, [], []
    model = getattr(hand, "model", None)
    if not isinstance(model, pin.Model):
        raise GraspError(f"hand must be a graspopt.Hand or a pinocchio.Model, got {type(hand).__name__}")
    fingers = getattr(hand, "fingers", {}) or {}
    specs = list(fingers.values())
    return model, [s.tip_frame for s in specs], [float(s.tip_radius) for s in specs]


def _positive(value, name: str) -> float:
    x = float(value)
    if not (np.isfinite(x) and x > 0):
        raise GraspError(f"{name} must be finite and > 0, got {value!r}")
    return x


def _validate(mesh, contacts, forces, centre, hand, q):
    if mesh is not None and not (hasattr(mesh, "vertices") and hasattr(mesh, "faces")):
        raise GraspError(f"mesh must be a trimesh.Trimesh, got {type(mesh).__name__}")
    if contacts is not None and not isinstance(contacts, Contacts):
        raise GraspError(f"contacts must be a graspopt.Contacts, got {type(contacts).__name__}")
    f = None
    if forces is not None:
        if contacts is None:
            raise GraspError("forces were given without contacts to apply them at")
        f = np.asarray(forces, dtype=float)
        if f.shape != (contacts.n, 3):
            raise GraspError(f"forces must have shape ({contacts.n}, 3), one per contact, got {f.shape}")
        if not np.isfinite(f).all():
            raise GraspError("forces contains a non-finite value")
    c = None
    if centre is not None:
        c = np.asarray(centre, dtype=float)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise GraspError(f"centre must be a finite (3,) point, got {np.asarray(centre).tolist()}")
    if (hand is None) != (q is None):
        raise GraspError("hand and q must be given together")
    return f, c


def _scene_points(mesh, contacts, skeleton, centre) -> np.ndarray:
    parts = []
    if mesh is not None and len(mesh.vertices):
        parts.append(np.asarray(mesh.bounds, dtype=float))
    if contacts is not None:
        parts.append(contacts.points)
    if skeleton is not None:
        parts.append(skeleton.reshape(-1, 3))
    if centre is not None:
        parts.append(centre[None])
    return np.vstack(parts) if parts else np.zeros((1, 3))


def _draw_mesh(ax, mesh, max_faces: int) -> None:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    v, f = decimate(mesh.vertices, mesh.faces, max_faces)
    if not len(f):
        return
    tri = v[f] * _MM
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    light = np.array([0.4, -0.5, 0.77])
    shade = 0.45 + 0.55 * np.clip(normals @ (light / np.linalg.norm(light)), 0.0, 1.0)
    colours = np.c_[0.55 * shade, 0.65 * shade, 0.85 * shade, np.full(len(shade), 0.45)]
    ax.add_collection3d(Poly3DCollection(tri, facecolors=colours, edgecolors="none"))


def _draw_cones(ax, contacts: Contacts, length: float) -> None:
    from .contacts import tangent_basis

    u, v = tangent_basis(contacts.normals).transpose(1, 0, 2)
    t = np.linspace(0.0, 2 * np.pi, 49)
    spokes = np.linspace(0.0, 2 * np.pi, _CONE_EDGES, endpoint=False)
    for i in range(contacts.n):
        p, a, mu = contacts.points[i], contacts.normals[i], contacts.mu[i]
        centre = p - length * a  # the finger's side
        rim = centre + length * mu * (np.outer(np.cos(t), u[i]) + np.outer(np.sin(t), v[i]))
        ax.plot(*(rim * _MM).T, color="tab:orange", lw=0.8)
        for s in spokes:
            end = centre + length * mu * (np.cos(s) * u[i] + np.sin(s) * v[i])
            ax.plot(*(np.array([p, end]) * _MM).T, color="tab:orange", lw=0.6, alpha=0.8)


def _draw_sphere(ax, centre, radius, colour) -> None:
    s, t = np.meshgrid(np.linspace(0, np.pi, 9), np.linspace(0, 2 * np.pi, 13))
    xyz = [np.sin(s) * np.cos(t), np.sin(s) * np.sin(t), np.cos(s)]
    ax.plot_wireframe(*[(centre[k] + radius * xyz[k]) * _MM for k in range(3)], color=colour, lw=0.5)


def plot_grasp(
    mesh=None,
    contacts: Contacts | None = None,
    forces=None,
    centre=None,
    hand=None,
    q=None,
    *,
    ax=None,
    cone_length: float | None = None,
    force_scale: float | None = None,
    max_faces: int = 3000,
    title: str | None = None,
):
    """Draw a grasp in 3-D.

    Parameters
    ----------
    mesh : trimesh.Trimesh, optional
        The object, already placed in the contacts' frame.
    contacts : Contacts, optional
        Points and inward normals; cones use their ``mu``.
    forces : (n, 3) float, optional
        Forces by the fingers on the object, newtons; needs ``contacts``.
    centre : (3,) float, optional
        The grasp centre ``G``.
    hand : graspopt.Hand or pinocchio.Model, optional
        Drawn as a stick figure at ``q``; a Hand's ``fingers`` add fingertip spheres of each
        finger's ``tip_radius`` around its ``tip_frame``.
    q : (nq,) float, optional
        The hand's configuration; required with ``hand``.
    ax : mpl_toolkits.mplot3d.Axes3D, optional
        Axes to draw in; a new standalone figure (Agg canvas) when omitted.
    cone_length : float, optional
        Axial length of the drawn cones, metres; default a fifth of the scene's size.
    force_scale : float, optional
        Metres of arrow per newton; default such that the largest force is a quarter of the scene.
    max_faces : int
        The mesh is decimated to at most this many triangles (drawing is slow beyond a few thousand).
    title : str, optional
        Default: a summary of what is drawn.

    Returns
    -------
    mpl_toolkits.mplot3d.Axes3D
        The axes; ``ax.figure`` is the figure.

    Raises
    ------
    GraspError
        On a wrong type or shape (forces not one per contact, q not of the hand's size, ...).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    f, g = _validate(mesh, contacts, forces, centre, hand, q)
    if not isinstance(max_faces, (int, np.integer)) or max_faces < 1:
        raise GraspError(f"max_faces must be a positive integer, got {max_faces!r}")
    skeleton = tips = None
    tip_radii: list[float] = []
    if hand is not None:
        model, tip_frames, tip_radii = _hand_model_and_tips(hand)
        skeleton, tips = hand_skeleton(model, q, tip_frames)
    scene = _scene_points(mesh, contacts, skeleton, g)
    size = max(float(np.ptp(scene, axis=0).max()), 1e-3)
    if cone_length is None:
        cone_length = 0.2 * size
    cone_length = _positive(cone_length, "cone_length")
    if f is not None:
        largest = float(np.linalg.norm(f, axis=1).max())
        if force_scale is None:
            force_scale = 0.25 * size / largest if largest > 0 else 1.0
        force_scale = _positive(force_scale, "force_scale")
    # the cones and arrows stick out of the object: keep them in view
    if contacts is not None:
        scene = np.vstack([scene, contacts.points - cone_length * contacts.normals])
    if f is not None:
        scene = np.vstack([scene, contacts.points - force_scale * f])
    lo, hi = scene.min(axis=0), scene.max(axis=0)
    size = max(float((hi - lo).max()), 1e-3)
    if ax is None:
        fig = Figure(figsize=(8, 6))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(projection="3d")

    if mesh is not None:
        _draw_mesh(ax, mesh, int(max_faces))
    if contacts is not None:
        _draw_cones(ax, contacts, cone_length)
        ax.scatter(*(contacts.points * _MM).T, color="tab:red", s=25, depthshade=False, label="contacts")
    if f is not None:
        tail = (contacts.points - force_scale * f) * _MM
        vec = force_scale * f * _MM
        ax.quiver(*tail.T, *vec.T, color="tab:green", arrow_length_ratio=0.3, lw=2.0, label="forces")
    if g is not None:
        ax.scatter(*(g * _MM), color="black", marker="x", s=50, depthshade=False, label="G")
    if skeleton is not None:
        for start, end in skeleton:
            ax.plot(*(np.array([start, end]) * _MM).T, color=_HAND_COLOUR, lw=2.0, marker="o", ms=2.5)
        for tip, radius in zip(tips, tip_radii, strict=True):
            _draw_sphere(ax, tip, radius, _HAND_COLOUR)

    # equal aspect: a cube around the scene
    mid, half = (lo + hi) / 2 * _MM, 0.6 * size * _MM
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    if title is None:
        drawn = [
            name
            for name, item in (("object", mesh), ("contacts", contacts), ("forces", f), ("hand", hand))
            if item is not None
        ]
        title = "grasp: " + (", ".join(drawn) if drawn else "empty")
    ax.set_title(title)
    if contacts is not None or g is not None:
        ax.legend(loc="upper left", fontsize="small")
    return ax


def save_grasp_png(path, *, width: int = 1000, height: int = 800, dpi: int = 100, **kwargs) -> Path:
    """Draw a grasp with :func:`plot_grasp` and write it as a PNG with the Agg renderer.

    Parameters
    ----------
    path : str or Path
        Output file; its folder must exist.
    width, height : int
        Image size in pixels.
    dpi : int
    **kwargs
        Passed to :func:`plot_grasp` (``mesh``, ``contacts``, ``forces``, ``centre``, ``hand``, ``q``,
        ``cone_length``, ``force_scale``, ``max_faces``, ``title``).

    Returns
    -------
    Path
        The file written.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    for name, value in (("width", width), ("height", height), ("dpi", dpi)):
        if not isinstance(value, (int, np.integer)) or value < 1:
            raise GraspError(f"{name} must be a positive integer, got {value!r}")
    if "ax" in kwargs:
        raise GraspError("save_grasp_png makes its own figure: do not pass ax")
    out = Path(path)
    if not out.parent.is_dir():
        raise GraspError(f"path: folder {str(out.parent)!r} does not exist")
    fig = Figure(figsize=(width / dpi, height / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    plot_grasp(ax=fig.add_subplot(projection="3d"), **kwargs)
    fig.savefig(out, format="png", dpi=dpi)
    return out
