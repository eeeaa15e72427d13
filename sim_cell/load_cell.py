"""The load cell inside the object: grip force along the squeeze axis, from contact forces."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def squeeze_force(
    contacts: Sequence[tuple], finger_links: Sequence[set[int]], squeeze_axis: np.ndarray
) -> float:
    """Compressive force (N) between the fingers, as a load cell on the squeeze axis reads it.

    contacts: pybullet getContactPoints(bodyA=object, bodyB=gripper body) tuples.
    finger_links: link indices of each of the two fingers.
    squeeze_axis: unit vector (world) from finger 0 towards finger 1.
    Each finger's push on the object is projected on the axis; the cell in the middle
    reads the smaller of the two (the rest accelerates the object or rests on friction).
    """
    push = np.zeros(2)
    for c in contacts:
        link_b, normal_on_b, normal_force = c[4], np.asarray(c[7]), c[9]
        force_on_object = normal_force * normal_on_b
        along = float(force_on_object @ squeeze_axis)
        for f, links in enumerate(finger_links):
            if link_b in links:
                # Finger 0 pushes along +axis, finger 1 along -axis.
                push[f] += along if f == 0 else -along
    return float(max(min(push[0], push[1]), 0.0))
