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
Conditions of fixed name are named by `ConditionName`, constraints of fixed label by `Role`
(both str enums equal to the text, so files and records that hold the plain text still match).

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
import enum
import math
import weakref
from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Polynomial, Variable

from .errors import ModelError
from .jsonpoly import is_finite_number
from .model import ContactSystem
from .poly import CircleIdeal, max_coefficient

__all__ = ["Condition", "Claim", "claim_conditions", "lyapunov_conditions",
           "lifted_variables", "boundary_condition", "inner_condition",
           "inner_containment_condition", "unsafe_condition", "unsafe_conditions",
           "quadratic_form", "Role", "ConditionName", "INNER_LABEL", "UNSAFE_PREFIX",
           "FRICTION_MODES", "KINDS", "INNER_FORMS", "EPS_MIN", "positive_number",
           "margin_weakness", "decay_weakness"]

FRICTION_MODES = ("edges", "indeterminate")
KINDS = ("global", "region", "safety", "control")
INNER_FORMS = ("sublevel", "containment")
EPS_MIN = 1e-6        # least positivity margin relative to ‖V‖_max that a check accepts:
                      # ten times the identity tolerance (`sos.check.RES_TOL`), which could
                      # absorb a smaller one


class Role(enum.StrEnum):
    """What a constraint of fixed text does in a Condition; its value is the constraint's label
    (an entry of `Condition.labels` or `eq_labels`). A Role is a str equal to, hashing and
    printing (str, format and repr) as its label, so labels read from certificate files or
    written as plain strings compare equal to it and messages read as before. Other modules
    name a constraint by its Role — e.g. to fix the multiplier of `Role.OMEGA` — rather than
    retype the label. Per-contact labels ("φ(foot) ≥ 0", "J v ≤ 0 at foot", ...) carry the
    contact's name and stay formatted strings."""
    OUTER = "g_O ≤ 1"                  # 1 − g_O ≥ 0: the condition holds on G_O (33)
    BOUNDARY = "g_O = 1"               # g_O − 1 = 0: on ∂G_O, in `boundary_condition` (33)
    INNER = "g_I ≤ 1"                  # 1 − g_I ≥ 0: on G_I, in `inner_condition` (Alg. 1)
    OMEGA = "V ≥ 1"                    # V − 1 ≥ 0: outside Ω₁, in the containment form (33)
    CONE = "‖λ_T‖ ≤ μ"                 # μ² − ‖λ_T‖² ≥ 0: the friction cone, (23) / (27)
    FORCE_OPPOSES_SLIP = "λ_T ∥ −J_f v"    # (29), with λ_T an indeterminate
    EDGE_ALONG_SLIP = "u ∥ J_f v"      # (29) on the 3D cone's edge circle λ_T = μu

    __repr__ = str.__repr__


class ConditionName(enum.StrEnum):
    """The names of the Conditions that do not depend on a contact or an unsafe set; a str
    equal to, hashing and printing as the name (as `Role`), so names in certificate files and
    program records compare equal to it. Contact conditions are named "impact at <contact>"
    (", slip ±" at a planar cone edge), unsafe ones `UNSAFE_PREFIX` + the set's name."""
    POSITIVITY = "V positive"                  # (30), (33)
    CONTINUOUS = "continuous dynamics"         # (9), (35)
    BOUNDARY = "V ≥ 1 on ∂G_O"                 # (33)
    INNER = "V ≤ 1 on G_I"                     # Algorithm 1, INITIALIZE
    CONTAINMENT = "g_I ≥ 1 outside Ω₁"         # (33)

    __repr__ = str.__repr__


INNER_LABEL = Role.INNER      # the label of G_I's constraint in `inner_condition` (an alias)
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
        """Name, degree and sizes only: p and the constraints are too long to print."""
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
    """Σ a_k b_k as a Polynomial (0 for empty sequences)."""
    return sum((ai * bi for ai, bi in zip(a, b)), Polynomial(0.0))


def _admissible(system: ContactSystem, skip: int | None = None):
    """(g's, labels) for the admissible set A: φ_j ≥ 0 for every contact j but `skip` (the
    contact whose gap a contact condition sets to zero instead, (20) and (25))."""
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
    return [1 - region], [Role.OUTER]


def _on_contact(name: str) -> str:
    """The label of contact `name`'s gap equality φ = 0 (20), in every contact condition."""
    return f"φ({name}) = 0"


_LIFTED = weakref.WeakKeyDictionary()


def lifted_variables(system: ContactSystem) -> tuple:
    """Indeterminates z = H⁻¹f for `lyapunov_conditions(lift=...)`, one per velocity; the
    same Variables on every call for one system, so that compile options keyed by their ids
    (a scale of z) fit every condition built with them."""
    if system not in _LIFTED:
        _LIFTED[system] = tuple(Variable(f"z_{v.get_name()}") for v in system.poly.velocities)
    return _LIFTED[system]


@dataclass(frozen=True, eq=False)
class _Setting:
    """What all of Theorem 4's conditions for one V share: ∂V/∂v, the constraints of A
    (g_adm) and of G_O (g_reg, empty for a global analysis), and the lift z of H⁻¹ (empty:
    H⁻¹ is cleared by det H). Built once by `lyapunov_conditions` for its builders, one
    per condition family."""
    system: ContactSystem
    V: Polynomial
    g_reg: list
    l_reg: list
    g_adm: list
    l_adm: list
    dVdv: list
    z: tuple
    Z: list

    @classmethod
    def build(cls, system: ContactSystem, V: Polynomial, region, lift) -> _Setting:
        """The setting for V on A (∩ G_O for `region` = g_O); `lift` must be empty or hold
        one indeterminate per velocity."""
        pm = system.poly
        g_reg, l_reg = _region(region)
        g_adm, l_adm = _admissible(system)
        dVdv = [V.Differentiate(vj) for vj in pm.velocities]
        z = tuple(lift)
        if z and len(z) != system.n:
            raise ValueError(f"lift needs one variable per velocity ({system.n}), got {len(z)}")
        return cls(system, V, g_reg, l_reg, g_adm, l_adm, dVdv, z, [Polynomial(zj) for zj in z])

    @property
    def pm(self):
        """The system's polynomial model."""
        return self.system.poly

    def times_Hinv(self, f):
        """(w, d, equalities, labels) with d·H⁻¹f = w on the equalities: (adj(H) f, det H)
        cleared, or (z, 1) on {H z = f} lifted."""
        pm, n = self.pm, self.system.n
        if not self.z:
            return pm.Hinv_times(f), pm.detH, (), ()
        return (self.Z, Polynomial(1.0),
                tuple(pm.ideal.reduce(_dot(pm.H[j], self.Z) - f[j]) for j in range(n)),
                tuple(f"(H z − f)_{j} = 0" for j in range(n)))


def _positivity_condition(s: _Setting, eps: float, positivity: str) -> Condition:
    """V − ε‖x‖² ≥ 0 ("local", for a bounded G_O) or V·(1 + ‖x‖²) − ε‖x‖² ≥ 0 ("global":
    V ≥ α(‖x‖) with the class-K α(r) = ε r²/(1 + r²)) on A (∩ G_O): (30), (33)."""
    pm, x = s.pm, list(s.pm.x)
    norm2 = sum((Polynomial(xi * xi) for xi in x), Polynomial(0.0))
    lower = s.V - eps * norm2 if positivity == "local" else s.V * (1 + norm2) - eps * norm2
    return Condition(ConditionName.POSITIVITY, "positivity", pm.ideal.reduce(lower),
                     tuple(s.g_adm + s.g_reg), (), tuple(x), pm.ideal,
                     tuple(s.l_adm + s.l_reg), (), "(30)")


def _continuous_condition(s: _Setting, controller, decay: float = 0.0) -> Condition:
    """V decreases along the continuous dynamics on A (∩ G_O), (9), or (35) for the closed
    loop u = `controller`: −[∂V/∂pos · q̇ · det H + ∂V/∂v · adj(H)(Bu − C)] ≥ 0 (H⁻¹ cleared),
    or −[∂V/∂pos · q̇ + ∂V/∂v · z] ≥ 0 on {H z = Bu − C} (lifted). With `decay` = α > 0,
    −V̇ ≥ α V instead (α V det H added to the cleared form): the exponential decrease of
    docs/theory.md, "Exponential convergence"."""
    pm = s.pm
    force = [-c for c in pm.C]
    if controller is not None:
        u = list(controller)
        if len(u) != pm.B.shape[1]:
            raise ValueError(f"controller has {len(u)} entries, B has {pm.B.shape[1]} columns")
        force = [f + _dot(pm.B[i], u) for i, f in enumerate(force)]
    vdot_num, det, bind, bind_l = s.times_Hinv(force)
    pos_part = sum((s.V.Differentiate(xv) * pm.qdot[xv.get_id()] for xv in pm.positions),
                   Polynomial(0.0))
    pdot = pm.ideal.reduce(-(pos_part * det + _dot(s.dVdv, vdot_num)) - decay * s.V * det)
    equation = "(35)" if controller is not None else "(9)"
    return Condition(ConditionName.CONTINUOUS, "continuous", pdot, tuple(s.g_adm + s.g_reg),
                     bind, tuple(pm.x) + s.z, pm.ideal, tuple(s.l_adm + s.l_reg), bind_l,
                     f"{equation}, −V̇ ≥ {decay!r} V" if decay else equation, auxiliary=s.z)


@dataclass(frozen=True, eq=False)
class _ContactSetting:
    """Contact i's part of D_i that every friction form shares: J v ≤ 0 (21), the other
    contacts' φ_j ≥ 0 (25) and G_O (g, labels); J_f v for the friction constraints."""
    i: int
    name: str
    contact: object               # the system's `Contact`
    Jfv: list                     # J_f v, one Polynomial per friction direction
    g: list
    labels: list


def _contact_setting(s: _Setting, i: int) -> _ContactSetting:
    """The shared part of D_i for contact i."""
    pm, name = s.pm, s.system.contact_names[i]
    v = [Polynomial(vj) for vj in pm.velocities]
    Jv = _dot(pm.J[i], v)
    Jfv = [_dot(row, v) for row in pm.J_f[i]]
    g_other, l_other = _admissible(s.system, skip=i)
    return _ContactSetting(i, name, s.system.contacts[i], Jfv,
                           [-1 * Jv] + g_other + s.g_reg,
                           [f"J v ≤ 0 at {name}"] + l_other + s.l_reg)


def _contact_p(s: _Setting, k: _ContactSetting, lam_T):
    """(19)'s p = −∂V/∂v H⁻¹(J_iᵀ + J_f,iᵀ λ_T) (H⁻¹ cleared or lifted, as `times_Hinv`) for
    a tangential force λ_T (Polynomials, one per friction direction), with the lift's
    equalities and their labels."""
    pm, i = s.pm, k.i
    gen = [pm.J[i][j] + sum((pm.J_f[i][d, j] * lam_T[d] for d in range(len(lam_T))),
                            Polynomial(0.0)) for j in range(s.system.n)]
    w, _, eqs, eq_l = s.times_Hinv(gen)
    return pm.ideal.reduce(-1 * _dot(s.dVdv, w)), eqs, eq_l


def _frictionless_condition(s: _Setting, k: _ContactSetting) -> Condition:
    """(19) on (20), (21), (25) for a contact without friction directions (λ_T empty)."""
    pm = s.pm
    p, eqs, eq_l = _contact_p(s, k, [])
    return Condition(f"impact at {k.name}", "contact", p, tuple(k.g), eqs + (pm.phi[k.i],),
                     tuple(pm.x) + s.z, pm.ideal, tuple(k.labels),
                     eq_l + (_on_contact(k.name),), "(19)–(21), (25)", auxiliary=s.z)


def _edge_conditions(s: _Setting, k: _ContactSetting) -> list[Condition]:
    """(19) for a planar contact at the cone's two edges λ_T = ∓μ, each on its slip-sign
    half J_f v ≥ 0 resp. ≤ 0 ("slip +", "slip −"): (19) is affine in λ_T, so this is exactly
    (19)–(25) with no λ_T indeterminate and no equality (24)."""
    pm, mu = s.pm, k.contact.mu
    out = []
    for lam, slip in ((-mu, +1), (mu, -1)):
        sign = "+" if slip > 0 else "−"
        p, eqs, eq_l = _contact_p(s, k, [Polynomial(lam)])
        out.append(Condition(
            f"impact at {k.name}, slip {sign}", "contact", p,
            tuple(k.g + [slip * k.Jfv[0]]), eqs + (pm.phi[k.i],), tuple(pm.x) + s.z, pm.ideal,
            tuple(k.labels + [f"J_f v {'≥' if slip > 0 else '≤'} 0 at {k.name}"]),
            eq_l + (_on_contact(k.name),), "(19)–(25), λ_T at a cone edge", auxiliary=s.z))
    return out


def _circle_condition(s: _Setting, k: _ContactSetting) -> Condition:
    """(19) for a 3D contact on the cone's edge circle λ_T = μu, u = (1 − w, s) with the
    quotient-ring pair (s, w) of `pm.slip`, on {u·J_f v ≤ 0, u ∥ J_f v}: (26)–(29) exactly
    (the module docstring says why). p and the constraints are linear in u, so already
    reduced modulo the pair's circle."""
    pm, Jfv = s.pm, k.Jfv
    sv, w = pm.slip
    u = [Polynomial(1.0) - Polynomial(w), Polynomial(sv)]
    p, eqs, eq_l = _contact_p(s, k, [k.contact.mu * ui for ui in u])
    return Condition(
        f"impact at {k.name}", "contact", p, tuple(k.g + [-1 * _dot(u, Jfv)]),
        eqs + (pm.phi[k.i], u[0] * Jfv[1] - u[1] * Jfv[0]),
        tuple(pm.x) + pm.slip + s.z, CircleIdeal(pm.ideal.pairs + (pm.slip,)),
        tuple(k.labels + [f"u·J_f v ≤ 0 at {k.name}"]),
        eq_l + (_on_contact(k.name), Role.EDGE_ALONG_SLIP),
        "(19)–(21), (25)–(29), λ_T = μu on the cone's edge", auxiliary=pm.slip + s.z)


def _indeterminate_condition(s: _Setting, k: _ContactSetting) -> Condition:
    """(19) with λ_T an indeterminate (auxiliary), as the paper writes it: on (20)–(25) for
    a planar contact, on (20), (21), (25)–(29) for a 3D one."""
    pm, c, name, Jfv = s.pm, k.contact, k.name, k.Jfv
    lam = [Variable(f"lamT_{name}_{d}") for d in range(c.dim)]
    L = [Polynomial(li) for li in lam]
    cone = c.mu ** 2 - _dot(L, L)
    g = k.g + [-1 * Jfv[d] * L[d] for d in range(c.dim)] + [cone]
    lab = k.labels + [f"(J_f v)_{d} λ_T,{d} ≤ 0" for d in range(c.dim)] + [Role.CONE]
    h = [pm.phi[k.i]] + [cone * Jfv[d] for d in range(c.dim)]
    hl = [_on_contact(name)] + [f"(μ² − ‖λ_T‖²)(J_f v)_{d} = 0" for d in range(c.dim)]
    if c.dim == 2:
        h.append(L[0] * Jfv[1] - L[1] * Jfv[0])
        hl.append(Role.FORCE_OPPOSES_SLIP)
    p, eqs, eq_l = _contact_p(s, k, L)
    return Condition(f"impact at {name}", "contact", p, tuple(g), eqs + tuple(h),
                     tuple(pm.x) + tuple(lam) + s.z, pm.ideal, tuple(lab), eq_l + tuple(hl),
                     "(19)–(25)" if c.dim == 1 else "(19)–(21), (25)–(29)",
                     auxiliary=tuple(lam) + s.z)


def _contact_conditions(s: _Setting, i: int, friction: str) -> list[Condition]:
    """(19) on D_i for contact i alone (Theorem 4), in the form its friction takes: none,
    the planar cone's edges or the 3D cone's edge circle (`friction="edges"`), or λ_T as an
    indeterminate (`friction="indeterminate"`)."""
    k = _contact_setting(s, i)
    if k.contact.dim == 0:
        return [_frictionless_condition(s, k)]
    if friction == "edges":
        return _edge_conditions(s, k) if k.contact.dim == 1 else [_circle_condition(s, k)]
    return [_indeterminate_condition(s, k)]


def lyapunov_conditions(system: ContactSystem, V: Polynomial, *, region: Polynomial = None,
                        controller=None, eps: float = 1e-3, positivity: str | None = "local",
                        friction: str = "edges", lift: tuple = (),
                        decay: float = 0.0) -> list[Condition]:
    """Theorem 4's conditions for V on A (or A ∩ G_O when `region` = g_O is given): V
    positive (unless `positivity` is None), the continuous dynamics, then each contact's.

    controller: closed-loop input u(x), a sequence of Polynomials in x (35); None for u = 0.
    positivity: "local": V − ε‖x‖² ≥ 0 (on a bounded G_O); "global": V·(1 + ‖x‖²) − ε‖x‖² ≥ 0,
        i.e. V ≥ α(‖x‖) with the class-K α(r) = ε r²/(1 + r²), which a linear potential
        (m g z) satisfies on A; None for safety (34), where V need not be positive.
    lift: H⁻¹f in (9) and (19) is cleared by det H (default), or, given indeterminates z
        (`lifted_variables`), lifted: ∂V/∂v H⁻¹f becomes ∂V/∂v z on {H z = f} (z auxiliary,
        solved for when sampling) — the same conditions (H ≻ 0), of lower degree when H
        depends on q, as z enters linearly instead of through adj(H)·f.
    decay: α ≥ 0; α > 0 asks −V̇ ≥ α V of the continuous dynamics (9)/(35) — with the
        contact conditions, V decays at least like e^{−αt} (docs/theory.md).
    """
    if friction not in FRICTION_MODES:
        raise ValueError(f"friction must be one of {FRICTION_MODES}, got {friction!r}")
    if decay != 0 and not positive_number(decay):
        raise ValueError(f"decay must be 0 or a finite number > 0, got {decay!r}")
    s = _Setting.build(system, V, region, lift)
    if positivity not in ("local", "global", None):
        raise ValueError(f"positivity must be 'local', 'global' or None, got {positivity!r}")
    out = [_positivity_condition(s, eps, positivity)] if positivity else []
    out.append(_continuous_condition(s, controller, decay))
    for i in range(len(system.contacts)):
        out += _contact_conditions(s, i, friction)
    return out


def boundary_condition(system: ContactSystem, V: Polynomial, g_O: Polynomial) -> Condition:
    """V ≥ 1 on A ∩ {g_O = 1} (33): the component of Ω₁ ∩ A at the rest stays inside G_O."""
    pm = system.poly
    g, l = _admissible(system)
    return Condition(ConditionName.BOUNDARY, "boundary", pm.ideal.reduce(V - 1), tuple(g),
                     (pm.ideal.reduce(g_O - 1),), tuple(pm.x), pm.ideal, tuple(l),
                     (Role.BOUNDARY,), "(33)")


def inner_condition(system: ContactSystem, V: Polynomial, g_I: Polynomial) -> Condition:
    """V ≤ 1 on A ∩ G_I, G_I = {g_I ≤ 1} (Algorithm 1, INITIALIZE; bisection on ρ)."""
    pm = system.poly
    g, l = _admissible(system)
    return Condition(ConditionName.INNER, "inner", pm.ideal.reduce(1 - V),
                     tuple(g + [pm.ideal.reduce(1 - g_I)]), (), tuple(pm.x), pm.ideal,
                     tuple(l + [Role.INNER]), (), "Alg. 1")


def inner_containment_condition(system: ContactSystem, V: Polynomial, g_I: Polynomial,
                                region: Polynomial = None) -> Condition:
    """g_I ≥ 1 on A ∖ Ω₁ (33), on A ∩ G_O ∖ Ω₁ when `region` = g_O is given — the compact
    form a quartic V needs (a quadratic g_I cannot dominate σ·(V − 1) at infinity), which
    certifies G_I ∩ G_O ∩ A ⊆ Ω₁. The inequality V − 1 ≥ 0 (`Role.OMEGA`) needs a fixed
    multiplier or a fixed V (bilinear otherwise)."""
    pm = system.poly
    g, l = _admissible(system)
    g_reg, l_reg = _region(region)
    return Condition(ConditionName.CONTAINMENT, "inner", pm.ideal.reduce(g_I - 1),
                     tuple(g + [pm.ideal.reduce(V - 1)] + g_reg), (), tuple(pm.x), pm.ideal,
                     tuple(l + [Role.OMEGA] + l_reg), (), "(33)")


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
    """The largest degree of p's monomials in the variables with ids `ids` (0 for p = 0)."""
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
    so an analysis and the independent check (`trust`) build the same list from it.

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
    (None for safety, which needs no positivity); lift: H⁻¹ lifted to indeterminates.
    decay α > 0 (not for safety): −V̇ ≥ α V along the continuous dynamics besides, so that
    V(x(t)) ≤ e^{−αt} V(x(0)) on every solution from C (for "global", from anywhere), and
    x(t) → the rest set (docs/theory.md, "Exponential convergence")."""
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
    decay: float | None = None

    def __post_init__(self):
        """Refuse an ill-formed claim at construction (`problems`)."""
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
            if not positive_number(eps):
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
        if self.decay is not None and (k == "safety" or not positive_number(self.decay)):
            out.append(f"a decay rate is a finite number > 0 of a stability claim, got "
                       f"{self.decay!r} for a {k!r} claim")
        if (k == "control") != (self.controller is not None):
            out.append("a controller belongs to (and only to) a control claim")
        return out


def margin_weakness(V: Polynomial, eps) -> str:
    """Why the positivity margin eps is too small to show the numeric V positive definite
    ("" when it is not): below EPS_MIN of ‖V‖_max, where the identity's tolerance could
    absorb it — the rule of the analyses' verdict and of the trust gate alike."""
    if eps is None:
        return ""
    size = max_coefficient(V)
    if eps < EPS_MIN * size:
        return (f"the positivity margin eps = {eps:.3g} is {eps / size:.3g} of V's scale, "
                f"below {EPS_MIN:g}: too small to show V positive definite (ask a larger "
                "eps)")
    return ""


def decay_weakness(system: ContactSystem, V: Polynomial, decay, lift: bool,
                   scale: float) -> str:
    """Why the decay rate is too small to show for the numeric V ("" when it is not): its
    term α V det H of (9α) (reduced; det H = 1 when H⁻¹ is lifted) below EPS_MIN of `scale`,
    the continuous identity's construction size (both in the state's own units, where the
    identities are checked), where its tolerance could absorb it — the rule of the
    analyses' verdict and of the trust gate alike."""
    if decay is None:
        return ""
    pm = system.poly
    term = pm.ideal.reduce(decay * V * (Polynomial(1.0) if lift else pm.detH))
    share = max_coefficient(term) / max(scale, 1e-300)
    if share < EPS_MIN:
        return (f"the decay rate {decay!r} makes {share:.3g} of the continuous condition's "
                f"scale, below {EPS_MIN:g}: too small to show V decaying")
    return ""


def positive_number(v) -> bool:
    """A finite int or float > 0 (`jsonpoly.is_finite_number`)."""
    return is_finite_number(v) and v > 0


def claim_conditions(system: ContactSystem, claim: Claim) -> list[Condition]:
    """Every condition that proves `claim` (Theorem 4 per contact, positivity, ∂G_O, the
    inner inclusion, each unsafe set), with distinct names."""
    positivity = {"global": "global", "safety": None}.get(claim.kind, "local")
    z = lifted_variables(system) if claim.lift else ()
    out = lyapunov_conditions(system, claim.V, region=claim.g_O, controller=claim.controller,
                              eps=claim.eps or 0.0, positivity=positivity,
                              friction=claim.friction, lift=z, decay=claim.decay or 0.0)
    if claim.g_O is not None:
        out.append(boundary_condition(system, claim.V, claim.g_O))
    if claim.inner == "sublevel":
        out.append(inner_condition(system, claim.V, claim.g_I))
    elif claim.inner == "containment":
        out.append(inner_containment_condition(system, claim.V, claim.g_I, claim.g_O))
    out += unsafe_conditions(system, claim.V, dict(claim.unsafe), claim.g_O)
    return out
