r"""Inverse kinematics of a :class:`~graspopt.Hand`, and the forward-kinematics tables that seed it.

Two problems of the same kind, a finger's joints solved locally from tabulated starts:

* :func:`solve_ik` puts every grasping fingertip's surface on its contact point: the tip centre
  of finger ``i`` goes to :math:`t_i = r_i - \rho_i a_i`, each finger an independent chain solved
  by damped least squares inside the joint limits, restarted from the configurations of
  :func:`seed_table` (sampled by :mod:`graspopt.workspace`, as the planner's) whose tips lie
  nearest its target;
* the sensing fingers' aiming (:func:`graspopt.vision.point_finger`) points a frame's axis at a
  target, started from :func:`frame_pose_table` over a :func:`joint_grid` of the finger's joints.

Both tables are computed once per hand and kept while the hand lives (weak references; at most
16 pose tables per hand), so a planning session pays for them once.

:func:`move_tip` is the short local move of one fingertip to a point (no restarts), with which the
sensor aiming backs the fingertips off the object.
"""

from __future__ import annotations

import math
import weakref
from typing import NamedTuple

import numpy as np

from ._validate import as_count, as_hand, as_real, as_vector, unit_rows
from .errors import GraspError, SolverError
from .hand import thread_data
from .workspace import fingertip_samples, sample_configurations

__all__ = [
    "IK_ATTEMPTS",
    "IK_SEEDS",
    "MAX_ITERATIONS",
    "SeedTable",
    "frame_pose_table",
    "joint_grid",
    "move_tip",
    "seed_table",
    "share_seed_table",
    "solve_ik",
]

#: Number of deterministic configurations sampled per hand to seed IK restarts.
IK_SEEDS = 512
#: IK attempts per finger (the first from q0 or the nearest seed, then the next seeds).
IK_ATTEMPTS = 16
#: Budget on :func:`solve_ik`'s ``max_iter`` (iterations per attempt).
MAX_ITERATIONS = 10_000


class SeedTable(NamedTuple):
    """Deterministic in-limit configurations of a hand and the tip centres there."""

    configurations: np.ndarray  # (IK_SEEDS, nq); row 0 is hand.neutral()
    tips: np.ndarray  # (IK_SEEDS, n_fingers, 3) tip-sphere centres, hand frame


_SEED_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_POSE_TABLES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
# Pose tables kept per hand (one per frame and grid; the planner and the aiming use three).
_MAX_POSE_TABLES = 16


def _tip_frame_ids(hand) -> list[int]:
    return [hand.model.getFrameId(hand.fingers[name].tip_frame) for name in hand.grasping_fingers]


def seed_table(hand) -> SeedTable:
    """The hand's IK seed table, built on first use: ``IK_SEEDS`` configurations drawn uniformly
    within the joint limits by :func:`graspopt.workspace.sample_configurations` with a generator
    seeded 0, the first replaced by :meth:`Hand.neutral`, and their tip centres
    (:func:`graspopt.workspace.fingertip_samples`)."""
    table = _SEED_TABLES.get(hand)
    if table is None:
        qs = sample_configurations(hand, IK_SEEDS, np.random.default_rng(0))
        qs[0] = hand.neutral()
        tips, _ = fingertip_samples(hand, qs, hand.grasping_fingers)
        table = _SEED_TABLES[hand] = SeedTable(qs, tips)
    return table


def share_seed_table(hand, source) -> None:
    """Give ``hand`` the seed table of ``source``, a hand with the same model, limits and neutral
    pose (the copies :func:`graspopt.load_hand` makes), instead of building its own."""
    _SEED_TABLES[hand] = seed_table(source)


def solve_ik(hand, points, normals, q0=None, tol: float = 1e-6, max_iter: int = 60):
    r"""Joint angles that put each fingertip's surface on its contact point.

    The tip centre of finger ``i`` goes to :math:`t_i = r_i - \rho_i a_i`. The fingers are
    independent chains, each solved by Levenberg-Marquardt with the damping
    :math:`\lambda = \|e\|^2 + 10^{-9}` (Sugihara 2011),

    .. math:: \Delta q = (J^T J + \lambda I)^{-1} J^T e, \qquad
              q \leftarrow \mathrm{clip}(q + \Delta q, q_{lo}, q_{hi}),

    so every iterate respects the joint limits. A finger that stalls above ``tol`` restarts
    from the in-limit configurations of :func:`seed_table` whose tips lie nearest its target.
    Joints of no grasping finger keep their value in ``q0``.

    Parameters
    ----------
    hand : Hand
    points : (n_fingers, 3) float
        Contact points ``r_i``.
    normals : (n_fingers, 3) float
        Contact normals ``a_i`` (into the object; normalised here).
    q0 : (nq,) float, optional
        Starting configuration; :meth:`Hand.neutral` by default.
    tol : float
        Tip-centre distance (m) under which a finger counts as placed, ``> 0``.
    max_iter : int
        Iterations per attempt, ``1 ..`` :data:`MAX_ITERATIONS`.

    Returns
    -------
    q : (nq,) float
        The configuration, within the joint limits.
    ok : bool
        Whether every tip centre is within ``tol`` of its target.
    residual : float
        The largest tip-centre distance from its target (m).
    """
    r = as_hand(hand).check_points(points)
    a, norms = unit_rows(hand.check_points(normals, "normals"))
    if (norms < 1e-12).any():
        raise GraspError(f"normals[{int(np.argmin(norms))}] has zero length")
    tol = as_real(tol, "tol", low=0.0, low_open=True)
    max_iter = as_count(max_iter, "max_iter", low=1, high=MAX_ITERATIONS)
    radii = np.array([hand.fingers[name].tip_radius for name in hand.grasping_fingers], dtype=float)
    targets = r - radii[:, None] * a
    q_start = hand.neutral() if q0 is None else np.clip(hand.check_q(q0), hand.lower, hand.upper)
    finger_dofs = [hand.finger_dofs(name) for name in hand.grasping_fingers]
    seeds = seed_table(hand)
    # Restart order per finger: seeds whose tip is nearest the target first.
    order = np.argsort(np.linalg.norm(seeds.tips - targets[None], axis=2), axis=0)
    q = q_start.copy()
    if q0 is None:  # attempt 0 starts from the nearest seed
        for i, dofs in enumerate(finger_dofs):
            q[dofs] = seeds.configurations[order[0, i], dofs]
    best_q, best_err = _levenberg_marquardt(
        hand,
        q,
        targets,
        finger_dofs,
        seeds.configurations,
        order,
        offset=0 if q0 is None else 1,
        tol=tol,
        max_iter=max_iter,
    )
    residual = float(best_err.max())
    return best_q, bool(residual <= tol), residual


def _levenberg_marquardt(hand, q, targets, finger_dofs, seed_q, order, offset, tol, max_iter):
    """The fingers' damped least-squares iterations with restarts; the best ``q`` and errors.

    ``order[attempt - offset, i]`` is the seed finger ``i`` restarts from at ``attempt``.
    """
    import pinocchio as pin

    model = hand.model
    data = model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    frame_ids = _tip_frame_ids(hand)
    n = len(frame_ids)
    best_q = q.copy()
    best_err = np.full(n, math.inf)
    prev_err = np.full(n, math.inf)
    attempt = np.zeros(n, dtype=int)
    it = np.zeros(n, dtype=int)
    active = np.ones(n, dtype=bool)
    bounds = [(hand.lower[d], hand.upper[d], np.eye(d.size)) for d in finger_dofs]
    while active.any():
        pin.computeJointJacobians(model, data, q)
        for i in np.flatnonzero(active):
            fid, dofs = frame_ids[i], finger_dofs[i]
            err = targets[i] - pin.updateFramePlacement(model, data, fid).translation
            e = math.sqrt(np.dot(err, err))
            if e < best_err[i]:
                best_err[i] = e
                best_q[dofs] = q[dofs]
            it[i] += 1
            # No real progress over an iteration: a local minimum or a joint-limit corner.
            stalled = it[i] > 3 and e > 0.999 * prev_err[i]
            if e <= tol or stalled or it[i] > max_iter:
                if e <= tol or attempt[i] + 1 >= IK_ATTEMPTS:
                    active[i] = False
                    continue
                attempt[i] += 1
                q[dofs] = seed_q[order[attempt[i] - offset, i], dofs]
                prev_err[i], it[i] = math.inf, 0
                continue
            prev_err[i] = e
            J = pin.getFrameJacobian(model, data, fid, lwa)[:3, dofs]
            lo, hi, eye = bounds[i]
            damping = (e * e + 1e-9) * eye
            step = np.linalg.solve(J.T @ J + damping, J.T @ err)
            qi = q[dofs]
            new = qi + step
            if (new < lo).any() or (new > hi).any():
                # Joints at a limit that the step pushes further out are frozen and the step
                # recomputed with the others (an active set), so clipping does not stall it.
                blocked = ((qi <= lo) & (step < 0)) | ((qi >= hi) & (step > 0))
                if blocked.any():
                    J = J * ~blocked
                    step = np.linalg.solve(J.T @ J + damping, J.T @ err) * ~blocked
                new = np.clip(qi + step, lo, hi)
            q[dofs] = new
    return best_q, best_err


def move_tip(hand, q, finger: str, goal, tol: float = 1e-3, iterations: int = 15):
    r"""``q`` with grasping finger ``finger``'s tip centre moved to ``goal``, or None.

    A short local move from a solved posture, no restarts: damped least squares on the tip
    centre's position, :math:`\Delta q = J^T (J J^T + (10^{-6} + \|e\|^2) I)^{-1} e`, clipped to
    the joint limits, for at most ``iterations`` steps, given up early when a step at a joint limit
    barely helps (``_STALLED``). The sensor aiming backs the fingertips off the object with it
    (:func:`graspopt.vision.back_off_fingers`).

    Parameters
    ----------
    hand : Hand
    q : (nq,) float
        The starting configuration; only ``finger``'s joints change.
    finger : str
        A grasping finger.
    goal : (3,) float
        The tip centre's target, hand frame, metres.
    tol : float
        Distance (m) under which the tip counts as there.
    iterations : int

    Returns
    -------
    (nq,) float or None
        None when the tip ends farther than ``tol`` from ``goal``.

    Raises
    ------
    GraspError
        For a finger that is not a grasping finger, a bad ``q`` or ``goal``.
    """
    import pinocchio as pin
    from scipy.linalg import lapack

    if finger not in hand.fingers:
        raise GraspError(f"finger must be a grasping finger, one of {hand.grasping_fingers}; got {finger!r}")
    q = hand.check_q(q)  # a copy
    goal = as_vector(goal, "goal", 3)
    model, data = hand.model, thread_data(hand)[0]
    dofs, frame_id, lo, hi = _finger_chain(hand, finger)
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    # Pinocchio and LAPACK called directly: the hand's queries and np.linalg.solve cost ten times
    # the kinematics and the 3x3 solve themselves (the same values, bit for bit).
    previous, at_limit = np.inf, False
    for _ in range(iterations):
        pin.computeJointJacobians(model, data, q)
        error = goal - pin.updateFramePlacement(model, data, frame_id).translation
        squared = error @ error
        if squared <= tol**2:
            return q
        if at_limit and squared > (_STALLED * previous) ** 2:
            return None
        previous = np.sqrt(squared)
        J = pin.getFrameJacobian(model, data, frame_id, lwa)[:3, dofs]
        _, _, x, info = lapack.dgesv(J @ J.T + (1e-6 + squared) * _EYE3, error)
        if info:  # the damping keeps the matrix positive definite: only a non-finite J gets here
            raise SolverError(f"move_tip: singular damped system for finger {finger!r} at q = {q.tolist()}")
        moved = q[dofs] + J.T @ x
        clipped = np.minimum(np.maximum(moved, lo), hi)  # np.clip's values, without its overhead
        q[dofs] = clipped
        at_limit = bool((clipped != moved).any())
    pin.forwardKinematics(model, data, q)
    error = goal - pin.updateFramePlacement(model, data, frame_id).translation
    return q if error @ error <= tol**2 else None


def _finger_chain(hand, finger: str):
    """A grasping finger's v-indices ``(k,) int``, tip frame id and joint limits ``(k,)`` each, cached."""
    chains = _CHAINS.get(hand)
    if chains is None:
        chains = _CHAINS[hand] = {}
    if finger not in chains:
        dofs = np.asarray(hand.finger_dofs(finger))
        frame_id = hand.model.getFrameId(hand.fingers[finger].tip_frame)
        chains[finger] = (dofs, frame_id, np.asarray(hand.lower)[dofs], np.asarray(hand.upper)[dofs])
    return chains[finger]


_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()

# The damping term's identity, made once (read only).
_EYE3 = np.eye(3)
_EYE3.flags.writeable = False

# A tip move whose error falls by less than this factor in one step, at a joint limit, stalls: the
# goal is out of the finger's reach there, and the remaining steps would creep along the limit (the
# sensor aiming's back-offs in random 000-009's incircle plans: 528 of 702 moves failed, each after
# all 15 steps; of the 174 that succeed, 10 stall on the way and are given up).
_STALLED = 0.95


def joint_grid(hand, dofs, grid) -> np.ndarray:
    """A (ring, bend) grid over the limits of a finger's first two joints, ``(grid[0] * grid[1], 2)``.

    Infinite limits count as ``[-pi, pi]``; a first joint with a full turn of range leaves out the
    endpoint that repeats the start.
    """
    lo, hi = np.asarray(hand.lower)[dofs], np.asarray(hand.upper)[dofs]
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    rings = np.linspace(lo[0], hi[0], grid[0], endpoint=hi[0] - lo[0] < 2 * np.pi - 1e-9)
    bends = np.linspace(lo[1], hi[1], grid[1])
    return np.array([(ring, bend) for ring in rings for bend in bends])


def frame_pose_table(hand, frame: str, dofs, values: np.ndarray) -> np.ndarray:
    """Poses ``(m, 4, 4)`` of ``frame`` at the joint values ``values (m, 2)`` of ``dofs``, cached.

    A sensing finger's frame moves with its own two joints only (its chain starts at the palm), so
    the table does not depend on the rest of the configuration or on the target: it is computed
    once per hand, frame and grid instead of once per aim.
    """
    tables = _POSE_TABLES.get(hand)
    if tables is None or len(tables) >= _MAX_POSE_TABLES:
        tables = _POSE_TABLES[hand] = {}
    key = (frame, tuple(int(d) for d in dofs), values.shape, values.tobytes())
    table = tables.get(key)
    if table is None:
        q = hand.neutral()
        poses = []
        for row in values:
            q[dofs[:2]] = row
            poses.append(hand.frame_pose(q, frame))
        table = tables[key] = np.array(poses)
    return table
