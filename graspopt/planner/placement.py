"""The first stage of a candidate's evaluation: the hand on its contacts.

Four checks, in this order, whichever contacts the hand is put on (the mesh's or the sensor's):

1. fingertip IK within joint limits (:func:`graspopt.ik.solve_ik`), finger by finger;
2. each grasping finger's links, its fingertip aside, against the object;
3. each fingertip sphere sinking into the object (:func:`graspopt.collision.tip_penetration`);
4. the sensing fingers parked clear of the object, then the palm and the sensing fingers checked.

The first three concern one finger alone (the fingers are independent chains): their verdicts are
kept per placement, finger and contact, so that a candidate sharing a contact already rejected for
its finger is known to fail without being evaluated.
"""

from __future__ import annotations

import itertools
import weakref

import numpy as np

from ..collision import (
    TIP_PENETRATION_TOL,
    CollisionChecker,
    moving_q,
    object_geometry,
    sensing_clashes,
    tip_penetration,
)
from ..ik import solve_ik
from .result import Rejection

# Largest distance of a fingertip centre from its target for the IK to count as solved, metres
# (solve_ik's default).
IK_TOL = 1e-6
# Grid points per joint of a sensing finger searched for a pose that clears the object.
_SENSOR_GRID = 9


class HandPlacement:
    """The hand on contact points of the object in each of its placements, with cached verdicts.

    Parameters
    ----------
    hand : Hand
    mesh : trimesh.Trimesh
        The object in its own frame.
    poses : sequence of (4, 4) float
        Its placements in the hand frame.
    ws : Workspace
        The grasping fingers' workspace (IK start postures).
    """

    def __init__(self, hand, mesh, poses, ws):
        self.hand, self.mesh, self.poses, self.ws = hand, mesh, poses, ws
        self.radii = np.array([hand.fingers[f].tip_radius for f in ws.fingers])
        self._geometry = None  # the object's collision geometry, built on first use
        self._checkers: dict[int, CollisionChecker] = {}
        # (placement, finger, contact) -> the finger's joint values, or its Rejection
        self._fingers: dict[tuple, object] = {}
        # (placement, finger, contact) -> the finger's links clear of the object at its IK start
        self._clear: dict[tuple, bool] = {}

    def checker(self, k: int) -> CollisionChecker:
        """The collision checker of placement ``k``."""
        if k not in self._checkers:
            if self._geometry is None:
                self._geometry = object_geometry(self.mesh)
            self._checkers[k] = CollisionChecker(self.hand, self._geometry, self.poses[k], self.ws.fingers)
        return self._checkers[k]

    def place(self, k: int, points, normals, q0):
        """The whole hand on ``points`` (normals ``normals``) from ``q0``: ``(q, None)`` or
        ``(None, Rejection)``, by the four checks in order."""
        q, verdicts = self._finger_verdicts(k, points, normals, q0)
        for verdict in verdicts:
            if isinstance(verdict, Rejection):
                return None, verdict
        return self._park_sensors(k, q)

    def place_on_contacts(self, k: int, points, normals, samples, contact_ids):
        """:meth:`place` on a candidate's contacts, with the finger verdicts cached per contact.

        IK starts from the workspace samples ``samples`` (3,); ``contact_ids`` (3,) identify the
        contacts among placement ``k``'s surface points. Returns ``(q, None)`` or
        ``(None, Rejection)``.
        """
        hand, fingers = self.hand, self.ws.fingers
        keys = [(k, i, int(c)) for i, c in enumerate(contact_ids)]
        if any(key not in self._fingers for key in keys):
            q0 = hand.neutral()
            for name, sample in zip(fingers, samples, strict=True):
                idx = hand.finger_dofs(name)
                q0[idx] = self.ws.configs[sample, idx]
            _, verdicts = self._finger_verdicts(k, points, normals, q0)
            for key, verdict in zip(keys, verdicts, strict=True):
                self._fingers.setdefault(key, verdict)
        q = hand.neutral()
        for name, key in zip(fingers, keys, strict=True):
            verdict = self._fingers[key]
            if isinstance(verdict, Rejection):
                return None, verdict
            q[hand.finger_dofs(name)] = verdict
        return self._park_sensors(k, q)

    def _finger_verdicts(self, k: int, points, normals, q0):
        """Checks 1-3 for each grasping finger: the IK solution and, per finger, its joint values or
        its :class:`Rejection`."""
        hand, checker, fingers = self.hand, self.checker(k), self.ws.fingers
        q, ok, _ = solve_ik(hand, points, normals, q0=q0, tol=IK_TOL)
        missed = self._ik_misses(q, ok, points, normals)
        verdicts: list = [Rejection("ik_failed") if miss else None for miss in missed]
        for i, name in enumerate(fingers):
            if verdicts[i] is None:
                hits = checker.colliding_links(q, only=checker.finger_geometries[name])
                verdicts[i] = Rejection("link_collision", hits[0]) if hits else None
        placed = [i for i, verdict in enumerate(verdicts) if verdict is None]
        if placed:
            tips = hand.fingertip_positions(q)[: len(fingers)]
            depth = tip_penetration(self.mesh, self.poses[k], tips[placed], self.radii[placed])
            for i, sinks in zip(placed, depth > TIP_PENETRATION_TOL, strict=True):
                verdicts[i] = Rejection("tip_sinks") if sinks else q[hand.finger_dofs(fingers[i])]
        return q, verdicts

    def _ik_misses(self, q, ok: bool, points, normals) -> np.ndarray:
        """Which fingers ``(n_fingers,)`` the IK solution ``q`` leaves off their targets.

        Consistent with the solver's overall ``ok``: when it failed with every finger within the
        tolerance (at the tolerance itself), the worst finger is the one that missed.
        """
        if ok:
            return np.zeros(len(points), dtype=bool)
        tips = self.hand.fingertip_positions(q)[: len(points)]
        unit = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        errors = np.linalg.norm(tips - (points - self.radii[:, None] * unit), axis=1)
        missed = errors > IK_TOL
        if not missed.any():
            missed[np.argmax(errors)] = True
        return missed

    def _park_sensors(self, k: int, q):
        """Check 4: the sensing fingers moved clear of the object, then the palm and the sensing
        fingers checked: ``(q, None)`` or ``(None, Rejection)``."""
        checker = self.checker(k)
        q = clear_sensors(self.hand, q, checker)
        if q is None:
            return None, Rejection("sensors_blocked")
        hits = _links_in_object(checker, q, checker.other_geometries)
        if hits:
            return None, Rejection("link_collision", hits[0])
        return q, None

    def clear_at_start(self, k: int, contact_ids, samples) -> bool:
        """Whether every finger's links (its fingertip aside) clear the object in the workspace
        sample posture its IK starts from; cached per finger and contact."""
        hand, checker = self.hand, self.checker(k)
        for i, (name, contact, sample) in enumerate(zip(self.ws.fingers, contact_ids, samples, strict=True)):
            key = (k, i, int(contact))
            if key not in self._clear:
                q = hand.neutral()
                dofs = hand.finger_dofs(name)
                q[dofs] = self.ws.configs[sample, dofs]
                self._clear[key] = not checker.colliding_links(q, only=checker.finger_geometries[name])
            if not self._clear[key]:
                return False
        return True

    def rejected_contacts(self, k: int, n_contacts: int) -> np.ndarray:
        """``(n_fingers, n_contacts)`` bool: the contacts of placement ``k`` rejected for each finger."""
        rejected = np.zeros((len(self.ws.fingers), n_contacts), dtype=bool)
        for (placement, finger, contact), verdict in self._fingers.items():
            if placement == k and isinstance(verdict, Rejection):
                rejected[finger, contact] = True
        return rejected

    def known_failure(self, k: int, contact_ids) -> Rejection | None:
        """The :class:`Rejection` of the first contact of the candidate already rejected for its
        finger, or None."""
        for i, c in enumerate(contact_ids):
            verdict = self._fingers.get((k, i, int(c)))
            if isinstance(verdict, Rejection):
                return verdict
        return None


def _sensor_blocked(hand, q, checker: CollisionChecker, name: str, geometries) -> bool:
    """Whether sensing finger ``name`` (its ``geometries``) is in the object or a grasping finger at ``q``
    (not checked against the other sensing finger: :func:`graspopt.vision.aiming.aimings`)."""
    return bool(_links_in_object(checker, q, geometries) or sensing_clashes(hand, q, name, False))


def _links_in_object(checker: CollisionChecker, q, geometries) -> tuple[str, ...]:
    """``checker.colliding_links(q, only=geometries)``, kept per checker, geometry set and values of the
    joints that move those geometries: a placement's palm and parked sensing fingers are the same for
    nearly all of its candidates, whatever the grasping fingers do."""
    per_checker = _OBJECT_HITS.get(checker)
    if per_checker is None:
        per_checker = _OBJECT_HITS[checker] = {}
    key = frozenset(geometries)
    entry = per_checker.get(key)
    if entry is None:
        entry = per_checker[key] = (moving_q(checker.hand, key), {})
    moving, verdicts = entry
    values = q[moving].tobytes()
    hits = verdicts.get(values)
    if hits is None:
        if len(verdicts) >= _MAX_OBJECT_HITS:
            verdicts.clear()
        hits = verdicts[values] = tuple(checker.colliding_links(q, only=geometries))
    return hits


_OBJECT_HITS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Verdicts kept per checker and geometry set before they start afresh (a placement parks its sensing
# fingers in a few postures; the grid search of clear_sensors tries up to 81 per finger).
_MAX_OBJECT_HITS = 1024


def clear_sensors(hand, q, checker: CollisionChecker):
    """Move sensing fingers that hit the object or a grasping finger to a clear pose; the new q, or None.

    A sensing finger in the object or in a grasping finger's links
    (:func:`graspopt.collision.sensing_clashes`) is moved to the pose nearest its current one (in the
    sum of joint changes) on a grid of :data:`_SENSOR_GRID` values per joint that clears both.
    """
    q = np.array(q, dtype=float)
    for name, geometries in checker.sensor_geometries.items():
        if not geometries or not _sensor_blocked(hand, q, checker, name, geometries):
            continue
        dofs = hand.finger_dofs(name)
        grids = [np.linspace(hand.lower[d], hand.upper[d], _SENSOR_GRID) for d in dofs]
        poses = np.array(list(itertools.product(*grids)))
        # Poses nearest the current one first (stable: ties in the grid's order), so a sensor moves
        # as little as it must.
        for pose in poses[np.argsort(np.abs(poses - q[dofs]).sum(axis=1), kind="stable")]:
            q[dofs] = pose
            if not _sensor_blocked(hand, q, checker, name, geometries):
                break
        else:
            return None
    return q
