"""Tipping a rigid body over a support point or edge: the energy barrier of a resting body."""

from __future__ import annotations

import math


def tipping_barrier(height: float, lever: float) -> tuple[float, float]:
    """A body whose centre of mass is `height` above and `lever` inside a support point
    (planar) or edge (3D) tips about it. Returns (rise, angle): how far the centre of mass
    rises until it is straight above the support, and the rotation that takes it there."""
    return math.hypot(height, lever) - height, math.atan2(lever, height)
