"""Inner and outer shapes g_I, g_O ({g ≤ 1}) in the analysis state (paper §IV-B)."""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Polynomial

from ..errors import ModelError
from ..model import ContactSystem
from .common import fixed_polynomial

__all__ = ["shape_polynomial", "quadratic_matrix", "diagonal_shape", "sampling_widths",
           "containment_limit"]


def shape_polynomial(system: ContactSystem, shape, what: str) -> Polynomial:
    """A shape given as an expression in q, v (sin/cos allowed), a Polynomial in x, or a
    symmetric matrix G over x (g = xᵀGx). Must vanish at the rest."""
    pm = system.poly
    if isinstance(shape, np.ndarray) and shape.dtype != object:
        G = np.asarray(shape, dtype=float)
        n = len(pm.x)
        if G.shape != (n, n):
            raise ModelError(f"{what} matrix must be {n}×{n} over x = {list(pm.x)}, got "
                             f"{G.shape}")
        P = Polynomial()
        for i in range(n):
            for j in range(n):
                if G[i, j]:
                    P += Polynomial(G[i, j] * pm.x[i] * pm.x[j])
        return pm.ideal.reduce(P)
    P = fixed_polynomial(system, shape, what=what, shift=False)
    c0 = P.EvaluatePartial({x: 0.0 for x in pm.x}).ToExpression().Evaluate()
    if abs(c0) > 1e-12:
        raise ModelError(f"{what} must vanish at the rest (its value there is {c0:.3g}); "
                         "the region {g ≤ 1} must contain the equilibrium")
    return P


def diagonal_shape(system: ContactSystem, half_axes: dict) -> Polynomial:
    """Σ (x_i / a_i)² with half-axes keyed by analysis-state variable name."""
    pm = system.poly
    names = {x.get_name(): x for x in pm.x}
    unknown = set(half_axes) - set(names)
    if unknown:
        raise ModelError(f"half-axes name {sorted(unknown)}; the state is {sorted(names)}")
    P = Polynomial()
    for name, a in half_axes.items():
        P += Polynomial(names[name] * names[name] / float(a) ** 2)
    return P


def quadratic_matrix(system: ContactSystem, P: Polynomial) -> np.ndarray | None:
    """G with P ≡ xᵀGx on the circles s² + w² = 2w, else None. A reduced quadratic shape
    holds w's square as 2w − s², so a term a·w is read back as (a/2)(s² + w²)."""
    pm = system.poly
    idx = pm.index
    n = len(pm.x)
    G = np.zeros((n, n))
    partner = {w.get_id(): s for s, w in pm.ideal.pairs}
    for mono, coeff in P.monomial_to_coefficient_map().items():
        powers = list(mono.get_powers().items())
        c = coeff.Evaluate()
        if mono.total_degree() == 1 and powers[0][0].get_id() in partner:
            w, s_ = powers[0][0], partner[powers[0][0].get_id()]
            G[idx[w.get_id()], idx[w.get_id()]] += c / 2
            G[idx[s_.get_id()], idx[s_.get_id()]] += c / 2
            continue
        if mono.total_degree() != 2:
            return None
        if len(powers) == 1:
            i = idx[powers[0][0].get_id()]
            G[i, i] += c
        else:
            i, j = idx[powers[0][0].get_id()], idx[powers[1][0].get_id()]
            G[i, j] += c / 2
            G[j, i] += c / 2
    return G


def sampling_widths(system: ContactSystem, g_O: Polynomial | None) -> dict:
    """Half-widths of the box around {g_O ≤ 1} (θ bounds for angle pairs)."""
    if g_O is None:
        return {}
    G = quadratic_matrix(system, g_O)
    if G is None or np.min(np.linalg.eigvalsh(G)) <= 0:
        return {}
    widths = np.sqrt(np.diag(np.linalg.inv(G)))
    pm = system.poly
    out = {x.get_id(): float(w) for x, w in zip(pm.x, widths)}
    for s, w in pm.ideal.pairs:
        bs, bw = out[s.get_id()], out[w.get_id()]
        th = min(np.arcsin(min(1.0, bs)) if bs < 1 else np.pi,
                 np.arccos(max(-1.0, 1 - bw)) if bw < 2 else np.pi)
        out[s.get_id()] = th
    return out


def containment_limit(system: ContactSystem, shape: Polynomial, g_O: Polynomial) -> float:
    """The largest ρ with {shape ≤ ρ} ⊆ {g_O ≤ 1} for quadratic forms (1/λ_max(G_O, S));
    beyond it G_I would leave G_O. Falls back to 1 for non-quadratic shapes."""
    S, O = quadratic_matrix(system, shape), quadratic_matrix(system, g_O)
    if S is None or O is None or np.min(np.linalg.eigvalsh(S)) <= 0:
        return 1.0
    L = np.linalg.cholesky(S)
    Li = np.linalg.inv(L)
    return float(1.0 / np.max(np.linalg.eigvalsh(Li @ O @ Li.T)))
