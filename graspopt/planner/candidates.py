"""Placements of the object in the hand and the candidate contact triples, ranked for evaluation.

Steps 1 to 3 of the planner (:mod:`graspopt.planner`): the object's poses at the centre of the
fingers' common workspace (:func:`placements`), the surface points each finger reaches in each
(:func:`placement_surfaces`), random triples of them, one contact per finger (:func:`draw_all`), and
their order of evaluation by the incircle grasps' friction margins (:func:`ranked_candidates`).
"""

from __future__ import annotations

import itertools
import math
import weakref
from collections import Counter
from typing import NamedTuple

import numpy as np

from ..collision import min_tip_gap
from ..contacts import angular_margin
from ..workspace import Workspace, rotation
from .result import Rejection

# Cosine of the largest angle between a contact normal and the finger's inward direction that the
# candidate sampler prefers (75 degrees).
_FACING_COSINE = 0.26
# Cosine of the largest angle between the fingertip's direction and the contact normal (75 degrees):
# beyond 90 the distal link, as wide as the hemispherical tip, would meet a flat surface first.
_FRONT_COSINE = 0.26
# A placement leaving a finger fewer reachable surface points than this is skipped: its few
# triples repeat the same contacts and rarely survive IK.
_MIN_POINTS_PER_FINGER = 8
# Rounds of surface samples drawn at most per placement to find enough contacts of the best tier.
_SURFACE_ROUNDS = 4
# A fingertip target is at the rim of its finger's workspace when the centroid of its nearest
# workspace samples lies more than this fraction of their mean distance from it.
_RIM_NEIGHBOURS = 16
_RIM_OFFSET = 0.4
# A finger short of contacts on its fingertip's front draws from this many of its reachable ones,
# the best aligned; with vision this many more are screened for the laser, to find them among.
_FALLBACK_CONTACTS = 4 * _MIN_POINTS_PER_FINGER
_FALLBACK_SCREENED = 300
# Range below which the laser's fan (10 degrees each side) cannot light the 1.5 mm of stripe each side
# of the crossing that the measurement's fit needs (``measure_cross``'s defaults), metres.
_LASER_MIN_RANGE = 0.5 * 3e-3 / math.tan(math.radians(10.0))


def placements(mesh, ws: Workspace, count: int) -> list[np.ndarray]:
    """Object poses in ``count`` orientations and heights above the workspace centre.

    The centre of mass goes to the workspace centre raised by a fraction of the object's
    height, so that the object clears the palm and the proximal links while the fingertips
    still reach it; orientations alternate between upright, tipped over and turned about z.
    """
    tilts = [np.eye(3), rotation("x", math.pi / 2), rotation("y", math.pi / 2)]
    yaws = [0.0, math.pi / 3]
    lifts = [0.5, 0.25, 0.75, 0.0]
    com = np.asarray(mesh.center_mass, dtype=float)
    poses = []
    for lift, yaw, tilt in itertools.product(lifts, yaws, tilts):
        R = rotation("z", yaw) @ tilt
        height = float(np.ptp((mesh.vertices - com) @ R.T, axis=0)[2])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = ws.centre + np.array([0.0, 0.0, lift * height]) - R @ com
        poses.append(T)
        if len(poses) == count:
            break
    return poses


def _transform(T, points=None, vectors=None):
    out = []
    if points is not None:
        out.append(np.asarray(points) @ T[:3, :3].T + T[:3, 3])
    if vectors is not None:
        out.append(np.asarray(vectors) @ T[:3, :3].T)
    return out if len(out) > 1 else out[0]


# Reachability tiers of a surface point for one finger, best last: the sampler takes each finger's
# contacts from the best tier that holds enough points.
UNREACHABLE, REACHABLE, FRONT, FACING = -1, 0, 1, 2


def _surface_points(mesh, pose, n_surface, rng):
    """``n_surface`` random points of the mesh and their inward normals, both in the hand frame.

    The points are ``trimesh.sample.sample_surface(mesh, n_surface, seed=...)``'s, drawn the same
    way from the same generator (a face by its share of the area, then a point uniform on it), on
    a table of the mesh's triangles kept per mesh version (:func:`_triangle_table`): the planner
    samples one mesh in many rounds, and trimesh rebuilds the table for each.
    """
    origins, edges, cumulative_area, inward = _triangle_table(mesh)
    draw = np.random.default_rng(int(rng.integers(2**31))).random
    faces = np.searchsorted(cumulative_area, draw(n_surface) * cumulative_area[-1])
    # Two uniform lengths along the edges; a pair beyond the diagonal folds back into the triangle.
    lengths = draw((n_surface, 2))
    lengths[lengths[:, 0] + lengths[:, 1] > 1.0] -= 1.0
    lengths = np.abs(lengths)
    pts = edges[0][faces] * lengths[:, :1] + edges[1][faces] * lengths[:, 1:] + origins[faces]
    return _transform(pose, pts, inward[faces])


_TRIANGLE_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _triangle_table(mesh):
    """The mesh's triangles for :func:`_surface_points`, kept per mesh while its data is unchanged:
    first vertices ``(F, 3)``, the two edges from them ``(2, F, 3)``, the cumulative face areas
    ``(F,)`` and the inward face normals ``(F, 3)``."""
    key = hash(mesh)
    cached = _TRIANGLE_TABLES.get(mesh)
    if cached is None or cached[0] != key:
        vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        origins = vertices[faces[:, 0]]
        edges = np.stack([vertices[faces[:, 1]] - origins, vertices[faces[:, 2]] - origins])
        table = (origins, edges, np.cumsum(mesh.area_faces), -np.asarray(mesh.face_normals))
        cached = _TRIANGLE_TABLES[mesh] = (key, table)
    return cached[1]


class Surface(NamedTuple):
    """A placement's sampled surface points, hand frame, and how each finger reaches them."""

    points: np.ndarray  # (n, 3)
    normals: np.ndarray  # (n, 3) into the object
    tiers: np.ndarray  # (n_fingers, n) reachability tier of each point for each finger (reach_tiers)
    nearest: np.ndarray  # (n_fingers, n) the workspace sample nearest each fingertip target
    alignment: np.ndarray  # (n_fingers, n) cosine between that sample's fingertip axis and the normal
    rim: np.ndarray  # (n_fingers, n) bool: the target at the rim of the finger's workspace

    @staticmethod
    def concatenate(parts) -> Surface:
        """One surface of the points of ``parts`` (per point arrays along axis 0, per finger and
        point arrays along axis 1)."""
        axes = {name: 0 if name in ("points", "normals") else 1 for name in Surface._fields}
        return Surface(
            *(np.concatenate([getattr(p, name) for p in parts], axis=axes[name]) for name in Surface._fields)
        )


def reach_tiers(ws, hand, points, normals) -> Surface:
    """How well each finger reaches each contact: tiers, start postures and the workspace's rim.

    A finger *reaches* a contact when the fingertip centre it needs, ``r - rho a``, lies within
    the sampling resolution of that finger's workspace sample (``REACHABLE``); the contact is on
    the *front* of the fingertip when the posture reaching it points the tip along the normal,
    or the distal link meets the object first (``FRONT``); and the finger *faces* it when it
    also pushes from its own side of the hand (``FACING``). Faced contacts whose target lies at
    the rim of the finger's workspace (:meth:`Workspace.at_rim`), where IK often fails, are marked
    (:func:`_mark_rim`).
    """
    surface = _unreached(ws, points, normals)
    asked = np.ones(surface.tiers.shape, dtype=bool)
    _reach_some(ws, _fingertip_targets(ws, hand, points, normals), surface, asked, _faces_inward(ws, normals))
    return _mark_rim(ws, hand, surface)


def _unreached(ws, points, normals) -> Surface:
    """A :class:`Surface` of ``points`` and ``normals`` ``(n, 3)`` that no finger reaches yet."""
    shape = (len(ws.fingers), len(points))
    return Surface(
        points,
        normals,
        np.full(shape, UNREACHABLE),
        np.zeros(shape, dtype=int),
        np.full(shape, -1.0),
        np.zeros(shape, dtype=bool),
    )


def _faces_inward(ws, normals) -> np.ndarray:
    """``(n_fingers, n) bool``: whether each contact's normal is within the facing cone of each
    finger's inward direction (``normal . inward >= _FACING_COSINE``)."""
    return np.array([normals @ ws.inward[i] >= _FACING_COSINE for i in range(len(ws.fingers))])


def _mark_rim(ws, hand, surface: Surface) -> Surface:
    """``surface`` with its faced contacts whose fingertip target lies at the rim of the finger's
    workspace marked (:func:`reach_tiers`)."""
    rim = surface.rim.copy()
    for i, name in enumerate(ws.fingers):
        facing = surface.tiers[i] == FACING
        targets = surface.points[facing] - hand.fingers[name].tip_radius * surface.normals[facing]
        rim[i, facing] = ws.at_rim(i, targets, _RIM_NEIGHBOURS, _RIM_OFFSET)
    return surface._replace(rim=rim)


def _fingertip_targets(ws, hand, points, normals) -> np.ndarray:
    """The fingertip centre ``r - rho_i a`` each finger ``i`` needs at each contact,
    ``(n_fingers, n, 3) float`` (:func:`reach_tiers`)."""
    return np.stack([points - hand.fingers[name].tip_radius * normals for name in ws.fingers])


def _reach_some(ws, targets, surface: Surface, asked, faces_inward) -> None:
    """Fill in, in place, ``surface``'s tiers, nearest samples and alignments of :func:`reach_tiers`
    for the (finger, contact) pairs ``asked (n_fingers, n) bool``, the others left as they are.

    ``targets`` are the contacts' :func:`_fingertip_targets`, ``faces_inward (n_fingers, n)`` each
    contact's ``normal . inward >= _FACING_COSINE`` for each finger. A contact's reach by a finger
    is its own k-d query, so asking it for some contacts at a time gives what :func:`reach_tiers`
    gives for all at once.
    """
    reach_tol = max(1.0 * ws.spacing, 0.002)
    for i in range(len(ws.fingers)):
        idx = np.flatnonzero(asked[i])
        if idx.size == 0:
            continue
        reached, nearest = ws.reach(i, targets[i, idx], reach_tol)
        surface.nearest[i, idx] = nearest
        hit = idx[reached]
        alignment = np.einsum("ij,ij->i", ws.approach[i][nearest[reached]], surface.normals[hit])
        surface.alignment[i, hit] = alignment
        front = alignment >= _FRONT_COSINE
        surface.tiers[i, hit] = REACHABLE + front + (front & faces_inward[i, hit])


def _best_aligned(tiers, alignment, count: int) -> np.ndarray:
    """Indices of the ``count`` reachable contacts (``tiers >= REACHABLE``) of one finger most
    nearly on the front of its fingertip (highest ``alignment``), best first."""
    reachable = np.flatnonzero(tiers >= REACHABLE)
    return reachable[np.argsort(-alignment[reachable], kind="stable")[:count]]


def _unlit(hand, placed, surface: Surface, which) -> np.ndarray:
    """``(n,) bool``: the contacts among ``which`` ``(n,) bool`` that the laser cannot measure.

    The screen is :func:`graspopt.vision.laser_reachable`, with the range below which the laser's
    fan cannot cover the measurement's fitting window.
    """
    from ..vision import laser_reachable

    screened = np.flatnonzero(which)
    unlit = np.zeros(len(surface.points), dtype=bool)
    if screened.size:
        lit = laser_reachable(
            hand, placed, surface.points[screened], surface.normals[screened], min_range=_LASER_MIN_RANGE
        )
        unlit[screened[~lit]] = True
    return unlit


def _unreachable(surface: Surface, contacts) -> Surface:
    """``surface`` with ``contacts`` ``(n,) bool`` unreachable by every finger."""
    tiers = surface.tiers.copy()
    tiers[:, contacts] = UNREACHABLE
    return surface._replace(tiers=tiers)


def _short_of_facing(tiers) -> np.ndarray:
    """Which fingers ``(n_fingers,)`` face fewer than ``_MIN_POINTS_PER_FINGER`` of the contacts."""
    return (tiers == FACING).sum(axis=1) < _MIN_POINTS_PER_FINGER


def _reachable_surface(mesh, pose, ws, hand, n_surface, rng, placed=None) -> Surface:
    """Surface points with their reachability tiers, drawn until every finger has enough good ones.

    Points come in rounds of ``n_surface`` (at most ``_SURFACE_ROUNDS``), stopping once every finger
    faces at least ``_MIN_POINTS_PER_FINGER`` of them (:func:`reach_tiers`), or once, after two
    rounds, some finger faces at most one: more rounds would not bring it to the facing tier (with
    vision, 39 of random 000-009's 80 placements drew all four rounds and ended with a finger short).
    With vision, where only a small part of the surface is both lit and faced, this keeps the
    contacts in the facing tier instead of relaxing to contacts a finger reaches only with its
    distal link in the object.

    Given ``placed``, the contacts a finger may use are screened for the laser
    (:func:`_unlit`): the faced ones, and for each finger still short of them its
    ``_FALLBACK_SCREENED`` best-aligned reachable ones (:func:`_best_aligned`). The contacts left
    unscreened are made unreachable.
    """
    if placed is not None:
        return _lit_surface(mesh, pose, ws, hand, n_surface, rng, placed)
    rounds = []
    for _ in range(_SURFACE_ROUNDS):
        rounds.append(reach_tiers(ws, hand, *_surface_points(mesh, pose, n_surface, rng)))
        if _enough_rounds(rounds):
            break
    return Surface.concatenate(rounds)


def _enough_rounds(rounds) -> bool:
    """Whether :func:`_reachable_surface` draws no more rounds after ``rounds``."""
    facing = (np.concatenate([r.tiers for r in rounds], axis=1) == FACING).sum(axis=1)
    return bool((facing >= _MIN_POINTS_PER_FINGER).all() or (len(rounds) >= 2 and (facing <= 1).any()))


def _lit_surface(mesh, pose, ws, hand, n_surface, rng, placed) -> Surface:
    """:func:`_reachable_surface` with vision: the same rounds, tiers and screens, each finger's
    reach asked only of the contacts whose tiers the result keeps (:func:`_reach_some`).

    A round's contacts are asked of the fingers they face inward for (only those can be in the
    facing tier), and the laser screens the faced ones. After the rounds, in one ask, the lit contacts
    are asked of the other fingers and every contact left of each finger still short (its fallback
    picks among them all); then the lit fallback contacts of every finger. The pairs never asked end
    unreachable, as the contacts unlit, or neither faced nor in a fallback, do. The rim is marked
    once, at the end: the pairs asked after the rounds face no finger inward, so the faced pairs are
    the rounds' that the laser lights.
    """
    rounds, targets, inward, faced = [], [], [], []
    for _ in range(_SURFACE_ROUNDS):
        surface = _unreached(ws, *_surface_points(mesh, pose, n_surface, rng))
        targets.append(_fingertip_targets(ws, hand, surface.points, surface.normals))
        inward.append(_faces_inward(ws, surface.normals))
        _reach_some(ws, targets[-1], surface, inward[-1], inward[-1])
        faced.append((surface.tiers == FACING).any(axis=0))
        rounds.append(_unreachable(surface, _unlit(hand, placed, surface, faced[-1])))
        if _enough_rounds(rounds):
            break
    surface = Surface.concatenate(rounds)
    targets, inward = np.concatenate(targets, axis=1), np.concatenate(inward, axis=1)
    done = inward | np.concatenate(faced)
    lit = (surface.tiers == FACING).any(axis=0)
    short = _short_of_facing(surface.tiers)
    # The lit contacts of the fingers they do not face inward for (no more facing ones: the rounds'
    # stopping rule is settled), and every contact left of the fingers short, in one ask.
    more = lit & ~inward
    more[short] |= ~done[short]
    _reach_some(ws, targets, surface, more, inward)
    done |= more
    fallback = np.zeros(len(surface.points), dtype=bool)
    for i in np.flatnonzero(short):
        fallback[_best_aligned(surface.tiers[i], surface.alignment[i], _FALLBACK_SCREENED)] = True
    fallback &= ~lit
    unlit = _unlit(hand, placed, surface, fallback)
    surface = _unreachable(surface, unlit | ~(lit | fallback))
    _reach_some(ws, targets, surface, fallback & ~unlit & ~done, inward)
    return _mark_rim(ws, hand, surface)


class Triples(NamedTuple):
    """Candidate contact triples, one contact per grasping finger, in the hand frame."""

    points: np.ndarray  # (B, 3, 3) contact points
    normals: np.ndarray  # (B, 3, 3) the mesh's normals there, into the object
    samples: np.ndarray  # (B, 3) the workspace sample nearest each fingertip target: the IK start
    tiers: np.ndarray  # (B, 3) each contact's reachability tier for its finger (reach_tiers)
    rim: np.ndarray  # (B, 3) bool: each contact's fingertip target at the rim of its finger's workspace
    contact_ids: np.ndarray  # (B, 3) each contact's index among its placement's surface points
    placement: np.ndarray  # (B,) index of the placement

    def take(self, keep) -> Triples:
        return Triples(*(column[keep] for column in self))

    @staticmethod
    def concatenate(parts) -> Triples:
        return Triples(*(np.concatenate(fields) for fields in zip(*parts, strict=True)))


def _finger_contacts(tiers, alignment) -> np.ndarray:
    """The contacts one finger's triples draw from: those of its best tier with at least
    ``_MIN_POINTS_PER_FINGER`` of them, or else its ``_FALLBACK_CONTACTS`` reachable contacts most
    nearly on the front of its fingertip."""
    for tier in (FACING, FRONT):
        choice = np.flatnonzero(tiers >= tier)
        if choice.size >= _MIN_POINTS_PER_FINGER:
            return choice
    return _best_aligned(tiers, alignment, _FALLBACK_CONTACTS)


def _draw_triples(surface: Surface, ws, hand, n_triples, rng, placement=0, rejected=None):
    """Random contact triples, one contact per finger, on a placement's surface.

    Each finger's contacts come from :func:`_finger_contacts`; ``rejected`` ``(n_fingers, n)``
    marks contacts known to fail for a finger, which are not drawn. ``placement`` labels the
    triples.

    Returns
    -------
    (Triples, None), or (None, the Rejection of the placement)
    """
    tiers = surface.tiers if rejected is None else np.where(rejected, UNREACHABLE, surface.tiers)
    reachable = [
        _finger_contacts(finger_tiers, alignment)
        for finger_tiers, alignment in zip(tiers, surface.alignment, strict=True)
    ]
    if any(r.size < _MIN_POINTS_PER_FINGER for r in reachable):
        few = [ws.fingers[i] for i, r in enumerate(reachable) if r.size < _MIN_POINTS_PER_FINGER]
        return None, Rejection(
            "out_of_reach", f"fewer than {_MIN_POINTS_PER_FINGER} surface points within reach of {few}"
        )
    idx = np.stack([rng.choice(r, size=n_triples) for r in reachable], axis=1)  # (B, 3)
    fingers = np.arange(len(ws.fingers))
    triples = Triples(
        surface.points[idx],
        surface.normals[idx],
        surface.nearest[fingers, idx],
        tiers[fingers, idx],
        surface.rim[fingers, idx],
        idx,
        np.full(n_triples, placement),
    )
    min_gap = min_tip_gap(hand, ws.fingers)
    P = triples.points
    keep = np.linalg.norm(P - P[:, [1, 2, 0]], axis=2).min(axis=1) >= min_gap
    if not keep.any():
        return None, Rejection(
            "tips_overlap", "every reachable triple puts two fingertips on top of each other"
        )
    return triples.take(keep), None


def placement_surfaces(mesh, poses, ws, hand, n_surface: int, rng, placed_meshes, rejected: Counter):
    """:func:`_reachable_surface` of each placement that has contacts: ({index: Surface}, why not).

    With vision (``placed_meshes``), a placement where the laser can light no contact within the
    fingers' reach is dropped and its :class:`Rejection` counted in ``rejected``; ``why not`` is
    the last one's (None when none was dropped).
    """
    surfaces, why = {}, None
    for k, pose in enumerate(poses):
        placed = None if placed_meshes is None else placed_meshes[k]
        surface = _reachable_surface(mesh, pose, ws, hand, n_surface, rng, placed)
        if placed is not None and not (surface.tiers > UNREACHABLE).any():
            why = Rejection("unlit", "no surface point within the fingers' reach that the laser can light")
            rejected[why] += 1
            continue
        surfaces[k] = surface
    return surfaces, why


def draw_all(surfaces: dict, ws, hand, per_pose: int, rng, rejected_contacts=None):
    """:func:`_draw_triples` on every placement's surface, as one batch.

    Given ``rejected_contacts(placement, n_contacts)``, the ``(n_fingers, n_contacts)`` bool mask of
    the contacts found to fail for each finger, those are not drawn again.

    Returns
    -------
    triples : Triples or None
        None when no placement gave any.
    reasons : list of Rejection
        Why each placement that gave none did not.
    """
    batches, reasons = [], []
    for k, surface in surfaces.items():
        rejected = None if rejected_contacts is None else rejected_contacts(k, len(surface.points))
        triples, why = _draw_triples(surface, ws, hand, per_pose, rng, k, rejected)
        if triples is None:
            reasons.append(why)
        else:
            batches.append(triples)
    return (Triples.concatenate(batches) if batches else None), reasons


def ranked_candidates(triples: Triples, mu: float, method: str):
    """The candidates to evaluate, best first, their classes (:func:`evaluation_order`), and how
    many are incircle-feasible with the mesh normals.

    They are ranked by the worst angular margin of their incircle forces; infeasible triples
    (kept for the SOCP, whose forces are not tied to the incircle) sort after every feasible one,
    and the incircle method drops them.
    """
    from ..incircle import incircle_grasp_batch

    batch = incircle_grasp_batch(triples.points, triples.normals, mu)
    margin = angular_margin(batch.internal, triples.normals, mu).min(axis=1)
    margin[~batch.feasible] -= 2 * math.pi
    order, classes = evaluation_order(triples, margin, batch.feasible)
    if method == "incircle":
        order = order[batch.feasible[order]]
    return order, classes, int(batch.feasible.sum())


def evaluation_order(triples: Triples, margin: np.ndarray, feasible: np.ndarray):
    """Candidate indices, most promising first, and each candidate's class.

    The class (0 best) ranks incircle-feasible triples first, then those whose weakest contact is
    in a better reachability tier (a contact the finger reaches only off its fingertip's front
    almost never survives IK and the collision check). Within a class, triples with fewer contacts
    at the rim of their finger's workspace (where IK often fails) come first; within that the
    placements take turns, each offering its candidates by descending ``margin``, so that one
    placement whose best candidates fail does not use up the evaluation budget.

    Returns
    -------
    order : (B,) int
    classes : (B,) int
    """
    n_tiers = FACING - UNREACHABLE + 1
    classes = (~feasible) * n_tiers + (FACING - triples.tiers.min(axis=1))
    at_rim = triples.rim.sum(axis=1)
    n_fingers = triples.rim.shape[1]
    groups = (triples.placement * 2 * n_tiers + classes) * (n_fingers + 1) + at_rim
    return np.lexsort((-margin, _rank_within(groups, margin), at_rim, classes)), classes


def _rank_within(groups: np.ndarray, score: np.ndarray) -> np.ndarray:
    """Rank (0 = best, by descending score) of each entry within its group."""
    order = np.lexsort((-score, groups))
    ranks = np.empty(len(order), dtype=int)
    start = 0
    sorted_groups = groups[order]
    for end in [*np.flatnonzero(np.diff(sorted_groups)).tolist(), len(order) - 1]:
        ranks[order[start : end + 1]] = np.arange(end + 1 - start)
        start = end + 1
    return ranks
