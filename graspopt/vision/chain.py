"""A sensing finger's frame as a product of exponentials of its joints' screws, vectorised.

A sensing finger's frame moves with the finger's own revolute joints alone (its chain starts at
the palm), so its pose at joint values ``theta (k,)`` is, with the joints' axes ``omega_j`` through
points ``c_j`` taken at a reference configuration ``theta^0`` where the frame's pose is ``T^0``,

.. math::  T(\\theta) = E_1 E_2 \\cdots E_k T^0, \\qquad
           E_j = \\begin{pmatrix} R(\\omega_j, \\theta_j - \\theta^0_j) & (I - R) c_j \\\\ 0 & 1
           \\end{pmatrix}

(Lynch & Park, *Modern Robotics*, 4.1). The axes come from the frame's Jacobian at ``theta^0``
(column ``j``: ``(omega_j \\times (o - c_j), omega_j)``) and the product is checked against the
hand's own kinematics at a few configurations before it is used. Aiming evaluates it for all its
starts at once (:func:`graspopt.vision.point_finger`) instead of one Pinocchio call per start and
iteration.
"""

from __future__ import annotations

import functools
import weakref

import numpy as np


def _cross_rows(a, b):
    """``np.cross(a, b)`` of ``(..., 3)`` arrays (broadcast), by the same products and differences
    bit for bit, without its per-call overhead (two thirds of a one-target :meth:`pointing_roots`)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _rotations(axis, angles):
    """Rotations ``(s, 3, 3)`` by ``angles (s,)`` about the unit ``axis (3,)`` (Rodrigues)."""
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    s, c = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


class SensorChain:
    """The pose of one frame moved by revolute joints ``dofs`` alone, for many joint values at once.

    Build with :func:`sensor_chain`, which checks the product against the hand's kinematics.
    """

    def __init__(self, hand, frame: str, dofs, q_ref):
        self.dofs = np.asarray(dofs)
        q_ref = np.array(q_ref, dtype=float)
        self.theta_ref = q_ref[self.dofs].copy()
        self.T_ref = hand.frame_pose(q_ref, frame)
        J = hand.frame_jacobian(q_ref, frame)[:, self.dofs]
        self.axes = J[3:].T.copy()  # (k, 3) omega_j
        # v_j = omega_j x (o - c_j): the point of the axis nearest the frame's origin is o + omega_j x v_j.
        self.points = self.T_ref[:3, 3] + np.cross(self.axes, J[:3].T)
        # For axis_residuals, transposed to act on rows: E_j = I + sin A_j + (1 - cos) B_j in homogeneous
        # coordinates, A_j = [[K_j, -K_j c_j], [0, 0]], B_j = [[K_j^2, -K_j^2 c_j], [0, 0]].
        k = len(self.dofs)
        self._A_t, self._B_t = np.zeros((k, 4, 4)), np.zeros((k, 4, 4))
        for j, (w, c) in enumerate(zip(self.axes, self.points, strict=True)):
            K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
            for M, S in ((self._A_t[j], K), (self._B_t[j], K @ K)):
                M[:3, :3], M[3, :3] = S.T, -(S @ c)
        self._eye4 = np.eye(4)
        self._rows_ref = np.zeros((2 + 2 * k, 4))
        self._rows_ref[0, :3], self._rows_ref[1] = self.T_ref[:3, 2], np.r_[self.T_ref[:3, 3], 1.0]

    def poses(self, theta):
        """Rotations ``(s, 3, 3)`` and origins ``(s, 3)`` of the frame at joint values ``theta (s, k)``,
        and the joints' current axes and points ``(s, k, 3)`` each (the Jacobian's screws)."""
        theta = np.atleast_2d(theta)
        n = len(theta)
        R, t = np.broadcast_to(np.eye(3), (n, 3, 3)), np.zeros((n, 3))
        axes, points = np.empty((n, len(self.dofs), 3)), np.empty((n, len(self.dofs), 3))
        for j, (axis, point) in enumerate(zip(self.axes, self.points, strict=True)):
            # The joint's screw moved by the joints before it.
            axes[:, j] = R @ axis
            points[:, j] = R @ point + t
            Rj = _rotations(axis, theta[:, j] - self.theta_ref[j])
            tj = point - Rj @ point
            R, t = R @ Rj, t + np.einsum("sij,sj->si", R, tj)
        return R @ self.T_ref[:3, :3], np.einsum("sij,j->si", R, self.T_ref[:3, 3]) + t, axes, points

    def axis_residuals(self, theta, target):
        """The part ``e (s, 3)`` of ``d = target - o`` off the frame's ``+z`` axis, its derivative
        ``(s, 3, k)`` in the joints, and ``z . d (s,)`` (the target in front when positive); the
        module docstring of :mod:`graspopt.vision.aiming` has the formulas.

        The frame's axis and origin and their derivatives are carried through the joints from the
        last to the first as homogeneous rows of one array (directions ``(v, 0)``, the origin
        ``(o, 1)``), each joint's ``E_j = I + sin(theta_j) A_j + (1 - cos(theta_j)) B_j`` moving the
        rows it moves at once (:meth:`poses` is the same product, as matrices): the derivatives of
        ``z`` and ``o`` in joint ``j`` are ``A_j (z, 0) = omega_j x z`` and
        ``A_j (o, 1) = omega_j x (o - c_j)`` taken at joint ``j``, then moved by the joints before it.
        """
        theta = np.atleast_2d(theta)
        k = len(self.dofs)
        delta = (theta - self.theta_ref)[:, :, None, None]
        sin, versine = np.sin(delta), 1.0 - np.cos(delta)
        # Rows: z, o, then (dz_j, do_j) for the joints already applied, the last joint first.
        rows = np.repeat(self._rows_ref[None], len(theta), axis=0)
        for j in range(k - 1, -1, -1):
            m = 2 + 2 * (k - 1 - j)
            moved = rows[:, :m] @ (self._eye4 + sin[:, j] * self._A_t[j] + versine[:, j] * self._B_t[j])
            rows[:, :m] = moved
            rows[:, m : m + 2] = moved[:, :2] @ self._A_t[j]
        z, o = rows[:, 0, :3], rows[:, 1, :3]
        dz, do = rows[:, 2::2, :3][:, ::-1], rows[:, 3::2, :3][:, ::-1]  # (s, k, 3), the first joint first
        d = target - o
        along = (z * d).sum(axis=1)
        e = d - z * along[:, None]
        # -(I - z z^T) do_j - dz_j (z . d) - z (d . dz_j), as (s, 3, k)
        de = (
            -do
            + ((do * z[:, None]).sum(axis=2) - (dz * d[:, None]).sum(axis=2))[:, :, None] * z[:, None]
            - dz * along[:, None, None]
        )
        return e, de.transpose(0, 2, 1), along

    @functools.cached_property
    def pan_tilt(self) -> bool:
        """Whether the chain is a pan-tilt: two joints, the frame's ``+z`` axis perpendicular to the
        second joint's axis and meeting it (to 1e-9 m), so that :meth:`pointing_roots` applies."""
        if len(self.dofs) != 2:
            return False
        o, z = self.T_ref[:3, 3], self.T_ref[:3, 2]
        w2, c2 = self.axes[1], self.points[1]
        return bool(abs(z @ w2) < 1e-9 and abs(np.cross(z, w2) @ (c2 - o)) < 1e-9)

    def pointing_roots(self, targets):
        """Every joint pair ``(theta_1, theta_2)`` putting the frame's axis line through each target,
        either way along it, in closed form (Paden-Kahan subproblems; :attr:`pan_tilt` chains only).

        The axis is perpendicular to the second joint's axis and meets it at ``b``, so it sweeps the
        plane through ``b`` normal to ``omega_2``. The first joint turns the target into that plane,

        .. math::  \\omega_2 \\cdot \\big(R(\\omega_1, -r)(p - c_1) + c_1 - b\\big) = 0
                   \\iff A \\cos r + B \\sin r = C,

        two roots ``r`` (none when ``|C| > \\sqrt{A^2 + B^2}``); then the second joint turns ``z``
        onto ``+-(p' - b)``, ``p'`` the turned target.

        Parameters
        ----------
        targets : (n, 3) float
            Points in the hand frame.

        Returns
        -------
        (n, 4, 2) float
            Joint values (the reference's plus the turns, not wrapped into any limits): the two
            first-joint roots, each with the second joint pointing ``+z`` towards the turned target
            and away from it; NaN where the first joint has no root.
        """
        targets = np.atleast_2d(np.asarray(targets, dtype=float))
        (w1, w2), c1 = self.axes, self.points[0]
        o_ref, z_ref = self.T_ref[:3, 3], self.T_ref[:3, 2]
        b = o_ref + z_ref * (z_ref @ (self.points[1] - o_ref))
        u = targets - c1
        along_ring = np.outer(u @ w1, w1)
        across = u - along_ring
        w1_u = _cross_rows(w1, u)
        A, B, C = across @ w2, -(w1_u @ w2), (b - c1 - along_ring) @ w2
        rho = np.hypot(A, B)
        with np.errstate(invalid="ignore", divide="ignore"):
            half = np.arccos(np.where(rho > np.abs(C), C / rho, np.nan))
        rings = np.arctan2(B, A)[:, None] + np.array([1.0, -1.0]) * half[:, None]  # (n, 2)
        cos, sin = np.cos(rings)[..., None], np.sin(rings)[..., None]
        moved = (along_ring + c1)[:, None] + cos * across[:, None] - sin * w1_u[:, None]  # (n, 2, 3)
        v = moved - b
        v /= np.linalg.norm(v, axis=2, keepdims=True)
        # The angle about omega_2 from z to +-v: atan2(omega_2 . (z x v), z . v), and pi past it.
        bend = np.arctan2(_cross_rows(z_ref, v) @ w2, v @ z_ref)  # (n, 2)
        roots = np.empty((len(targets), 2, 2, 2))
        roots[..., 0] = rings[..., None]
        roots[:, :, 0, 1], roots[:, :, 1, 1] = bend, bend + np.pi
        return self.theta_ref + roots.reshape(len(targets), 4, 2)


_CHAINS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def sensor_chain(hand, frame: str, dofs) -> SensorChain | None:
    """The :class:`SensorChain` of ``frame`` and ``dofs``, cached per hand; None when the product of
    exponentials does not reproduce the hand's kinematics to 1e-9 (a joint not revolute, or a joint
    outside ``dofs`` moving the frame), for a caller to use the hand's kinematics instead."""
    key = (frame, tuple(int(d) for d in dofs))
    chains = _CHAINS.setdefault(hand, {})
    if key not in chains:
        chain = SensorChain(hand, frame, dofs, hand.neutral())
        rng = np.random.default_rng(0)
        lo, hi = np.asarray(hand.lower)[chain.dofs], np.asarray(hand.upper)[chain.dofs]
        q = hand.neutral()
        ok = True
        for _ in range(4):
            theta = rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi))
            q[chain.dofs] = theta
            # A joint outside ``dofs`` must not move the frame: other joints at random values too.
            others = np.setdiff1d(np.arange(hand.nq), chain.dofs)
            q[others] = rng.uniform(np.maximum(hand.lower, -1.0), np.minimum(hand.upper, 1.0))[others]
            R, o, _, _ = chain.poses(theta[None])
            T = hand.frame_pose(q, frame)
            ok &= bool(np.abs(R[0] - T[:3, :3]).max() < 1e-9 and np.abs(o[0] - T[:3, 3]).max() < 1e-9)
        chains[key] = chain if ok else None
    return chains[key]
