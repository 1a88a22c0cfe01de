"""Step 4 of the planner: candidates evaluated best first, through the stages cheapest first.

A candidate goes through finger placement with the mesh's normals (:mod:`.placement`), the force
method with those normals, the sensor's measurement of its contacts (:mod:`.sensing`), placement
again on the measured contacts, and the force method and metrics on them (:mod:`.grading`).
Model-based checks come before the sensor is aimed, since aiming and measuring cost far more than
IK, a collision query or a force solve: a candidate that fails with the mesh normals is dropped
unmeasured.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..contacts import Contacts
from .candidates import Triples
from .grading import Grading
from .meshes import OriginalSurface
from .placement import HandPlacement
from .result import Grasp, Rejection
from .sensing import Sensing, merge_sensing


class Evaluator:
    """The stages of one plan's candidates, with what each has learnt about the contacts.

    Parameters
    ----------
    placement : HandPlacement
    grading : Grading
    mu : float
        Friction coefficient at every contact.
    sensing : Sensing or None
        None: the mesh's normals are used (no vision).
    original : OriginalSurface or None
        The original of a simplified planning mesh: a grasp's contacts are moved onto it, and the
        hand placed again there, before its forces are solved.
    """

    def __init__(
        self,
        placement: HandPlacement,
        grading: Grading,
        mu: float,
        sensing: Sensing | None = None,
        original: OriginalSurface | None = None,
    ):
        self.placement, self.grading, self.sensing, self.mu = placement, grading, sensing, mu
        self.original = original
        self._seen: set[tuple] = set()  # (placement, contacts) of the candidates met so far
        #: Candidates evaluated that the hand reaches and holds with the mesh's normals (before the
        #: sensor, with vision): none means the hand cannot hold the object, whatever it senses.
        self.held_with_mesh_normals = 0

    def first_sight(self, k: int, contact_ids) -> bool:
        """Whether the candidate is met for the first time (and note it)."""
        key = (k, *map(int, contact_ids))
        new = key not in self._seen
        self._seen.add(key)
        return new

    def clear_at_start(self, k: int, contact_ids, samples) -> bool:
        """:meth:`HandPlacement.clear_at_start`."""
        return self.placement.clear_at_start(k, contact_ids, samples)

    def rejected_contacts(self, k: int, n_contacts: int) -> np.ndarray:
        """``(n_fingers, n_contacts)`` bool: the contacts of placement ``k`` known to fail for each
        finger, by its own checks or by their measurement."""
        rejected = self.placement.rejected_contacts(k, n_contacts)
        if self.sensing is not None:
            rejected[:, self.sensing.rejected_contacts(k, n_contacts)] = True
        return rejected

    def known_failure(self, k: int, contact_ids) -> Rejection | None:
        """Why the candidate fails, when a contact of it was already rejected for its finger or its
        measurement; None when that is not known yet."""
        why = self.placement.known_failure(k, contact_ids)
        if why is None and self.sensing is not None:
            why = self.sensing.known_failure(k, contact_ids)
        return why

    def evaluate(self, k: int, points, true_normals, samples, contact_ids):
        """A verified :class:`Grasp` for the candidate, or ``(None, Rejection)``.

        ``samples`` (3,) index the workspace postures nearest each fingertip target: IK starts
        there, on the branch (elbow, twist) that reaches the target with the tip facing it.
        ``contact_ids`` (3,) identify the contacts among the placement's surface points.
        """
        _, wrench = self.grading.wrench(k)
        q, why = self.placement.place_on_contacts(k, points, true_normals, samples, contact_ids)
        if why:
            return None, why
        measurements = None
        contacts = Contacts(points, true_normals, self.mu)
        if self.sensing is not None:
            # The plan with the mesh's normals must work before the sensor is aimed.
            _, why = self.grading.forces(q, contacts, wrench)
            if why:
                return None, why
            self.held_with_mesh_normals += 1
            measurements, q_sense, why = self.sensing.measure(k, q, points, true_normals, contact_ids)
            if why:
                return None, why
            measured_points = np.array([m.point for m in measurements])
            measured_normals = np.array([m.normal for m in measurements])
            q0 = merge_sensing(self.placement.hand, q, q_sense)
            q, why = self.placement.place(k, measured_points, measured_normals, q0)
            if why:
                return None, Rejection(why.code, why.detail, measured=True)
            contacts = Contacts(measured_points, measured_normals, self.mu)
        if self.original is not None:
            q, contacts, true_normals, why = self._onto_original(k, q, contacts)
            if why:
                return None, why
        solution, why = self.grading.forces(q, contacts, wrench)
        if why:
            return None, why
        if self.sensing is None:
            self.held_with_mesh_normals += 1
        return self.grading.grasp(k, q, contacts, true_normals, solution, measurements), None

    def _onto_original(self, k: int, q, contacts):
        """The contacts moved onto the original mesh, the hand placed again on them from ``q``:
        ``(q, contacts, true normals, None)`` or ``(None, None, None, Rejection)``.

        The contact normals become the original's (the sensor's stay, with vision).
        """
        points, true_normals = self.original.contacts(self.grading.poses[k], contacts.points)
        normals = true_normals if self.sensing is None else contacts.normals
        q, why = self.placement.place(k, points, normals, q)
        if why:
            return None, None, None, Rejection("original_mesh", why.reason)
        return q, Contacts(points, normals, self.mu), true_normals, None


def clear_first(evaluator: Evaluator, triples: Triples, order, classes):
    """Yield ``order`` with the candidates that some finger reaches, in its IK start posture, with
    a link in the object moved after the others of their class
    (:func:`graspopt.planner.candidates.evaluation_order`); lazily, so only the candidates consumed
    are checked.

    The start posture is within the workspace sampling of the IK solution, and a finger whose links
    meet the object there mostly meets it at the solution too. A candidate sharing a contact known
    to fail is yielded unchecked (:func:`evaluate_in_order` skips it).
    """
    deferred, current = [], None
    for b in order:
        if classes[b] != current:
            yield from deferred
            deferred, current = [], classes[b]
        k, ids = int(triples.placement[b]), triples.contact_ids[b]
        # A candidate already known to fail is skipped where it is met: its start posture is not checked.
        if evaluator.known_failure(k, ids) is not None or evaluator.clear_at_start(
            k, ids, triples.samples[b]
        ):
            yield b
        else:
            deferred.append(b)
    yield from deferred


def evaluate_in_order(
    evaluator: Evaluator,
    triples: Triples,
    order,
    classes,
    max_grasps: int,
    max_evaluations: int,
    rejected: Counter,
    bar=None,
    evaluated_rejections: Counter | None = None,
):
    """Evaluate the candidates in ``order`` until ``max_grasps`` grasps or ``max_evaluations``.

    Within each of their ``classes``, candidates whose fingers clear the object in their start
    postures go first (:func:`clear_first`). A candidate the evaluator has already seen is
    skipped; one that shares a contact already rejected for its finger or its measurement is
    counted in ``rejected`` with that :class:`Rejection` and skipped without using the budget.
    ``bar`` (tqdm) is advanced once per evaluation. ``evaluated_rejections``, when given, counts the
    rejections of the evaluated candidates alone (a contact shared by many skipped candidates
    counts once there).

    Returns
    -------
    grasps : list of Grasp
    evaluated, screened : int
        Candidates evaluated, and skipped as known to fail.
    """
    grasps: list[Grasp] = []
    evaluated = screened = 0
    for b in clear_first(evaluator, triples, order, classes):
        if len(grasps) >= max_grasps or evaluated >= max_evaluations:
            break
        k, ids = int(triples.placement[b]), triples.contact_ids[b]
        if not evaluator.first_sight(k, ids):
            continue
        why = evaluator.known_failure(k, ids)
        screened_before = screened
        if why is None:
            evaluated += 1
            grasp, why = evaluator.evaluate(k, triples.points[b], triples.normals[b], triples.samples[b], ids)
            if bar is not None:
                bar.update()
        else:
            screened += 1
            grasp = None
        if grasp is None:
            rejected[why] += 1
            if evaluated_rejections is not None and screened_before == screened:
                evaluated_rejections[why] += 1
        else:
            grasps.append(grasp)
    return grasps, evaluated, screened
