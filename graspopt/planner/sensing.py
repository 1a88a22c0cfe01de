"""The sensing stage of a candidate's evaluation: the contact normals measured by the hand's sensor.

Before the grasp, with the grasping fingers backed off their contacts
(:func:`graspopt.vision.back_off_fingers`), the sensing fingers aim the simulated cross-laser
sensor at each contact and measure it with the full error model, the hand's own links occluding;
a failed measurement is retried from the next aiming (:func:`graspopt.vision.measure_contact`).
Each contact is measured once per placement and the measurement reused by every candidate that
shares it; a contact the sensor cannot measure rejects them all, with the sensor's reason.
"""

from __future__ import annotations

import numpy as np

from .result import Rejection

# The eye's (ring, bend) posture grid the planner aims on: half the resolution of the sensor's
# default (72, 19). On random 000-019 (paper hand, both methods) it takes 8-10 % less CPU time over the
# vision plans, with the same grasps and fewer failed measurements (incircle's vision_failed
# evaluations 22 -> 16, SOCP's 17 -> 15): the best-scored postures :func:`graspopt.vision.aimings`
# tries are spread wider, so fewer of them share one occluded view. The median normal error of the
# grasps' measurements rises from 0.28 to 0.30 deg.
_EYE_GRID = (36, 10)


class Sensing:
    """Measurements of contact points on the placed object, cached per placement and contact.

    Parameters
    ----------
    hand : Hand
        With sensing fingers ``"eye"`` and ``"laser"``.
    placed_meshes : sequence of trimesh.Trimesh
        The object in each placement, hand frame (each carries its own ray-casting scene).
    noise_px : float
        Stripe-centre noise of the sensor, pixels (``errors.stripe_px``).
    rng : numpy.random.Generator
        The sensor's errors.
    errors : SensorErrors, optional
        The sensor's error model; :class:`graspopt.vision.SensorErrors`'s defaults otherwise.
    """

    def __init__(self, hand, placed_meshes, noise_px: float, rng, errors=None):
        from dataclasses import replace

        from ..vision import SensorErrors

        self.hand, self.placed_meshes, self.rng = hand, placed_meshes, rng
        self.errors = replace(SensorErrors() if errors is None else errors, stripe_px=float(noise_px))
        # (placement, contact) -> (measurement, q of the sensing fingers), or the Rejection
        self._measured: dict[tuple, object] = {}

    def measure(self, k: int, q, points, normals, contact_ids):
        """The sensor's measurement of each contact (``points``, ``normals`` the mesh's, inward),
        aimed from ``q`` on.

        Returns
        -------
        (measurements, q with the sensing fingers at the last measurement, None), or
        (None, None, Rejection)
        """
        from ..vision import measure_contact

        placed = self.placed_meshes[k]
        q_sense = np.array(q, dtype=float)
        measurements = []
        for i, (target, normal, contact) in enumerate(zip(points, normals, contact_ids, strict=True)):
            key = (k, int(contact))
            cached = self._measured.get(key)
            if cached is None:
                # From the grasp's posture of the grasping fingers (backed off for this contact's
                # beams), the sensing fingers' last one.
                start = merge_sensing(self.hand, q, q_sense)
                m, q_sense, why = measure_contact(
                    self.hand,
                    target,
                    placed,
                    start,
                    errors=self.errors,
                    rng=self.rng,
                    normal=normal,
                    eye_grid=_EYE_GRID,
                )
                cached = self._measured[key] = (
                    (m, q_sense.copy()) if m is not None else Rejection("vision_failed", f"{i}: {why}")
                )
            if isinstance(cached, Rejection):
                return None, None, cached
            measurements.append(cached[0])
            q_sense = cached[1]
        return tuple(measurements), q_sense, None

    def rejected_contacts(self, k: int, n_contacts: int) -> np.ndarray:
        """``(n_contacts,)`` bool: the contacts of placement ``k`` the sensor could not measure."""
        rejected = np.zeros(n_contacts, dtype=bool)
        for (placement, contact), measured in self._measured.items():
            if placement == k and isinstance(measured, Rejection):
                rejected[contact] = True
        return rejected

    def known_failure(self, k: int, contact_ids) -> Rejection | None:
        """The :class:`Rejection` of the first contact of the candidate the sensor could not
        measure, or None."""
        for c in contact_ids:
            measured = self._measured.get((k, int(c)))
            if isinstance(measured, Rejection):
                return measured
        return None


def merge_sensing(hand, q_grasp, q_sensing):
    """Grasping-finger joints from ``q_grasp``, sensing-finger joints from ``q_sensing``."""
    q = np.array(q_grasp, dtype=float)
    for name in hand.sensors:
        idx = hand.finger_dofs(name)
        q[idx] = q_sensing[idx]
    return q
