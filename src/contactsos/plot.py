"""Slices of state space (Figs. 3, 5, 7): the inadmissible set, the verified component of
Ω₁ ∩ A containing the rest (flood fill on the slice grid), unverified disconnected parts of
Ω₁ ∩ A hatched, the boundaries of G_I and G_O. Functions take `ax` and return handles."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Variable
from scipy import ndimage

from .errors import ContactSOSError
from .poly import evaluate

GAP_TOL = 1e-9     # φ ≥ −GAP_TOL counts as admissible: slices on a contact surface (φ = 0)

__all__ = ["slice_states", "slice_grid", "plot_slice", "plot_safety_slice", "save_slice",
           "save_slices", "save_safety_slices", "coordinate_index"]


def coordinate_index(system, var) -> int:
    """Column of `var` in the state [q, v]."""
    if isinstance(var, Variable):
        for j, x in enumerate(system.q + system.v):
            if x.get_id() == var.get_id():
                return j
    raise ContactSOSError(f"{var!r} is not a coordinate of {system.name}: use one of "
                          f"{[x.get_name() for x in system.q + system.v]}")


def slice_states(system, axes, fixed=None, n=21):
    """The states of a 2-D slice (the grid of `slice_grid`).

    axes:  two (coordinate Variable of q or v, (lo, hi)) pairs;
    fixed: {Variable: value} for other coordinates (default: the rest q₀, zero velocity);
    n:     grid points per axis (an int or a pair).
    Returns X1, X2 (meshgrids, n2 × n1) and Q, V (rows in the meshgrid's order)."""
    if len(axes) != 2:
        raise ContactSOSError(f"a slice needs two axes, got {len(axes)}")
    n1, n2 = (n, n) if np.ndim(n) == 0 else n
    if min(n1, n2) < 2:
        raise ContactSOSError(f"a slice grid needs ≥ 2 points per axis, got {n}")
    base = np.concatenate([system.q0, np.zeros(system.n)])
    for var, val in (fixed or {}).items():
        base[coordinate_index(system, var)] = float(val)
    lines = []
    for var, (lo, hi) in axes:
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ContactSOSError(f"the range of {var} must be finite with lo < hi, got "
                                  f"({lo}, {hi})")
        lines.append((coordinate_index(system, var), np.linspace(lo, hi, n1 if not lines else n2)))
    if lines[0][0] == lines[1][0]:
        raise ContactSOSError("the two slice axes are the same coordinate")
    X1, X2 = np.meshgrid(lines[0][1], lines[1][1])
    S = np.tile(base, (X1.size, 1))
    S[:, lines[0][0]], S[:, lines[1][0]] = X1.ravel(), X2.ravel()
    return X1, X2, S[:, :system.n], S[:, system.n:]



def slice_grid(result, axes, fixed=None, n=201, limits=None, through=None):
    """Evaluate V, g_I, g_O and admissibility on a 2-D slice.

    axes:    two (coordinate Variable of q or v, (lo, hi)) pairs;
    fixed:   {Variable: value} for the other coordinates (default: the rest, zero velocity);
    through: optional map (Q, V) → (Q, V) of the slice's states onto a surface, e.g. the
             glider's tail on the wall (`perching_glider.figure5_slices`)."""
    sys = result.system
    (a1, r1), (a2, r2) = axes
    G1, G2, Q, Vv = slice_states(sys, axes, fixed, n)
    if through is not None:
        Q, Vv = through(Q, Vv)
    g1, g2 = G1[0], G2[:, 0]
    rest = {x.get_id(): val for x, val in zip(sys.q, sys.q0)}
    rest.update({x.get_id(): 0.0 for x in sys.v})
    X = sys.poly.states(Q, Vv)
    xs = sys.poly.x
    out = {"X1": G1, "X2": G2, "admissible": np.ones(G1.shape, bool)}
    for phi in sys.poly.phi:
        out["admissible"] &= (evaluate(phi, xs, X) >= -GAP_TOL).reshape(G1.shape)
    out["V"] = evaluate(result.V, xs, X).reshape(G1.shape)
    for key in ("g_I", "g_O"):
        P = getattr(result, key)
        out[key] = evaluate(P, xs, X).reshape(G1.shape) if P is not None else None
    sub = out["admissible"] & (out["V"] < 1)
    labels, _ = ndimage.label(sub)
    lab0 = labels[np.abs(g2 - rest[a2.get_id()]).argmin(), np.abs(g1 - rest[a1.get_id()]).argmin()]
    out["verified"] = labels == lab0 if lab0 else np.zeros_like(sub)
    out["unverified"] = sub & ~out["verified"]
    out["x"] = X
    return out


def plot_slice(result, axes, fixed=None, ax=None, n=201, equilibria=(), through=None,
               title=None):
    """Draw a slice like Fig. 3; returns a dict of matplotlib handles and the grid ("grid")."""
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    d = slice_grid(result, axes, fixed, n, through=through)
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
    ax.set_title(title or f"{result.system.name}: verified component of Ω₁ ∩ A (blue)")
    h["grid"] = d
    return h


def plot_safety_slice(result, axes, unsafe, energy_level=None, fixed=None, through=None,
                      ax=None, n=201, title=None):
    """A slice like Fig. 5: `plot_slice` (verified C ∩ A blue, G_I black) plus the unsafe
    sets (gray; `unsafe` as for `verify_safety`, rationals cleared exactly) and the energy
    level E = energy_level (green), e.g. the largest one that meets no unsafe set."""
    from .analysis.safety import unsafe_polynomials
    h = plot_slice(result, axes, fixed, ax=ax, n=n, through=through)
    ax, d = h["ax"], h["grid"]
    pm = result.system.poly
    bad = np.zeros(d["X1"].shape, bool)
    for us in unsafe_polynomials(result.system, unsafe).values():
        inside = np.ones(d["X1"].shape, bool)
        for u in us:
            inside &= (evaluate(u, pm.x, d["x"]) >= 0).reshape(d["X1"].shape)
        bad |= inside
    h["unsafe"] = ax.contourf(d["X1"], d["X2"], bad.astype(float), levels=[0.5, 1.5],
                              colors=["0.45"], alpha=0.6)
    if energy_level is not None and pm.energy is not None:
        E = evaluate(pm.energy, pm.x, d["x"]).reshape(d["X1"].shape)
        h["energy"] = ax.contour(d["X1"], d["X2"], E, levels=[energy_level], colors="g",
                                 linewidths=1.5)
    ax.set_title(title or f"{result.system.name}: C ∩ A (blue), G_I (black), unsafe (gray)"
                 + (f", E = {energy_level:.3g} (green)" if energy_level is not None else ""))
    return h


def _panels(ax, count: int, size):
    """The figure and `count` axes to draw on: those of `ax` (an Axes or a sequence of
    `count` Axes, which the caller owns: it is neither laid out, titled nor closed here), or
    `count` new axes side by side on a new Figure that is not registered with pyplot, so
    that writing it needs no display, no backend selection and no `plt.close`. Returns
    (figure, axes, created)."""
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    if ax is None:
        fig = Figure(figsize=(size[0] * count, size[1]))
        return fig, fig.subplots(1, count, squeeze=False)[0], True
    axs = [ax] if isinstance(ax, Axes) else list(ax)
    if len(axs) != count:
        raise ContactSOSError(f"{count} slice(s) need {count} axes, got {len(axs)}")
    return axs[0].figure, axs, False


def _write(fig, path, created: bool):
    """Save `fig` as PNG; a figure made here (`_panels`) is laid out first."""
    if created:
        fig.tight_layout()
    fig.savefig(path, dpi=120)
    return path


def save_safety_slices(result, path, slices, unsafe, energy_level=None, ax=None):
    """Write `plot_safety_slice` panels side by side as PNG (Fig. 5). slices: dicts with
    "axes" and optionally "fixed", "through", "title". ax: optional Axes, one per slice
    (see `_panels`), to draw into and save instead of a new figure."""
    fig, axs, created = _panels(ax, len(slices), (6, 4.8))
    for panel, spec in zip(axs, slices):
        plot_safety_slice(result, spec["axes"], unsafe, energy_level, fixed=spec.get("fixed"),
                          through=spec.get("through"), ax=panel, title=spec.get("title"))
    if created:
        names = ", ".join(unsafe) if isinstance(unsafe, dict) else "X_u"
        level = f", E = {energy_level:.3g} green" if energy_level is not None else ""
        fig.suptitle(f"{result.system.name}, ρ = {result.rho:.4g}: C ∩ A (blue) avoids "
                     f"{names} (gray); inadmissible red, G_I black{level}")
    return _write(fig, path, created)


def save_slice(result, path, axes=None, fixed=None, ax=None):
    """Write the example's default slice as PNG: two positions with velocities zero (Fig. 3),
    or, with one kept position, its phase plane (position and velocity). ax: optional Axes
    to draw into and save instead of a new figure."""
    sys = result.system
    if axes is None:   # the first and last kept coordinates around the rest (Fig. 3)
        ignored = {y.get_id() for y in sys.ignore}
        kept = [(j, x) for j, x in enumerate(sys.q) if x.get_id() not in ignored]
        (j1, x1), (j2, x2) = kept[-1], kept[0]
        axes = [(x1, (sys.q0[j1] - 1.0, sys.q0[j1] + 1.0)),
                (x2, (sys.q0[j2] - 0.1, sys.q0[j2] + 0.3)) if j2 != j1 else
                (sys.v[j1], (-2.0, 2.0))]
    return save_slices(result, path, [{"axes": axes, "fixed": fixed}], ax=ax)


def save_slices(result, path, slices, overlays=(), ax=None):
    """Write `plot_slice` panels side by side as PNG. slices: dicts with "axes" and
    optionally "fixed", "through", "title" (e.g. `examples.stool.stool_slices`). overlays:
    per panel None or a function of its axis drawn on top (e.g. `simcheck.overlay_region`).
    ax: optional Axes, one per slice (see `_panels`), to draw into and save instead of a new
    figure."""
    fig, axs, created = _panels(ax, len(slices), (6, 4.5))
    draws = list(overlays) + [None] * (len(slices) - len(overlays))
    for panel, spec, draw in zip(axs, slices, draws):
        plot_slice(result, spec["axes"], spec.get("fixed"), ax=panel,
                   through=spec.get("through"), title=spec.get("title"))
        if draw is not None:
            draw(panel)
    if len(slices) > 1 and created:
        fig.suptitle(f"{result.system.name}: verified component of Ω₁ ∩ A (blue); "
                     "inadmissible red, G_I black, G_O magenta")
    return _write(fig, path, created)
