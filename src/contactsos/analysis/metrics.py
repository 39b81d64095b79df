"""How big is a verified region? Figures to compare certificates (README's results table).

- `trace_GI`: Trace G_I in the frame where the system's default G_O is the unit ball — the
  paper's volume proxy is −Trace G_I (§IV-B); smaller trace, larger G_I.
- `volume`: a Monte Carlo volume of the certified inner set G_I ∩ G_O ∩ A ∩ Ω₁ in the
  system's own coordinates (ignored ones left out), sampled in the box around G_I ∩ G_O.
- `max_energy`: the largest total energy (above the rest) seen inside it."""

from __future__ import annotations

import numpy as np

from .result import Result
from .shapes import quadratic_matrix, sampling_widths, shape_polynomial

__all__ = ["region_metrics"]


def _unit_frame_weights(system) -> np.ndarray | None:
    outer = (system.shapes or {}).get("outer")
    if outer is None:
        return None
    G = quadratic_matrix(system, shape_polynomial(system, outer, "outer"))
    return None if G is None else np.sqrt(np.diag(np.linalg.inv(G)))


def region_metrics(result: Result, n: int = 200_000, seed: int = 0) -> dict:
    """Trace G_I, sampled volume and largest energy of a regional result's inner set."""
    if result.g_I is None or result.V is None:
        raise ValueError("region_metrics needs a regional result with V and g_I")
    system = result.system
    pm = system.poly
    out = {}
    GI = quadratic_matrix(system, result.g_I)
    w = _unit_frame_weights(system)
    if GI is not None and w is not None:
        out["trace_GI"] = float(np.sum(w ** 2 * np.diag(GI)))
    wo, wi = sampling_widths(system, result.g_O), sampling_widths(system, result.g_I)
    widths = {k: min(wo.get(k, np.inf), wi.get(k, np.inf)) for k in set(wo) | set(wi)}
    rng = np.random.default_rng(seed)
    Q = np.tile(system.q0, (n, 1))
    box = 1.0
    for c in pm.coords:
        if c.kind == "ignored":
            continue
        h = widths[c.vars[0].get_id()]
        Q[:, c.index] += rng.uniform(-h, h, n)
        box *= 2 * h
    Vel = np.zeros((n, system.n))
    for j, v in enumerate(system.v):
        if v.get_id() in widths:
            h = widths[v.get_id()]
            Vel[:, j] = rng.uniform(-h, h, n)
            box *= 2 * h
    inside = result.inner_contains(Q, Vel)
    out.update(samples=n, inside=int(inside.sum()), volume=float(box * inside.mean()))
    if pm.energy is not None and inside.any():
        from ..poly import evaluate
        E = evaluate(pm.energy, pm.x, pm.states(Q[inside], Vel[inside]))
        out["max_energy"] = float(E.max())
    return out
