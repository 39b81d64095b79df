"""Resting bodies: the energy barrier of tipping over a support, and slices that stand on the
lowest contact."""

from __future__ import annotations

import math

import numpy as np


def tipping_barrier(height: float, lever: float) -> tuple[float, float]:
    """A body whose centre of mass is `height` above and `lever` inside a support point
    (planar) or edge (3D) tips about it. Returns (rise, angle): how far the centre of mass
    rises until it is straight above the support, and the rotation that takes it there."""
    return math.hypot(height, lever) - height, math.atan2(lever, height)


def on_lowest_contact(system, height: int):
    """A `through` map for slice plots (`plot.slice_grid`): shift q[height] (a coordinate in
    which every gap is z + …, e.g. the body's height) by −min_i φ_i, so each state rests on
    its lowest contact instead of penetrating or floating."""
    def lowered(Q, V):
        Q = Q.copy()
        Q[:, height] -= np.array([system.gaps(q).min() for q in Q])
        return Q, V
    return lowered
