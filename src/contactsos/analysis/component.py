"""The set a regional certificate certifies: the connected component C of
Ω₁ ∩ A ∩ G_O that contains the rest (Theorems 2 and 4; Ω₁ = {V ≤ 1}), as a membership
query in the system's coordinates (`Result.certified`).

A state is in C when a path joins it to the rest inside Ω₁ ∩ A ∩ G_O. The query exhibits
one: first the velocities shrink to zero along a straight segment, then the configuration
joins a node of a grid over the analysed coordinates (angles over the whole circle,
translations over G_O's box) whose nodes in Ω₁ ∩ A ∩ G_O at rest are labelled into
components, the rest's component being C at v = 0. Every segment is checked at dense
points, so True means such a path was found at this resolution (within the grid's
resolution, a numerical statement, not a proof); False means the state is outside
Ω₁ ∩ A ∩ G_O or no path was found."""

from __future__ import annotations

import itertools
import weakref

import numpy as np
from scipy import ndimage

from ..poly import evaluate
from .shapes import sampling_widths

__all__ = ["Component", "component"]

GRID_NODES = 200_000
SEGMENT_POINTS = 24
TOL = 1e-9


class Component:
    """C of one certificate (module docstring): `contains(Q, Vel)` → bool per row."""

    def __init__(self, system, V, g_O, g_I=None):
        self.system, self.V, self.g_O = system, V, g_O
        pm = system.poly
        self.pm = pm
        self.coords = [c for c in pm.coords if c.kind != "ignored"]
        self.axes = self._axes(sampling_widths(system, g_O if g_O is not None else g_I))
        self.labels, self.rest_label = self._label()

    # ----------------------------------------------------------------- the grid
    def _axes(self, widths) -> list:
        d = max(1, len(self.coords))
        per = max(9, int(round(GRID_NODES ** (1.0 / d))))
        axes = []
        for c in self.coords:
            if c.kind == "angle":
                axes.append(np.linspace(-np.pi, np.pi, per + per % 2, endpoint=False))
            else:
                half = 4.0 * widths.get(c.vars[0].get_id(), 0.25) if self.g_O is None else \
                    widths.get(c.vars[0].get_id(), 1.0)
                axes.append(np.linspace(-half, half, per + 1 - per % 2))
        return axes

    def inside(self, Q, Vel) -> np.ndarray:
        """Ω₁ ∩ A ∩ G_O, pointwise."""
        X = self.pm.states(Q, Vel)
        ok = evaluate(self.V, self.pm.x, X) <= 1 + TOL
        if self.g_O is not None:
            ok &= evaluate(self.g_O, self.pm.x, X) <= 1 + TOL
        for phi in self.pm.phi:
            ok &= evaluate(phi, self.pm.x, X) >= -TOL
        return ok

    def _nodes(self, index_rows) -> np.ndarray:
        Q = np.tile(self.system.q0, (len(index_rows), 1))
        for k, c in enumerate(self.coords):
            Q[:, c.index] += self.axes[k][index_rows[:, k]]
        return Q

    def _label(self):
        shape = tuple(len(a) for a in self.axes)
        idx = np.indices(shape).reshape(len(shape), -1).T
        Q = self._nodes(idx)
        ok = self.inside(Q, np.zeros_like(Q)).reshape(shape)
        labels, _ = ndimage.label(ok)
        for k, c in enumerate(self.coords):          # the circle closes on itself
            if c.kind == "angle":
                _merge(labels, np.take(labels, 0, axis=k), np.take(labels, -1, axis=k))
        rest = tuple(int(np.argmin(np.abs(a))) for a in self.axes)
        return labels, int(labels[rest])

    # ---------------------------------------------------------------- the query
    def _segment_inside(self, A, B, VA, VB) -> np.ndarray:
        ok = np.ones(len(A), dtype=bool)
        for t in np.linspace(0.0, 1.0, SEGMENT_POINTS):
            ok &= self.inside(A + t * (B - A), VA + t * (VB - VA))
        return ok

    def contains(self, Q, Vel) -> np.ndarray:
        Q, Vel = np.atleast_2d(Q).astype(float), np.atleast_2d(Vel).astype(float)
        zero = np.zeros_like(Vel)
        ok = self._segment_inside(Q, Q, Vel, zero)         # velocities to rest
        if self.rest_label == 0:
            return np.zeros(len(Q), dtype=bool)
        joined = np.zeros(len(Q), dtype=bool)
        base = self._nearest(Q)
        for offset in itertools.product((0, -1, 1), repeat=len(self.axes)):
            todo = ok & ~joined
            if not todo.any():
                break
            idx = self._shifted(base[todo], np.array(offset))
            if idx is None:
                continue
            idx, valid = idx
            lab = self.labels[tuple(idx.T)]
            cand = valid & (lab == self.rest_label)
            rows = np.flatnonzero(todo)[cand]
            if rows.size:
                node = self._nodes(idx[cand])
                z = zero[rows]
                joined[rows] = self._segment_inside(Q[rows], node, z, z)
        return ok & joined

    def _nearest(self, Q) -> np.ndarray:
        cols = []
        for k, c in enumerate(self.coords):
            a = self.axes[k]
            d = Q[:, c.index] - self.system.q0[c.index]
            if c.kind == "angle":
                d = (d + np.pi) % (2 * np.pi) - np.pi
            step = a[1] - a[0]
            cols.append(np.rint((d - a[0]) / step).astype(int))
        return np.column_stack(cols) if cols else np.zeros((len(Q), 0), int)

    def _shifted(self, idx, offset):
        idx = idx + offset
        valid = np.ones(len(idx), dtype=bool)
        for k, c in enumerate(self.coords):
            n = len(self.axes[k])
            if c.kind == "angle":
                idx[:, k] %= n
            else:
                valid &= (idx[:, k] >= 0) & (idx[:, k] < n)
                idx[:, k] = np.clip(idx[:, k], 0, n - 1)
        return idx, valid


def _merge(labels, a, b) -> None:
    """Relabel so that components touching across a periodic seam share one label."""
    pairs = {(int(x), int(y)) for x, y in zip(a.ravel(), b.ravel()) if x and y and x != y}
    parent = {}

    def find(x):
        while parent.get(x, x) != x:
            x = parent[x]
        return x

    for x, y in pairs:
        rx, ry = find(x), find(y)
        if rx != ry:
            parent[max(rx, ry)] = min(rx, ry)
    for x in list(parent):
        labels[labels == x] = find(x)


_CACHE: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def component(result) -> Component:
    """The (cached) component of a regional, safety or control result."""
    if result not in _CACHE:
        _CACHE[result] = Component(result.system, result.V, result.g_O, result.g_I)
    return _CACHE[result]
