"""How big is a verified region? Figures to compare certificates (README's results table,
`contactsos report`).

- `trace_GI`: Trace G_I in the frame where the system's default G_O is the unit ball — the
  paper's volume proxy is −Trace G_I (§IV-B); smaller trace, larger G_I.
- `volume`, `max_energy`: a Monte Carlo volume of the inner set G_I ∩ G_O ∩ A ∩ Ω₁ in the
  system's own coordinates (ignored ones left out), sampled in the box around G_I ∩ G_O,
  and the largest total energy (above the rest) seen inside it.
- `volume_C`, `max_energy_C`: the same for what the theorem certifies, the component C of
  Ω₁ ∩ A ∩ G_O at the rest (`Result.certified`), sampled in G_O's box (issue 23: G_I is
  only C's inner ellipsoid, and C can reach far past it).
- `E_star`, `max_energy_ratio`, `max_energy_ratio_C`: the critical level E* of the rest
  (`landscape.critical_level`) and the largest energies over it, when there is one."""

from __future__ import annotations

import numpy as np

from ..landscape import critical_level
from ..poly import evaluate
from .result import Result
from .shapes import quadratic_matrix, sampling_widths, shape_polynomial

__all__ = ["region_metrics"]


def _unit_frame_weights(system) -> np.ndarray | None:
    outer = (system.shapes or {}).get("outer")
    if outer is None:
        return None
    G = quadratic_matrix(system, shape_polynomial(system, outer, "outer"))
    return None if G is None else np.sqrt(np.diag(np.linalg.inv(G)))


def _box_samples(system, widths: dict, n: int, rng):
    """n states uniform in the box of half-widths `widths` around the rest (ignored
    coordinates at rest): (Q, Vel, the box's volume)."""
    Q, Vel, box = np.tile(system.q0, (n, 1)), np.zeros((n, system.n)), 1.0
    for c in system.poly.coords:
        if c.kind != "ignored":
            h = widths[c.vars[0].get_id()]
            Q[:, c.index] += rng.uniform(-h, h, n)
            box *= 2 * h
    for j, v in enumerate(system.v):
        if v.get_id() in widths:
            h = widths[v.get_id()]
            Vel[:, j] = rng.uniform(-h, h, n)
            box *= 2 * h
    return Q, Vel, box


def _figures(system, inside, Q, Vel, box, E_star, tag="") -> dict:
    """Volume, sample count and largest energy (over E* when known) of one sampled set."""
    out = {f"inside{tag}": int(inside.sum()), f"volume{tag}": float(box * inside.mean())}
    pm = system.poly
    if pm.energy is not None and inside.any():
        E = float(evaluate(pm.energy, pm.x, pm.states(Q[inside], Vel[inside])).max())
        out[f"max_energy{tag}"] = E
        if E_star:
            out[f"max_energy_ratio{tag}"] = E / E_star
    return out


def region_metrics(result: Result, n: int = 200_000, seed: int = 0) -> dict:
    """Trace G_I and the sampled figures of G_I and of C (module docstring)."""
    if result.g_I is None or result.V is None:
        raise ValueError("region_metrics needs a regional result with V and g_I")
    system = result.system
    out: dict = {"samples": n}
    GI = quadratic_matrix(system, result.g_I)
    w = _unit_frame_weights(system)
    if GI is not None and w is not None:
        out["trace_GI"] = float(np.sum(w ** 2 * np.diag(GI)))
    critical = critical_level(system) if system.poly.energy is not None else None
    E_star = critical.E_star if critical is not None else None
    if E_star:
        out["E_star"] = E_star
    wo, wi = sampling_widths(system, result.g_O), sampling_widths(system, result.g_I)
    both = {k: min(wo.get(k, np.inf), wi.get(k, np.inf)) for k in set(wo) | set(wi)}
    rng = np.random.default_rng(seed)
    Q, Vel, box = _box_samples(system, both, n, rng)
    out.update(_figures(system, result.inner_contains(Q, Vel), Q, Vel, box, E_star))
    if wo and result.verified:                   # C ⊆ G_O: its box holds C
        Q, Vel, box = _box_samples(system, wo, n, rng)
        out.update(_figures(system, result.certified(Q, Vel), Q, Vel, box, E_star, "_C"))
    return out
