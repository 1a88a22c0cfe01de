r"""Multifingered hands as Pinocchio models: fingertips, contact Jacobians, joint torques.

Conventions (see ``docs/conventions.md``)
-----------------------------------------
* The hand base frame is the world frame. The palm normal is ``+z``, the fingers rise along
  ``+z`` and the object is held above the palm. Gravity is Pinocchio's default, ``-9.81`` m/s^2
  along ``-z`` of the hand frame (a hand held palm up); change ``hand.model.gravity`` for another
  hand orientation.
* A finger ends in a spherical fingertip of radius ``rho`` whose centre is the finger's tip
  frame. Touching the object at ``r_i`` with inward normal ``a_i``, the tip centre is at
  ``r_i - rho * a_i``.
* ``f_i`` is the force BY finger ``i`` ON the object. The torques that hold the hand still while
  it pushes are

  .. math:: \tau = g(q) + \sum_i J_i(q, p_i)^T f_i,

  with :math:`J_i` the ``(3, nv)`` world-aligned linear Jacobian of the point ``p_i`` fixed on
  finger ``i``'s fingertip link and :math:`g(q)` Pinocchio's generalized gravity.

:class:`Hand` holds the model, its validation, the cached kinematics, the Jacobians and the
statics. The hands the package ships are built by :mod:`graspopt.hands` (:func:`graspopt.load_hand`),
inverse kinematics is :mod:`graspopt.ik` and the grasp-intensity rule :mod:`graspopt.intensity`.

Queries cache the kinematics of the last ``q`` (and the contact Jacobians of the last points) in
private Pinocchio workspaces, so ``contact_jacobians`` then ``joint_torques`` at the same ``q``
run forward kinematics once; the Jacobians returned are read-only views of that cache.
``contact_statics`` returns both in one call, the hot path of a force-distribution problem.
"""

from __future__ import annotations

import copy
import functools
import math
import threading
import warnings
import weakref
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._validate import as_flag, as_float_array, as_real
from .errors import GraspError, GraspoptDeprecationWarning

__all__ = ["FingerSpec", "Hand"]


@dataclass(frozen=True)
class FingerSpec:
    """A finger: its joints, its fingertip frame and the fingertip radius.

    Attributes
    ----------
    name : str
        Finger name, e.g. ``"finger1"``.
    joints : tuple of str
        The joints that move the fingertip, base to tip.
    tip_frame : str
        Frame at the fingertip-sphere centre (or the sensor's frame for a sensor finger).
    tip_radius : float
        Fingertip radius ``rho`` in metres (0 for a point finger or a sensor).
    """

    name: str
    joints: tuple[str, ...]
    tip_frame: str
    tip_radius: float = 0.0


def _pin():
    import pinocchio as pin

    return pin


_F64 = np.dtype(np.float64)


def _as_se3(placement):
    """A ``pin.SE3`` from an SE3 or a ``(4, 4)`` homogeneous matrix."""
    pin = _pin()
    if isinstance(placement, pin.SE3):
        return placement
    T = np.asarray(placement, dtype=float)
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise GraspError(f"a base placement must be a pin.SE3 or a finite (4, 4) matrix, got shape {T.shape}")
    return pin.SE3(T[:3, :3], T[:3, 3])


def _combined_urdf(path: Path, placements: Sequence) -> str:
    """URDF text with copies of ``path``'s robot welded to a new root link ``hand_base``.

    Copy ``k`` is placed at ``placements[k]``; with several copies, its links and joints are
    renamed with the prefix ``f{k}_``.
    """
    pin = _pin()
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise GraspError(f"failed to load URDF {path}: {exc}") from None
    links = [el for el in root if el.tag == "link"]
    joints = [el for el in root if el.tag == "joint"]
    children = {j.find("child").get("link") for j in joints}
    roots = [lk.get("name") for lk in links if lk.get("name") not in children]
    if len(roots) != 1:
        raise GraspError(f"failed to load URDF {path}: expected one root link, found {roots}")
    out = ET.Element("robot", name=root.get("name", "hand"))
    out.extend(copy.deepcopy(el) for el in root if el.tag == "material")
    ET.SubElement(out, "link", name="hand_base")
    for k, placement in enumerate(placements):
        prefix = f"f{k}_" if len(placements) > 1 else ""
        for el in links:
            new = copy.deepcopy(el)
            new.set("name", prefix + el.get("name"))
            out.append(new)
        for el in joints:
            new = copy.deepcopy(el)
            new.set("name", prefix + el.get("name"))
            for tag in ("parent", "child"):
                new.find(tag).set("link", prefix + el.find(tag).get("link"))
            mimic = new.find("mimic")
            if mimic is not None:
                mimic.set("joint", prefix + mimic.get("joint"))
            out.append(new)
        M = _as_se3(placement)
        mount = ET.SubElement(out, "joint", name=f"{prefix}mount", type="fixed")
        ET.SubElement(mount, "parent", link="hand_base")
        ET.SubElement(mount, "child", link=prefix + roots[0])
        rpy = pin.rpy.matrixToRpy(M.rotation)
        ET.SubElement(
            mount,
            "origin",
            xyz=" ".join(map(repr, M.translation.tolist())),
            rpy=" ".join(map(repr, rpy.tolist())),
        )
    return ET.tostring(out, encoding="unicode")


def _point_operator_basis(n: int) -> np.ndarray:
    r"""``(3n + 1, 18n)`` basis of the point-Jacobian operators of ``n`` fingers.

    The operator :math:`A(p) = [I, -[p_i]_\times]` of finger ``i`` maps its link's spatial velocity
    (linear at the world origin; angular) to the velocity of the point ``p_i``. It is affine in
    ``p``: with ``x = (p.ravel(), 1)``, ``A = (x @ basis).reshape(3n, 6)``, where
    :math:`[p]_\times[a, b] = \sum_c \epsilon_{acb} p_c`.
    """
    A = np.zeros((3 * n + 1, 3 * n * 6))
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    for i in range(n):
        for a_ in range(3):
            A[3 * n, (3 * i + a_) * 6 + a_] = 1.0
        for a_, c_, b_ in zip(*np.nonzero(eps), strict=True):
            A[3 * i + c_, (3 * i + a_) * 6 + 3 + b_] = -eps[a_, c_, b_]
    return A


# Slack on the joint limits in :meth:`Hand.check_q` (rounding in IK and in the caller's arithmetic).
_LIMIT_TOL = 1e-9


def _valid(names) -> str:
    return ", ".join(sorted(names))


def _workspace_query(method):
    """Run ``method`` holding the hand's lock: the private Pinocchio workspace, its cache keys and
    its scratch buffers serve every call, so two threads must not interleave in them. A query that
    raises drops the cached kinematics: they may be of a ``q`` whose check was still to come."""

    @functools.wraps(method)
    def locked(self, *args, **kwargs):
        with self._lock:
            try:
                return method(self, *args, **kwargs)
            except BaseException:
                self._invalidate()
                raise

    return locked


class Hand:
    """A multifingered hand: a Pinocchio model, its grasping fingers and sensor fingers.

    Build one with :meth:`from_urdf` or :func:`graspopt.load_hand`. Every query takes a
    configuration ``q`` and caches the kinematics of the last one, so a sequence of queries at the
    same ``q`` (fingertips, contact Jacobians, torques) runs forward kinematics once.

    Thread safety: one hand may be shared by threads. The queries that use the private workspace
    hold the hand's lock while they run (Pinocchio keeps the GIL during them anyway), so each
    returns bitwise what a sequential run returns. The public ``data`` is not guarded: a thread
    that needs a Pinocchio workspace of its own makes one with ``hand.model.createData()``.

    (Over 300 lines: the model's validation, its cached kinematics and the statics share one
    private Pinocchio workspace and its cache keys, so they stay one class; IK, the hand builders
    and the intensity rule have left it (their deprecated aliases stay), and a third of what
    remains is docstrings.)

    Attributes
    ----------
    name : str
    model : pinocchio.Model
    data : pinocchio.Data
        A workspace for callers (e.g. geometry placements); the hand keeps its own private ones.
    collision_model, visual_model : pinocchio.GeometryModel or None
    urdf_path : pathlib.Path
    grasping_fingers : tuple of str
        Grasping finger names, in contact order.
    fingers : dict of str to FingerSpec
        The grasping fingers.
    sensors : dict of str to FingerSpec
        The non-grasping fingers (for the paper hand ``"eye"`` and ``"laser"``).
    nq, nv : int
    joint_names : tuple of str
        One name per velocity dof, in ``v`` order.
    torque_limits : (nv,) float
        Joint torque limits in N m (``inf`` where the URDF gives none). Writable.
    lower, upper : (nq,) float
        Joint position limits.
    """

    def __init__(
        self,
        model,
        collision_model,
        visual_model,
        urdf_path,
        fingers,
        sensors=(),
        name=None,
        torque_limits=None,
    ):
        pin = _pin()
        self.model = model
        self.data = model.createData()
        # Private workspaces: the kinematics cache must not see what callers do with self.data.
        self._data = model.createData()
        self._gravity_data = model.createData()
        self.collision_model = collision_model
        self.visual_model = visual_model
        self.urdf_path = Path(urdf_path)
        self.name = name if name is not None else model.name
        self.nq, self.nv = model.nq, model.nv
        joint_ids = range(1, model.njoints)
        bad = [model.names[j] for j in joint_ids if model.joints[j].nq != model.joints[j].nv]
        if bad or self.nq != self.nv:
            raise GraspError(f"only 1-dof joints with nq == nv are supported; these are not: {bad}")
        names = [""] * self.nv
        for j in joint_ids:
            names[model.joints[j].idx_v] = model.names[j]
        self.joint_names = tuple(names)
        # Frame ids by name, first of a name first (as model.getFrameId): looked up on every query.
        self._frame_ids: dict[str, int] = {}
        for i, frame in enumerate(model.frames):
            self._frame_ids.setdefault(frame.name, i)
        self.lower = np.array(model.lowerPositionLimit, dtype=float)
        self.upper = np.array(model.upperPositionLimit, dtype=float)
        crossed = ~(self.lower <= self.upper)
        if crossed.any():
            k = int(np.flatnonzero(crossed)[0])
            raise GraspError(
                f"joint {names[k]!r}: lower position limit {self.lower[k]} is not <= upper "
                f"{self.upper[k]} (check the URDF's <limit lower= upper=>)"
            )
        if torque_limits is None:
            limits = np.array(model.effortLimit, dtype=float)
            limits[~(limits > 0)] = math.inf
        else:
            limits = self._torque_limit_vector(torque_limits)
        self.torque_limits = limits

        try:
            fingers, sensors = tuple(fingers), tuple(sensors)
        except TypeError:
            raise GraspError(f"fingers and sensors must be sequences of FingerSpec: {fingers!r}") from None
        for spec in fingers + sensors:
            if not isinstance(spec, FingerSpec):
                raise GraspError(f"fingers and sensors must hold graspopt.FingerSpec entries, got {spec!r}")
        if not fingers:
            raise GraspError("a hand needs at least one grasping finger")
        seen = [f.name for f in fingers + sensors]
        if len(set(seen)) != len(seen):
            raise GraspError(f"finger names must be unique, got {seen}")
        self.fingers = {f.name: f for f in fingers}
        self.sensors = {f.name: f for f in sensors}
        self.grasping_fingers = tuple(self.fingers)
        self._dofs = {f.name: self._check_spec(f) for f in fingers + sensors}
        self._tip_ids = [model.getFrameId(f.tip_frame) for f in fingers]
        finger_dofs = [self._dofs[f.name] for f in fingers]
        self._grasping_dofs = np.unique(np.concatenate(finger_dofs))
        if self._grasping_dofs.size != sum(d.size for d in finger_dofs):
            # IK solves the fingers as independent chains.
            raise GraspError(f"grasping fingers must not share joints: {[f.joints for f in fingers]}")
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        n = len(fingers)
        # Rows 3i..3i+2 keep the columns of the joints that move finger i's fingertip link.
        mask = np.zeros((3 * n, self.nv))
        for i, frame_id in enumerate(self._tip_ids):
            support = [model.joints[j].idx_v for j in model.supports[model.frames[frame_id].parentJoint][1:]]
            mask[3 * i : 3 * i + 3, support] = 1.0
        self._support_mask = mask
        # ndarray methods (x.dot) skip NumPy's dispatch layer: a microsecond per call here.
        self._A = _point_operator_basis(n)
        self._point_row = np.ones(3 * n + 1)  # x = (p.ravel(), 1), refilled per call
        self._point_operator = np.empty((3 * n, 6))  # A(p), written through its flat view
        self._point_operator_flat = self._point_operator.reshape(-1)
        self._points_shape = (n, 3)
        self._finger_rows = [slice(3 * i, 3 * i + 3) for i in range(n)]
        self._ones = np.ones(3 * n * self.nv)
        self._q_shape = (self.nq,)
        # Bound Pinocchio functions for the hot path.
        self._joint_jacobians = pin.computeJointJacobians
        self._gravity = pin.computeGeneralizedGravity
        self._q_key = None  # q.tobytes() of the configuration self._data holds
        # data.J, a view that computeJointJacobians refills: column k is joint k's spatial
        # velocity in the world frame (linear part at the world origin).
        self._J = self._data.J
        self._tips = None  # (n, 3) tip centres there, computed on demand
        self._jac_key = None  # points.tobytes() of the cached contact Jacobians
        self._jac = None  # (3n, nv) stacked contact Jacobians at (q, points)
        self._lock = threading.RLock()  # held by every query of the workspace above

    # ---------------------------------------------------------------- construction
    @classmethod
    def from_urdf(
        cls,
        path,
        fingers: Sequence[FingerSpec],
        sensors: Sequence[FingerSpec] = (),
        name=None,
        package_dirs=None,
        base_placements=None,
        torque_limits=None,
    ) -> Hand:
        """Load a hand from a URDF file with Pinocchio.

        Parameters
        ----------
        path : str or Path
            The URDF file.
        fingers : sequence of FingerSpec
            The grasping fingers, in contact order.
        sensors : sequence of FingerSpec
            Non-grasping fingers (cameras, emitters), addressable by name.
        name : str, optional
            Hand name; the URDF robot name by default.
        package_dirs : str or sequence of str, optional
            Where ``package://`` mesh paths resolve.
        base_placements : sequence of pin.SE3 or (4, 4) float, optional
            Weld copies of the URDF's robot to a new root ``hand_base`` (the hand frame) at these
            placements. With more than one copy, copy ``k``'s links and joints get the prefix
            ``f{k}_`` (TriFinger: three ``finger_edu`` copies). By default the URDF's root link is
            the hand frame.
        torque_limits : (nv,) float or mapping of joint name to float, optional
            Replace the URDF ``effort`` limits (all joints, or those named).

        Raises
        ------
        GraspError
            If the URDF fails to load (the message names the path) or a finger names an unknown
            joint or frame (the message lists the valid names).
        """
        pin = _pin()
        if not isinstance(path, (str, Path)):
            raise GraspError(f"path must be a URDF file path, got {type(path).__name__}")
        path = Path(path)
        dirs = (
            []
            if package_dirs is None
            else [str(package_dirs)]
            if isinstance(package_dirs, (str, Path))
            else [str(d) for d in package_dirs]
        )
        try:
            if base_placements is None:
                model, collision, visual = pin.buildModelsFromUrdf(str(path), package_dirs=dirs)
            else:
                placements = list(base_placements)
                if not placements:
                    raise GraspError("base_placements must hold at least one placement")
                xml = _combined_urdf(path, placements)
                model = pin.buildModelFromXML(xml)
                collision = pin.buildGeomFromUrdfString(
                    model, xml, pin.GeometryType.COLLISION, package_dirs=dirs
                )
                visual = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.VISUAL, package_dirs=dirs)
        except GraspError:
            raise
        except Exception as exc:  # Pinocchio raises ValueError/RuntimeError/OSError variously
            raise GraspError(f"failed to load URDF {path}: {exc}") from None
        return cls(model, collision, visual, path, fingers, sensors, name, torque_limits)

    def _torque_limit_vector(self, torque_limits) -> np.ndarray:
        limits = np.array(self.model.effortLimit, dtype=float)
        limits[~(limits > 0)] = math.inf
        if isinstance(torque_limits, Mapping):
            for joint, value in torque_limits.items():
                if joint not in self.joint_names:
                    raise GraspError(
                        f"unknown joint {joint!r} in torque_limits; valid: {_valid(self.joint_names)}"
                    )
                value = as_real(value, f"torque_limits[{joint!r}]", allow_inf=True)
                limits[self.joint_names.index(joint)] = value
        else:
            given = as_float_array(torque_limits, "torque_limits")
            if given.shape not in ((), (self.nv,)):
                raise GraspError(f"torque_limits must be a float, ({self.nv},) or a mapping: {given.shape}")
            limits = np.broadcast_to(given, (self.nv,)).copy()
        if not (limits > 0).all():
            k = int(np.flatnonzero(~(limits > 0))[0])
            raise GraspError(f"torque limit of joint {self.joint_names[k]!r} must be > 0, got {limits[k]}")
        return limits

    def _frame_id(self, frame: str) -> int:
        frame_id = self._frame_ids.get(frame) if isinstance(frame, str) else None
        if frame_id is None:
            raise GraspError(
                f"unknown frame {frame!r}; valid frames: {_valid(f.name for f in self.model.frames)}"
            )
        return frame_id

    def _check_spec(self, spec: FingerSpec) -> np.ndarray:
        """The v-indices of ``spec``'s joints, after checking they move its tip frame."""
        model = self.model
        if not isinstance(spec, FingerSpec):
            raise GraspError(f"fingers must be FingerSpec, got {type(spec).__name__}")
        if not (isinstance(spec.tip_radius, (int, float)) and 0.0 <= spec.tip_radius < math.inf):
            raise GraspError(
                f"finger {spec.name!r}: tip_radius must be finite and >= 0, got {spec.tip_radius!r}"
            )
        frame_id = self._frame_id(spec.tip_frame)
        support = set(model.supports[model.frames[frame_id].parentJoint])
        dofs = []
        for joint in spec.joints:
            if joint not in self.joint_names:
                raise GraspError(
                    f"finger {spec.name!r}: unknown joint {joint!r}; valid joints: {_valid(self.joint_names)}"
                )
            jid = model.getJointId(joint)
            if jid not in support:
                raise GraspError(
                    f"finger {spec.name!r}: joint {joint!r} does not move frame {spec.tip_frame!r}"
                )
            dofs.append(model.joints[jid].idx_v)
        if not dofs:
            raise GraspError(f"finger {spec.name!r} has no joints")
        return np.array(dofs, dtype=int)

    # ---------------------------------------------------------------- configuration
    def neutral(self) -> np.ndarray:
        """An open pose within the joint limits, ``(nq,) float``.

        Zero angles clipped into the limits, unless the hand was given its own (see
        :func:`load_hand`).
        """
        q = getattr(self, "_neutral", None)
        if q is None:
            q = np.clip(np.zeros(self.nq), self.lower, self.upper)
        return q.copy()

    def set_neutral(self, q) -> None:
        """Set the pose :meth:`neutral` returns (checked against the limits)."""
        self._neutral = self.check_q(q, within_limits=True, name="neutral q")

    def check_q(self, q, within_limits: bool = False, name: str = "q") -> np.ndarray:
        """Validate a configuration: a finite ``(nq,) float`` array (a copy).

        With ``within_limits``, also inside ``[lower, upper]`` (to ``1e-9`` rad): a grasp's
        statics at a pose the joints cannot take describe no real grasp.
        """
        q = self._q_array(q).copy()
        if as_flag(within_limits, "within_limits"):
            outside = (q < self.lower - _LIMIT_TOL) | (q > self.upper + _LIMIT_TOL)
            if outside.any():
                k = int(np.flatnonzero(outside)[0])
                raise GraspError(
                    f"{name}[{k}] ({self.joint_names[k]}) = {q[k]} is outside its joint limits "
                    f"[{self.lower[k]}, {self.upper[k]}]"
                )
        return q

    def _q_array(self, q) -> np.ndarray:
        """``q`` as a finite ``(nq,)`` float array, not copied when it already is one."""
        if type(q) is np.ndarray and q.dtype is _F64 and q.shape == self._q_shape:
            # Bytes equal to the cached configuration's were validated already.
            if q.tobytes() == self._q_key or math.isfinite(q.dot(q)):
                return q
        try:
            arr = as_float_array(q, "q").reshape(-1) if np.ndim(q) <= 1 else None
        except (TypeError, ValueError) as exc:
            raise GraspError(f"q must be an ({self.nq},) array of numbers: {exc}") from None
        if arr is None or arr.shape != (self.nq,):
            raise GraspError(f"q must have shape ({self.nq},), got {np.shape(q)}")
        if not np.isfinite(arr).all():
            k = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise GraspError(f"q[{k}] ({self.joint_names[k]}) is not finite: {arr[k]}")
        return arr

    @property
    def grasping_dofs(self) -> np.ndarray:
        """The v-indices of every grasping finger's joints, sorted, ``(k,) int``."""
        return self._grasping_dofs.copy()

    def finger_dofs(self, name: str) -> np.ndarray:
        """The v-indices of a finger's (or sensor's) joints, ``(k,) int``."""
        if not isinstance(name, str) or name not in self._dofs:
            raise GraspError(f"unknown finger {name!r}; valid: {_valid(self._dofs)}")
        return self._dofs[name].copy()

    # ---------------------------------------------------------------- kinematics
    def _update(self, q, checked: bool = True) -> np.ndarray:
        """Forward kinematics and joint Jacobians at ``q`` unless the private workspace holds them.

        Returns ``q`` as a float array. With ``checked=False`` a float array of the right shape
        is not tested for finiteness: the caller checks its (non-finite) result instead, one
        reduction for all its inputs, and calls :meth:`_diagnose` when it fails.
        """
        if type(q) is np.ndarray and q.dtype is _F64 and q.shape == self._q_shape:
            key = q.tobytes()
            if key == self._q_key:
                return q
            if checked and not math.isfinite(q.dot(q)):
                q = self._q_array(q)
        else:
            q = self._q_array(q)
            key = q.tobytes()
        self._joint_jacobians(self.model, self._data, q)
        self._tips = self._jac_key = None
        self._q_key = key
        return q

    def _diagnose(self, what: str, q, **arrays) -> None:
        """Raise the error that explains a non-finite ``what``: a bad input, else an overflow."""
        self._invalidate()
        self._q_array(q)
        for name, value in arrays.items():
            self.check_points(value, name)
        raise GraspError(f"{what} overflowed: inputs too large")

    def _invalidate(self) -> None:
        """Forget the cached kinematics (after the private workspace was used at another q)."""
        self._q_key = self._jac_key = self._tips = None

    def _tip_centres(self) -> np.ndarray:
        if self._tips is None:
            update, model, data = _pin().updateFramePlacement, self.model, self._data
            self._tips = np.array([update(model, data, f).translation for f in self._tip_ids])
        return self._tips

    @_workspace_query
    def fingertip_positions(self, q) -> np.ndarray:
        """Tip-sphere centres of the grasping fingers, ``(n_fingers, 3) float``, in finger order."""
        self._update(q)
        return self._tip_centres().copy()

    @_workspace_query
    def frame_pose(self, q, frame: str) -> np.ndarray:
        """Placement of ``frame`` in the hand frame, ``(4, 4) float``."""
        frame_id = self._frame_id(frame)
        self._update(q)
        return _pin().updateFramePlacement(self.model, self._data, frame_id).homogeneous

    @_workspace_query
    def frame_jacobian(self, q, frame: str) -> np.ndarray:
        """Jacobian of ``frame``'s origin, ``(6, nv) float`` (linear; angular), world-aligned axes."""
        frame_id = self._frame_id(frame)
        self._update(q)
        return _pin().getFrameJacobian(self.model, self._data, frame_id, self._lwa)

    def check_points(self, points, name: str = "points") -> np.ndarray:
        """Validate one row per grasping finger: ``points`` as a finite ``(n_fingers, 3) float``
        array, the input itself (not a copy) when it already is one. ``name`` is for the message."""
        n = len(self._tip_ids)
        if type(points) is np.ndarray and points.dtype is _F64 and points.shape == (n, 3):
            flat = points.ravel()
            if math.isfinite(flat.dot(flat)):
                return points
        try:
            p = as_float_array(points, name)
        except (TypeError, ValueError) as exc:
            raise GraspError(f"{name} must be an ({n}, 3) array of numbers: {exc}") from None
        if p.shape != (n, 3):
            raise GraspError(
                f"{name} must have shape ({n}, 3) (one row per grasping finger "
                f"{self.grasping_fingers}), got {p.shape}"
            )
        if not np.isfinite(p).all():
            i = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
            raise GraspError(f"{name}[{i}] is not finite: {p[i].tolist()}")
        return p

    def _contact_jacobian_stack(self, q, points, checked: bool = True) -> np.ndarray:
        """Read-only ``(3n, nv)`` stacked contact Jacobians at ``points`` and the q of the last
        :meth:`_update` (``q`` only for error messages), cached.

        With ``checked=False`` the caller checks a result computed from them (a NaN or inf in q
        or points reaches every entry of its finger's rows, the masked ones included) and calls
        :meth:`_diagnose`, which drops the cache, when that fails.
        """
        p = points
        if not (type(p) is np.ndarray and p.dtype is _F64 and p.shape == self._points_shape):
            p = self.check_points(points)
        key = p.tobytes()
        if key != self._jac_key:
            x = self._point_row
            x[:-1] = p.ravel()
            x.dot(self._A, out=self._point_operator_flat)
            jac = self._point_operator.dot(self._J)
            jac *= self._support_mask
            # One reduction checks q and points: a NaN or inf in either reaches every entry.
            if checked and not math.isfinite(jac.ravel().dot(self._ones)):
                self._diagnose("contact Jacobians", q, points=points)
            jac.setflags(write=False)
            self._jac, self._jac_key = jac, key
        return self._jac

    @_workspace_query
    def contact_jacobians(self, q, points) -> list[np.ndarray]:
        r"""World-aligned linear Jacobians of points fixed on the fingertip links.

        A point ``p_i`` fixed on finger ``i``'s fingertip link moves with

        .. math:: J_i = \left(J_v - [p_i]_\times J_\omega\right) S_i,

        where ``(J_v; J_w)`` is Pinocchio's world-frame joint Jacobian (linear part at the world
        origin) and ``S_i`` keeps the columns of the joints that support that link.

        Parameters
        ----------
        q : (nq,) float
        points : (n_fingers, 3) float
            One point per grasping finger, in the hand frame.

        Returns
        -------
        list of (3, nv) float
            One Jacobian per grasping finger, in finger order. Read-only views of a cache
            (copy one to modify it).
        """
        q = self._update(q, checked=False)
        jac = self._contact_jacobian_stack(q, points)
        return [jac[rows] for rows in self._finger_rows]

    @_workspace_query
    def tip_angular_jacobians(self, q) -> np.ndarray:
        r"""World-frame angular Jacobians of the fingertip links, ``(n_fingers, 3, nv) float``.

        :math:`J_{\omega,i} = J_\omega S_i`, the rotation rate of finger ``i``'s fingertip link;
        a torsional moment ``m_i`` about the contact normal ``a_i`` costs the joints
        :math:`J_{\omega,i}^T a_i m_i` (soft-finger contacts).
        """
        self._update(q)
        mask = self._support_mask[::3]  # one row per finger: its supporting joints
        return self._J[3:][None] * mask[:, None, :]

    @_workspace_query
    def gravity_torques(self, q) -> np.ndarray:
        """Generalized gravity ``g(q)``, ``(nv,) float``: the torques that hold the hand still."""
        q = self._q_array(q)
        return _pin().computeGeneralizedGravity(self.model, self._gravity_data, q).copy()

    def joint_torques(self, q, points, forces) -> np.ndarray:
        r"""Joint torques :math:`\tau = g(q) + \sum_i J_i(q, p_i)^T f_i`, ``(nv,) float``.

        Parameters
        ----------
        q : (nq,) float
        points : (n_fingers, 3) float
            Contact points, one per grasping finger, fixed on its fingertip link.
        forces : (n_fingers, 3) float
            Forces applied BY the fingers ON the object (N).
        """
        return self.contact_statics(q, points, forces)[1]

    @_workspace_query
    def contact_statics(self, q, points, forces=None) -> tuple[np.ndarray, np.ndarray]:
        r"""The grasp's statics in one pass: stacked contact Jacobians and joint torques.

        Forward kinematics, the contact Jacobians of :meth:`contact_jacobians` stacked as

        .. math:: J = \begin{pmatrix} J_1 \\ \vdots \\ J_n \end{pmatrix},
                  \qquad \tau = g(q) + J^T f,

        with ``f`` the forces stacked in finger order (``tau = g(q)`` when ``forces`` is None).
        This is what a force-distribution problem needs (``tau(f)`` is affine in ``f`` with
        these two terms); :class:`graspopt.GraspProblem` builds from it.

        Parameters
        ----------
        q : (nq,) float
        points : (n_fingers, 3) float
            Contact points, one per grasping finger, fixed on its fingertip link.
        forces : (n_fingers, 3) float, optional
            Forces applied BY the fingers ON the object (N).

        Returns
        -------
        jacobian : (3 n_fingers, nv) float
            Read-only view of the cache (copy it to modify it).
        tau : (nv,) float
        """
        q = self._update(q, checked=False)
        jac = self._contact_jacobian_stack(q, points, checked=False)
        gravity = self._gravity(self.model, self._gravity_data, q)
        if forces is None:
            tau = gravity.copy()
            check = jac.ravel().dot(self._ones) + tau.dot(tau)
        else:
            f = forces
            if not (type(f) is np.ndarray and f.dtype is _F64 and f.shape == self._points_shape):
                f = self.check_points(forces, "forces")
            tau = gravity + f.ravel().dot(jac)
            # NaN or inf in q, points or forces reaches every torque (0 * inf is NaN too).
            check = tau.dot(tau)
        if not math.isfinite(check):
            inputs = {"points": points} if forces is None else {"points": points, "forces": forces}
            self._diagnose("joint torques", q, **inputs)
        return jac, tau

    # ---------------------------------------------------------------- moved, deprecated
    # They reach their new homes through the package namespace, as the module __getattr__ below.
    def solve_ik(self, points, normals, q0=None, tol: float = 1e-6, max_iter: int = 60):
        """Deprecated: :func:`graspopt.ik.solve_ik` (``solve_ik(hand, points, normals, ...)``)."""
        import graspopt

        _moved("Hand.solve_ik", "graspopt.ik.solve_ik(hand, ...)")
        return graspopt.solve_ik(self, points, normals, q0, tol, max_iter)

    def intensity_interval(self, q, points, manipulating, internal, normals, mu):
        """Deprecated: :func:`graspopt.intensity.hand_interval` (``hand_interval(hand, q, ...)``)."""
        import graspopt

        _moved("Hand.intensity_interval", "graspopt.intensity.hand_interval(hand, ...)")
        return graspopt.hand_interval(self, q, points, manipulating, internal, normals, mu)

    def grasp_intensity(
        self, q, points, manipulating, internal, normals, mu, policy: str = "max", safety: float = 0.9
    ):
        """Deprecated: ``interval = graspopt.intensity.hand_interval(hand, q, ...)`` then
        ``interval.choose(policy, safety)`` (section 3.3's policy, :meth:`graspopt.Interval.choose`).

        Returns ``(g, interval)``, ``g`` None when the interval is empty.
        """
        import graspopt

        _moved("Hand.grasp_intensity", "graspopt.intensity.hand_interval(hand, ...).choose(policy, safety)")
        interval = graspopt.hand_interval(self, q, points, manipulating, internal, normals, mu)
        if interval.empty:
            return None, interval
        return interval.choose(policy, safety), interval

    def __repr__(self) -> str:
        return (
            f"Hand({self.name!r}, nq={self.nq}, fingers={self.grasping_fingers}, "
            f"sensors={tuple(self.sensors)})"
        )


def thread_data(hand):
    """This thread's own Pinocchio data and geometry data (None without a collision model) for
    ``hand``'s models, made once per hand and thread.

    For the hot loops that call Pinocchio directly instead of through the hand's locked queries
    (``move_tip``, the occluders, the sensing-finger clearance): each sets the kinematics from its
    own ``q`` before it reads them, so they share one pair per thread.
    """
    local = _THREAD_DATA.get(hand)
    if local is None:
        local = _THREAD_DATA.setdefault(hand, threading.local())
    if not hasattr(local, "data"):
        geometry = hand.collision_model
        local.data = (hand.model.createData(), None if geometry is None else geometry.createData())
    return local.data


_THREAD_DATA: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


# Names that moved to graspopt.hands (the hand builders); resolved on access, deprecated.
_MOVED_TO_HANDS = ("ALLEGRO_TORQUE_LIMIT", "HAND_NAMES", "TRIFINGER_TORQUE_LIMIT", "load_hand")


def _moved(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated; use {new}", GraspoptDeprecationWarning, stacklevel=3)


# The deprecated names resolve through the package namespace (graspopt/__init__.py loads their
# modules on first use), so that this module, below ik, intensity and hands, imports none of them.
def __getattr__(name: str):
    if name in _MOVED_TO_HANDS:
        import graspopt

        _moved(f"graspopt.hand.{name}", f"graspopt.hands.{name} (or graspopt.{name})")
        return getattr(graspopt, name)
    raise AttributeError(f"module 'graspopt.hand' has no attribute {name!r}")
