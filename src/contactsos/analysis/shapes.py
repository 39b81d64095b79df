"""Inner and outer shapes g_I, g_O ({g ≤ 1}) in the analysis state (paper §IV-B)."""

from __future__ import annotations

import warnings
import weakref
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import Polynomial

from ..errors import ModelError
from ..landscape import Landscape, derive
from ..model import ContactSystem
from ..poly import quadratic_form_matrix
from ..sampling import box_widths
from ..poly import evaluate
from .common import fixed_polynomial, power_of_two

__all__ = ["shape_polynomial", "quadratic_matrix", "diagonal_shape", "sampling_widths",
           "containment_limit", "frame_scale", "lifted_scale", "Shapes", "default_shapes"]


@dataclass(frozen=True)
class Shapes:
    """The shapes an analysis uses when the caller gives none: `inner` (G_I up to ρ) and
    `outer` (G_O) as Polynomials in x, `source` ("declared" by the system, "derived" from
    its energy by `landscape.derive`, or "unit ball" when neither is possible) and a
    one-line `note` saying which (results carry it in their stats, the CLI prints it)."""
    inner: Polynomial
    outer: Polynomial
    source: str
    note: str


POOR_LEVEL = 0.9    # a derived G_O whose boundary falls below this × E* is warned about
_DERIVED: "weakref.WeakKeyDictionary[ContactSystem, Shapes]" = weakref.WeakKeyDictionary()


def default_shapes(system: ContactSystem, need=("inner", "outer")) -> Shapes:
    """The system's declared shapes; else energy-matched ones derived from its potential
    (`landscape.derive`: half-axes where the energy reaches the critical level E*, G_O
    through the pass); else the unit ball in x, with a warning that says why. Nothing is
    derived when the shapes in `need` are declared (the other is then None if missing)."""
    declared = system.shapes or {}
    if all(key in declared for key in need):
        return Shapes(declared.get("inner"), declared.get("outer"), "declared",
                      "shapes declared by the system")
    if system not in _DERIVED:
        _DERIVED[system] = _derived_or_unit(system)
    found = _DERIVED[system]
    return Shapes(declared.get("inner", found.inner), declared.get("outer", found.outer),
                  found.source if not declared else "declared and " + found.source,
                  found.note)


def _derived_or_unit(system: ContactSystem) -> Shapes:
    recipe = derive(system)
    if recipe is not None:
        if recipe.level < POOR_LEVEL:
            warnings.warn(f"{system.name}: {recipe.describe()} — the derived G_O's boundary "
                          f"dips below {POOR_LEVEL} E*, so regions stay small; declare "
                          "shapes= (or pass inner=, outer=) for this model", stacklevel=3)
        return Shapes(diagonal_shape(system, recipe.inner), diagonal_shape(system, recipe.outer),
                      "derived", recipe.describe())
    why = ("its energy is unknown and C(q, 0) is not a gradient" if not
           Landscape(system).conservative else
           "no other equilibrium or escape is reachable from the rest (no critical level "
           "E*)")
    note = (f"shapes: the unit ball in x, since {why}; pass inner= and outer= (or declare "
            "shapes= on the system) for a region of your own")
    warnings.warn(f"{system.name}: {note}", stacklevel=3)
    unit = sum((Polynomial(x * x) for x in system.poly.x), Polynomial())
    return Shapes(unit, unit, "unit ball", note)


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
    """G with P ≡ xᵀGx over the analysis state x (`poly.quadratic_form_matrix`), else None."""
    return quadratic_form_matrix(P, system.poly.x, system.poly.ideal.pairs)


def sampling_widths(system: ContactSystem, g_O: Polynomial | None) -> dict:
    """Half-widths of the box around {g_O ≤ 1} (θ bounds for angle pairs)."""
    if g_O is None:
        return {}
    G = quadratic_matrix(system, g_O)
    return {} if G is None else box_widths(G, system.poly.x, system.poly.ideal.pairs)


def containment_limit(system: ContactSystem, shape: Polynomial, g_O: Polynomial) -> float:
    """The largest ρ with {shape ≤ ρ} ⊆ {g_O ≤ 1} for quadratic forms (1/λ_max(G_O, S));
    beyond it G_I would leave G_O. Falls back to 1 for non-quadratic shapes."""
    S, O = quadratic_matrix(system, shape), quadratic_matrix(system, g_O)
    if S is None or O is None or np.min(np.linalg.eigvalsh(S)) <= 0:
        return 1.0
    L = np.linalg.cholesky(S)
    Li = np.linalg.inv(L)
    return float(1.0 / np.max(np.linalg.eigvalsh(Li @ O @ Li.T)))


def frame_scale(system: ContactSystem, shape: Polynomial | None) -> tuple:
    """((variable id, d), ...): every translation and velocity scaled by the half-width of
    the box around {shape ≤ 1}, rounded to a power of two — the frame x = d·x̂ in which that
    set is within √2 of the unit ball per axis, and whose change of variables is exact in
    binary floating point (docs/exact_rimless_wheel.md). () without a bounded shape."""
    angle_ids = {v.get_id() for pair in system.poly.ideal.pairs for v in pair}
    return tuple((vid, power_of_two(w)) for vid, w in sampling_widths(system, shape).items()
                 if vid not in angle_ids)


def lifted_scale(system: ContactSystem) -> float:
    """max |H⁻¹f| at the rest over f = C and every contact's J_iᵀ, J_f,iᵀ (at least 1), as a
    power of two: the typical size of the lifted z (the glider's ≈ 13 → 16), by which they
    are scaled."""
    pm = system.poly
    rest = np.zeros((1, len(pm.x)))
    at = lambda rows: np.array([[evaluate(P, pm.x, rest)[0] for P in row] for row in rows])
    F = [pm.C] + list(pm.J) + [row for Jf in pm.J_f for row in Jf]
    return power_of_two(max(1.0, float(np.max(np.abs(np.linalg.solve(at(pm.H), at(F).T))))))

