"""What must be proved: the conditions of Theorem 4 as polynomial positivity on basic
semialgebraic sets. Plain data; nothing here knows about a solver.

A `Condition` says  p(x) ≥ 0  for all x with  g_k(x) ≥ 0,  h_l(x) = 0  (and the circle ideal
of the angle coordinates). p and the g_k may hold decision variables linearly (a Lyapunov
candidate with unknown coefficients); the S-procedure that proves it is chosen in `sos`.

Conditions produced (paper numbering):
  positivity    V − ε‖x‖² ≥ 0 on A                                   (30), (33)
  continuous    −∇Vᵀ[q̇; H⁻¹(Bu − C)] ≥ 0 on A, i.e. (9) or (35) with u
  contact i     −∂V/∂v H⁻¹(J_iᵀ + J_f,iᵀ λ_T,i) ≥ 0 on D_i           (19) on (20)–(25)
  boundary      V − 1 ≥ 0 on A ∩ {g_O = 1}                            (33)
  inner         1 − V ≥ 0 on A ∩ G_I (INITIALIZE of Algorithm 1), or
                g_I − 1 ≥ 0 on A ∩ G_O ∖ Ω₁                           (33)
  unsafe j      V − 1 ≥ 0 on A ∩ X_u,j                                (34)

Friction enters (19) affinely in λ_T, so for a planar contact the default `friction="edges"`
imposes (19) at the two cone edges λ_T = ∓μ, each on its slip-sign half (J_f v ≥ 0 resp. ≤ 0):
exactly equivalent to (20)–(25) with one fewer indeterminate and no equality (24). For a 3D
contact the cone's edge is a circle: λ_T = μu, u = (1 − w, s) with s² + w² − 2w = 0 (a
quotient-ring pair, like an angle's), on {u·J_f v ≤ 0, u₁(J_f v)₂ − u₂(J_f v)₁ = 0}. Sliding
(J_f v ≠ 0) leaves u = −J_f v/‖J_f v‖ only, the λ_T of (26)–(29); sticking leaves the whole
circle, whose convex hull is the disc ‖λ_T‖ ≤ μ of (27), and an affine p ≥ 0 on a disc iff
on its boundary. So this is (26)–(29) exactly, with no free λ_T and no degree-5 (28).
`friction="indeterminate"` keeps λ_T as the paper writes it.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Polynomial, Variable

from .errors import ModelError
from .model import ContactSystem
from .poly import CircleIdeal

__all__ = ["Condition", "Claim", "claim_conditions", "lyapunov_conditions",
           "lifted_variables", "boundary_condition", "inner_condition",
           "inner_containment_condition", "unsafe_condition", "unsafe_conditions",
           "quadratic_form", "FRICTION_MODES", "KINDS", "INNER_FORMS", "EPS_MIN"]

FRICTION_MODES = ("edges", "indeterminate")
KINDS = ("global", "region", "safety", "control")
INNER_FORMS = ("sublevel", "containment")
EPS_MIN = 1e-6        # least positivity margin relative to ‖V‖_max that a check accepts:
                      # ten times the identity tolerance (`sos.check.RES_TOL`), which could
                      # absorb a smaller one
INNER_LABEL = "g_I ≤ 1"       # the label of G_I's constraint in `inner_condition`
UNSAFE_PREFIX = "V ≥ 1 on unsafe set "   # an `unsafe_condition`'s name, before the set's


@dataclass(frozen=True, eq=False)
class Condition:
    """p ≥ 0 on {g_k ≥ 0} ∩ {h_l = 0} (modulo the circle ideal)."""
    name: str
    kind: str
    p: Polynomial
    inequalities: tuple = ()          # tuple[Polynomial]
    equalities: tuple = ()            # tuple[Polynomial]
    indeterminates: tuple = ()        # tuple[Variable]: x plus any λ_T
    ideal: CircleIdeal = field(default_factory=CircleIdeal)
    labels: tuple = ()                # readable names of the inequalities
    eq_labels: tuple = ()
    equation: str = ""                # the paper's equation numbers
    auxiliary: tuple = ()             # indeterminates that are not state (λ_T of (26)–(29))

    def __repr__(self):
        return (f"Condition({self.name!r}, deg p={self.p.TotalDegree()}, "
                f"{len(self.inequalities)} inequalities, {len(self.equalities)} equalities)")


def quadratic_form(G, x) -> Polynomial:
    """xᵀ G x as a Polynomial (G numeric or of decision variables)."""
    G = np.asarray(G, dtype=object)
    n = len(x)
    total = Polynomial(0.0)
    for i in range(n):
        for j in range(n):
            if isinstance(G[i, j], (int, float, np.floating)) and G[i, j] == 0:
                continue
            total += Polynomial(G[i, j] * x[i] * x[j], list(x))
    return total


def _dot(a, b) -> Polynomial:
    return sum((ai * bi for ai, bi in zip(a, b)), Polynomial(0.0))


def _admissible(system: ContactSystem, skip: int | None = None):
    pm = system.poly
    gs, labels = [], []
    for j, (phi, name) in enumerate(zip(pm.phi, system.contact_names)):
        if j != skip:
            gs.append(phi)
            labels.append(f"φ({name}) ≥ 0")
    return gs, labels


def _region(region):
    """(g's, labels) for G_O = {g_O ≤ 1}: 1 − g_O ≥ 0; nothing for a global analysis."""
    if region is None:
        return [], []
    return [1 - region], ["g_O ≤ 1"]


_LIFTED = weakref.WeakKeyDictionary()


def lifted_variables(system: ContactSystem) -> tuple:
    """Indeterminates z = H⁻¹f for `lyapunov_conditions(lift=...)`, one per velocity; the
    same Variables on every call for one system, so that compile options keyed by their ids
    (a scale of z) fit every condition built with them."""
    if system not in _LIFTED:
        _LIFTED[system] = tuple(Variable(f"z_{v.get_name()}") for v in system.poly.velocities)
    return _LIFTED[system]


def lyapunov_conditions(system: ContactSystem, V: Polynomial, *, region: Polynomial = None,
                        controller=None, eps: float = 1e-3, positivity: str | None = "local",
                        friction: str = "edges", lift: tuple = ()) -> list[Condition]:
    """Theorem 4's conditions for V on A (or A ∩ G_O when `region` = g_O is given).

    controller: closed-loop input u(x), a sequence of Polynomials in x (35); None for u = 0.
    positivity: "local": V − ε‖x‖² ≥ 0 (on a bounded G_O); "global": V·(1 + ‖x‖²) − ε‖x‖² ≥ 0,
        i.e. V ≥ α(‖x‖) with the class-K α(r) = ε r²/(1 + r²), which a linear potential
        (m g z) satisfies on A; None for safety (34), where V need not be positive.
    lift: H⁻¹f in (9) and (19) is cleared by det H (default), or, given indeterminates z
        (`lifted_variables`), lifted: ∂V/∂v H⁻¹f becomes ∂V/∂v z on {H z = f} (z auxiliary,
        solved for when sampling) — the same conditions (H ≻ 0), of lower degree when H
        depends on q, as z enters linearly instead of through adj(H)·f.
    """
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction must be one of {FRICTION_MODES}, got {friction!r}")
    pm = system.poly
    x = list(pm.x)
    n = system.n
    ideal = pm.ideal
    reduce = ideal.reduce
    g_reg, l_reg = _region(region)
    g_adm, l_adm = _admissible(system)
    dVdv = [V.Differentiate(vj) for vj in pm.velocities]
    z = tuple(lift)
    if z and len(z) != n:
        raise ValueError(f"lift needs one variable per velocity ({n}), got {len(z)}")
    Z = [Polynomial(zj) for zj in z]

    def times_Hinv(f):
        """(w, d, equalities, labels) with d·H⁻¹f = w on the equalities: (adj(H) f, det H)
        cleared, or (z, 1) on {H z = f} lifted."""
        if not z:
            return pm.Hinv_times(f), pm.detH, (), ()
        return (Z, Polynomial(1.0), tuple(reduce(_dot(pm.H[j], Z) - f[j]) for j in range(n)),
                tuple(f"(H z − f)_{j} = 0" for j in range(n)))
    out = []

    if positivity not in ("local", "global", None):
        raise ValueError(f"positivity must be 'local', 'global' or None, got {positivity!r}")
    if positivity:
        norm2 = sum((Polynomial(xi * xi) for xi in x), Polynomial(0.0))
        lower = V - eps * norm2 if positivity == "local" else V * (1 + norm2) - eps * norm2
        out.append(Condition("V positive", "positivity", reduce(lower),
                             tuple(g_adm + g_reg), (), tuple(x), ideal,
                             tuple(l_adm + l_reg), (), "(30)"))

    # continuous evolution (9)/(35): −[∂V/∂pos · q̇ · det H + ∂V/∂v · adj(H)(Bu − C)] ≥ 0
    force = [-c for c in pm.C]
    if controller is not None:
        u = list(controller)
        if len(u) != pm.B.shape[1]:
            raise ValueError(f"controller has {len(u)} entries, B has {pm.B.shape[1]} columns")
        force = [f + _dot(pm.B[i], u) for i, f in enumerate(force)]
    vdot_num, det, bind, bind_l = times_Hinv(force)
    pos_part = sum((V.Differentiate(xv) * pm.qdot[xv.get_id()] for xv in pm.positions),
                   Polynomial(0.0))
    pdot = reduce(-(pos_part * det + _dot(dVdv, vdot_num)))
    out.append(Condition("continuous dynamics", "continuous", pdot, tuple(g_adm + g_reg), bind,
                         tuple(x) + z, ideal, tuple(l_adm + l_reg), bind_l,
                         "(35)" if controller is not None else "(9)", auxiliary=z))

    # impacts and contact forces (19)–(25), one contact at a time (Theorem 4)
    v = [Polynomial(vj) for vj in pm.velocities]
    for i, (c, name) in enumerate(zip(system.contacts, system.contact_names)):
        Jv = _dot(pm.J[i], v)
        Jfv = [_dot(row, v) for row in pm.J_f[i]]
        g_other, l_other = _admissible(system, skip=i)
        common_g = [-1 * Jv] + g_other + g_reg
        common_l = [f"J v ≤ 0 at {name}"] + l_other + l_reg

        def contact_p(lam_T):
            """(19)'s p for generalized force J_iᵀ + J_f,iᵀ λ_T, with its lift equalities."""
            gen = [pm.J[i][k] + sum((pm.J_f[i][d, k] * lam_T[d] for d in range(len(lam_T))),
                                    Polynomial(0.0)) for k in range(n)]
            w, _, eqs, eq_l = times_Hinv(gen)
            return reduce(-1 * _dot(dVdv, w)), eqs, eq_l

        if c.dim == 0:
            p, eqs, eq_l = contact_p([])
            out.append(Condition(f"impact at {name}", "contact", p,
                                 tuple(common_g), eqs + (pm.phi[i],), tuple(x) + z, ideal,
                                 tuple(common_l), eq_l + (f"φ({name}) = 0",),
                                 "(19)–(21), (25)", auxiliary=z))
        elif c.dim == 1 and friction == "edges":
            for lam, slip in ((-c.mu, +1), (c.mu, -1)):
                sign = "+" if slip > 0 else "−"
                p, eqs, eq_l = contact_p([Polynomial(lam)])
                out.append(Condition(
                    f"impact at {name}, slip {sign}", "contact", p,
                    tuple(common_g + [slip * Jfv[0]]), eqs + (pm.phi[i],), tuple(x) + z, ideal,
                    tuple(common_l + [f"J_f v {'≥' if slip > 0 else '≤'} 0 at {name}"]),
                    eq_l + (f"φ({name}) = 0",), "(19)–(25), λ_T at a cone edge",
                    auxiliary=z))
        elif friction == "edges":            # 3D: λ_T = μu on the cone's edge circle
            s, w = pm.slip     # p and the constraints are linear in u: already reduced
            u = [Polynomial(1.0) - Polynomial(w), Polynomial(s)]
            p, eqs, eq_l = contact_p([c.mu * ui for ui in u])
            out.append(Condition(
                f"impact at {name}", "contact", p, tuple(common_g + [-1 * _dot(u, Jfv)]),
                eqs + (pm.phi[i], u[0] * Jfv[1] - u[1] * Jfv[0]),
                tuple(x) + pm.slip + z, CircleIdeal(ideal.pairs + (pm.slip,)),
                tuple(common_l + [f"u·J_f v ≤ 0 at {name}"]),
                eq_l + (f"φ({name}) = 0", "u ∥ J_f v"),
                "(19)–(21), (25)–(29), λ_T = μu on the cone's edge", auxiliary=pm.slip + z))
        else:
            lam = [Variable(f"lamT_{name}_{d}") for d in range(c.dim)]
            L = [Polynomial(li) for li in lam]
            cone = c.mu ** 2 - _dot(L, L)
            g = common_g + [-1 * Jfv[d] * L[d] for d in range(c.dim)] + [cone]
            lab = common_l + [f"(J_f v)_{d} λ_T,{d} ≤ 0" for d in range(c.dim)] + ["‖λ_T‖ ≤ μ"]
            h = [pm.phi[i]] + [cone * Jfv[d] for d in range(c.dim)]
            hl = [f"φ({name}) = 0"] + [f"(μ² − ‖λ_T‖²)(J_f v)_{d} = 0" for d in range(c.dim)]
            if c.dim == 2:
                h.append(L[0] * Jfv[1] - L[1] * Jfv[0])
                hl.append("λ_T ∥ −J_f v")
            p, eqs, eq_l = contact_p(L)
            out.append(Condition(f"impact at {name}", "contact", p, tuple(g),
                                 eqs + tuple(h), tuple(x) + tuple(lam) + z, ideal, tuple(lab),
                                 eq_l + tuple(hl),
                                 "(19)–(25)" if c.dim == 1 else "(19)–(21), (25)–(29)",
                                 auxiliary=tuple(lam) + z))
    return out


def boundary_condition(system: ContactSystem, V: Polynomial, g_O: Polynomial) -> Condition:
    """V ≥ 1 on A ∩ {g_O = 1} (33): the component of Ω₁ ∩ A at the rest stays inside G_O."""
    pm = system.poly
    g, l = _admissible(system)
    return Condition("V ≥ 1 on ∂G_O", "boundary", pm.ideal.reduce(V - 1), tuple(g),
                     (pm.ideal.reduce(g_O - 1),), tuple(pm.x), pm.ideal, tuple(l),
                     ("g_O = 1",), "(33)")


def inner_condition(system: ContactSystem, V: Polynomial, g_I: Polynomial) -> Condition:
    """V ≤ 1 on A ∩ G_I, G_I = {g_I ≤ 1} (Algorithm 1, INITIALIZE; bisection on ρ)."""
    pm = system.poly
    g, l = _admissible(system)
    return Condition("V ≤ 1 on G_I", "inner", pm.ideal.reduce(1 - V),
                     tuple(g + [pm.ideal.reduce(1 - g_I)]), (), tuple(pm.x), pm.ideal,
                     tuple(l + [INNER_LABEL]), (), "Alg. 1")


def inner_containment_condition(system: ContactSystem, V: Polynomial, g_I: Polynomial,
                                region: Polynomial = None) -> Condition:
    """g_I ≥ 1 on A ∖ Ω₁ (33), on A ∩ G_O ∖ Ω₁ when `region` = g_O is given — the compact
    form a quartic V needs (a quadratic g_I cannot dominate σ·(V − 1) at infinity), which
    certifies G_I ∩ G_O ∩ A ⊆ Ω₁. The inequality V − 1 ≥ 0 needs a fixed multiplier or a
    fixed V (bilinear otherwise)."""
    pm = system.poly
    g, l = _admissible(system)
    g_reg, l_reg = _region(region)
    return Condition("g_I ≥ 1 outside Ω₁", "inner", pm.ideal.reduce(g_I - 1),
                     tuple(g + [pm.ideal.reduce(V - 1)] + g_reg), (), tuple(pm.x), pm.ideal,
                     tuple(l + ["V ≥ 1"] + l_reg), (), "(33)")


def unsafe_condition(system: ContactSystem, V: Polynomial, unsafe, name: str,
                     region: Polynomial = None) -> Condition:
    """V ≥ 1 on A ∩ X_u with X_u = {u_k ≥ 0} (34); on A ∩ G_O ∩ X_u when `region` = g_O is
    given, which suffices: V ≥ 1 on ∂G_O keeps the certified component C inside G_O, so
    C ∩ X_u ⊆ G_O ∩ X_u, where V ≥ 1."""
    pm = system.poly
    g, l = _admissible(system)
    g_reg, l_reg = _region(region)
    u = [pm.ideal.reduce(p) for p in unsafe]
    return Condition(f"{UNSAFE_PREFIX}{name}", "unsafe", pm.ideal.reduce(V - 1),
                     tuple(g + u + g_reg), (), tuple(pm.x), pm.ideal,
                     tuple(l + [f"{name}[{k}] ≥ 0" for k in range(len(u))] + l_reg), (), "(34)")


def _degree_in(p: Polynomial, ids: set) -> int:
    return max((sum(k for v, k in m.get_powers().items() if v.get_id() in ids)
                for m in p.monomial_to_coefficient_map()), default=0)


def unsafe_conditions(system: ContactSystem, V: Polynomial, sets: dict,
                      region: Polynomial = None) -> list[Condition]:
    """V ≥ 1 on A ∩ X_u,j (34) (∩ G_O for `region` = g_O) for every unsafe set, each proved
    as (1 + ‖y‖²)^k (V − 1) ≥ 0 with the smallest k ≥ 0 that lets the weighted V match the
    growth of its u_k in the non-angle coordinates y: an equivalent condition, as the weight
    is positive. Without it no certificate can exist when some u_k outgrows V (σ_k u_k
    would have to stay below V − 1 as ‖y‖ → ∞ on X_u)."""
    pm = system.poly
    angle_ids = {x.get_id() for pair in pm.ideal.pairs for x in pair}
    y = [x for x in pm.x if x.get_id() not in angle_ids]
    ids = {x.get_id() for x in y}
    norm = sum((Polynomial(x * x) for x in y), Polynomial(1.0))
    out = []
    for name, us in sets.items():
        cond = unsafe_condition(system, V, us, name, region)
        k = math.ceil(max(_degree_in(u, ids) - _degree_in(V, ids) for u in us) / 2)
        if k > 0:
            cond = dataclasses.replace(cond, p=pm.ideal.reduce(norm ** k * cond.p),
                                       equation=f"(34), weighted by (1 + ‖y‖²)^{k}")
        out.append(cond)
    return out


@dataclass(frozen=True, eq=False)
class Claim:
    """What a certificate asserts: the function, the sets and every setting that changes
    what must be proved. `claim_conditions` turns it into the complete list of conditions,
    so an analysis and the independent check (`validate`) build the same list from it.

    kind "global" (30): every sublevel set of V on A is positively invariant and
        V·(1 + ‖x‖²) ≥ eps·‖x‖²;
    kind "region" (33): the component C of Ω₁ ∩ A at the rest is invariant, C ⊆ G_O, V ≥
        eps·‖x‖² on A ∩ G_O, and G_I ∩ A ⊆ Ω₁ ("sublevel": V ≤ 1 on A ∩ G_I) or
        G_I ∩ G_O ∩ A ⊆ Ω₁ ("containment": g_I ≥ 1 on A ∩ G_O ∖ Ω₁);
    kind "control": as "region" for the closed loop u = `controller` (35);
    kind "safety" (34): C invariant (within G_O when given), G_I ∩ A ⊆ Ω₁, and V ≥ 1 on
        every set of `unsafe`, ((name, (u_k, ...)), ...) with X_u = {u_k ≥ 0}.
    V, g_O, g_I, controller are Polynomials in the analysis state; V may hold decision
    variables while an analysis searches it. eps is the absolute positivity margin
    (None for safety, which needs no positivity); lift: H⁻¹ lifted to indeterminates."""
    kind: str
    V: Polynomial
    g_O: Polynomial | None = None
    g_I: Polynomial | None = None
    inner: str | None = None
    controller: tuple | None = None
    eps: float | None = None
    friction: str = "edges"
    lift: bool = False
    unsafe: tuple = ()

    def __post_init__(self):
        for problem in self.problems():
            raise ModelError(f"an ill-formed {self.kind!r} claim: {problem}")

    def problems(self) -> list[str]:
        """What makes this claim ill-formed (empty when it is well formed)."""
        k = self.kind
        if k not in KINDS:
            return [f"kind must be one of {KINDS}, got {k!r}"]
        out = []
        if self.friction not in FRICTION_MODES:
            out.append(f"friction must be one of {FRICTION_MODES}, got {self.friction!r}")
        if k == "safety":
            if self.eps is not None:
                out.append("a safety claim has no positivity margin (eps must be None)")
            if not self.unsafe:
                out.append("a safety claim needs at least one unsafe set")
        else:
            eps = self.eps
            if not (isinstance(eps, (int, float)) and not isinstance(eps, bool)
                    and math.isfinite(eps) and eps > 0):
                out.append(f"the positivity margin eps must be a finite number > 0, got "
                           f"{eps!r}")
            if self.unsafe:
                out.append("only a safety claim has unsafe sets")
        if k == "global":
            if self.g_O is not None or self.g_I is not None or self.inner is not None:
                out.append("a global claim has no G_O, G_I or inner form")
        else:
            if self.g_I is None or self.inner not in INNER_FORMS:
                out.append(f"needs g_I and an inner form in {INNER_FORMS}, got "
                           f"{self.inner!r}")
            if k in ("region", "control") and self.g_O is None:
                out.append("needs g_O")
            if self.inner == "containment" and (k != "region" or self.g_O is None):
                out.append("the containment form is a region claim's with a g_O")
        if (k == "control") != (self.controller is not None):
            out.append("a controller belongs to (and only to) a control claim")
        return out


def claim_conditions(system: ContactSystem, claim: Claim) -> list[Condition]:
    """Every condition that proves `claim` (Theorem 4 per contact, positivity, ∂G_O, the
    inner inclusion, each unsafe set), with distinct names."""
    positivity = {"global": "global", "safety": None}.get(claim.kind, "local")
    z = lifted_variables(system) if claim.lift else ()
    out = lyapunov_conditions(system, claim.V, region=claim.g_O, controller=claim.controller,
                              eps=claim.eps or 0.0, positivity=positivity,
                              friction=claim.friction, lift=z)
    if claim.g_O is not None:
        out.append(boundary_condition(system, claim.V, claim.g_O))
    if claim.inner == "sublevel":
        out.append(inner_condition(system, claim.V, claim.g_I))
    elif claim.inner == "containment":
        out.append(inner_containment_condition(system, claim.V, claim.g_I, claim.g_O))
    out += unsafe_conditions(system, claim.V, dict(claim.unsafe), claim.g_O)
    return out
