"""Slices of state space (Figs. 3, 5, 7): the inadmissible set, the verified component of
Ω₁ ∩ A containing the rest (flood fill on the slice grid), unverified disconnected parts of
Ω₁ ∩ A hatched, the boundaries of G_I and G_O. Functions take `ax` and return handles."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .poly import evaluate

__all__ = ["slice_grid", "plot_slice", "save_slice"]


def slice_grid(result, axes, fixed=None, n=201, limits=None):
    """Evaluate V, g_I, g_O and admissibility on a 2-D slice.

    axes:   two (coordinate Variable of q or v, (lo, hi)) pairs;
    fixed:  {Variable: value} for the other coordinates (default: the rest, zero velocity)."""
    sys = result.system
    (a1, r1), (a2, r2) = axes
    g1, g2 = np.linspace(*r1, n), np.linspace(*r2, n)
    G1, G2 = np.meshgrid(g1, g2)
    base = {x.get_id(): val for x, val in zip(sys.q, sys.q0)}
    base.update({x.get_id(): 0.0 for x in sys.v})
    rest = dict(base)
    for var, val in (fixed or {}).items():
        base[var.get_id()] = float(val)
    Q = np.tile([base[x.get_id()] for x in sys.q], (G1.size, 1))
    Vv = np.tile([base[x.get_id()] for x in sys.v], (G1.size, 1))
    for var, grid in ((a1, G1), (a2, G2)):
        for j, x in enumerate(sys.q):
            if x.get_id() == var.get_id():
                Q[:, j] = grid.ravel()
        for j, x in enumerate(sys.v):
            if x.get_id() == var.get_id():
                Vv[:, j] = grid.ravel()
    X = sys.poly.states(Q, Vv)
    xs = sys.poly.x
    out = {"X1": G1, "X2": G2, "admissible": np.ones(G1.shape, bool)}
    for phi in sys.poly.phi:
        out["admissible"] &= (evaluate(phi, xs, X) >= 0).reshape(G1.shape)
    out["V"] = evaluate(result.V, xs, X).reshape(G1.shape)
    for key in ("g_I", "g_O"):
        P = getattr(result, key)
        out[key] = evaluate(P, xs, X).reshape(G1.shape) if P is not None else None
    sub = out["admissible"] & (out["V"] < 1)
    labels, _ = ndimage.label(sub)
    lab0 = labels[np.abs(g2 - rest[a2.get_id()]).argmin(), np.abs(g1 - rest[a1.get_id()]).argmin()]
    out["verified"] = labels == lab0 if lab0 else np.zeros_like(sub)
    out["unverified"] = sub & ~out["verified"]
    return out


def plot_slice(result, axes, fixed=None, ax=None, n=201, equilibria=()):
    """Draw a slice like Fig. 3; returns a dict of matplotlib handles."""
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    d = slice_grid(result, axes, fixed, n)
    X1, X2 = d["X1"], d["X2"]
    h = {"ax": ax}
    h["inadmissible"] = ax.contourf(X1, X2, (~d["admissible"]).astype(float), levels=[0.5, 1.5],
                                    colors=["#d62728"], alpha=0.35)
    h["verified"] = ax.contourf(X1, X2, d["verified"].astype(float), levels=[0.5, 1.5],
                                colors=["#1f77b4"], alpha=0.45)
    if d["unverified"].any():
        h["unverified"] = ax.contourf(X1, X2, d["unverified"].astype(float),
                                      levels=[0.5, 1.5], colors="none", hatches=["//"])
    if d["g_I"] is not None:
        h["G_I"] = ax.contour(X1, X2, d["g_I"], levels=[1.0], colors="k", linewidths=1.5)
    if d["g_O"] is not None:
        h["G_O"] = ax.contour(X1, X2, d["g_O"], levels=[1.0], colors="m", linewidths=1.5)
    for (p1, p2, label) in equilibria:
        ax.plot([p1], [p2], "k*", ms=10)
        ax.annotate(label, (p1, p2), textcoords="offset points", xytext=(5, 5))
    (a1, _), (a2, _) = axes
    ax.set_xlabel(a1.get_name())
    ax.set_ylabel(a2.get_name())
    ax.set_title(f"{result.system.name}: verified component of Ω₁ ∩ A (blue)")
    return h


def save_slice(result, path, axes=None, fixed=None):
    """Write the example's default slice (positions, velocities zero) as PNG."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    sys = result.system
    if axes is None:   # the first and last kept coordinates around the rest (Fig. 3)
        ignored = {y.get_id() for y in sys.ignore}
        kept = [(j, x) for j, x in enumerate(sys.q) if x.get_id() not in ignored]
        (j1, x1), (j2, x2) = kept[-1], kept[0]
        axes = [(x1, (sys.q0[j1] - 1.0, sys.q0[j1] + 1.0)),
                (x2, (sys.q0[j2] - 0.1, sys.q0[j2] + 0.3))]
    fig, ax = plt.subplots(figsize=(6, 4.5))
    plot_slice(result, axes, fixed, ax=ax)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
