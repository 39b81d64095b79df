"""Feedback laws u(x) for control design (§IV-D): a user's controller in the analysis state,
searched candidates with the parity the mirror needs, the energy-like structures, and u as a
numpy function for simulation."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from pydrake.symbolic import Expression, MonomialBasis, Polynomial, Variable, Variables, cos, sin

from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions
from ..sos.symmetry import Mirror, equal
from .common import kept_monomials

__all__ = ["STRUCTURES", "structure_filters", "controller_polynomials", "input_parities",
           "controller_candidate", "controller_function", "in_basis", "control_mirror"]

# structure → (V's monomials, u's monomials) kept, by (velocity degree, total degree)
STRUCTURES = {
    "general": (lambda dv, d: True, lambda dv, d: True),
    # V = V₀(q) + r(q)ᵀv + vᵀPv, P constant; u = u₀(q) + K(q)v
    "mechanical": (lambda dv, d: dv <= 1 or (dv == 2 and d == 2), lambda dv, d: dv <= 1),
}


def structure_filters(system: ContactSystem, structure: str, options: CompileOptions):
    """(V's filter, u's filter, options) for a `structure` (design_controller's docstring):
    "mechanical" also holds every multiplier's velocity degree to its condition's."""
    if structure not in STRUCTURES:
        raise ModelError(f"structure={structure!r}: choose one of {sorted(STRUCTURES)}")
    keep_V, keep_u = STRUCTURES[structure]
    velocities = tuple(v.get_id() for v in system.poly.velocities)
    if structure != "general" and velocities not in options.graded:
        options = dataclasses.replace(options, graded=options.graded + (velocities,))
    return keep_V, keep_u, options


def controller_polynomials(system: ContactSystem, controller) -> list[Polynomial]:
    """A controller (expressions in q, v with sin/cos of the angles, or Polynomials in x;
    None: u = 0) as Polynomials in the analysis state x. It must have one entry per input
    and vanish at the rest, so that the rest stays an equilibrium of the closed loop."""
    pm = system.poly
    k = pm.B.shape[1]
    if k == 0:
        raise ModelError(f"{system.name} has no inputs (B is n×0): there is nothing to "
                         "control; give ContactSystem B= and u=")
    if controller is None:
        return [Polynomial() for _ in range(k)]
    entries = list(controller)
    if len(entries) != k:
        raise ModelError(f"the controller has {len(entries)} entries; {system.name} has {k} "
                         "inputs")
    ids = {x.get_id() for x in pm.x}
    out = []
    for j, e in enumerate(entries):
        if isinstance(e, Polynomial) and all(v.get_id() in ids for v in e.indeterminates()):
            P = pm.ideal.reduce(e)
        else:
            P = pm.convert(e, f"controller[{j}]")
        at_rest = float(P.EvaluatePartial({x: 0.0 for x in pm.x}).ToExpression().Evaluate())
        if abs(at_rest) > 1e-9:
            raise ModelError(f"controller[{j}] is {at_rest:.4g} at the rest, not 0: the rest "
                             "would not be an equilibrium of the closed loop")
        out.append(P)
    return out


def input_parities(system: ContactSystem, mirror: Mirror | None) -> list[int] | None:
    """How each input transforms under the mirror T (u_k∘T = ±u_k) for Bu to transform as a
    generalized force, or None when B gives an input no consistent parity."""
    if mirror is None:
        return None
    pm = system.poly
    vel_sign = [-1 if v.get_id() in mirror.flip else 1 for v in pm.velocities]
    out = []
    for k in range(pm.B.shape[1]):
        signs = set()
        for j in range(system.n):
            b = pm.B[j, k]
            if equal(b, Polynomial()):
                continue
            for s in (1, -1):
                if equal(mirror.apply(b), s * b):
                    signs.add(s * vel_sign[j])
                    break
            else:
                return None
        if len(signs) > 1:
            return None
        out.append(signs.pop() if signs else 1)
    return out


def controller_candidate(system: ContactSystem, degree: int, parities=None,
                         mirror: Mirror | None = None, name: str = "u", keep=None
                         ) -> tuple[list[Polynomial], list]:
    """u_k(x) with unknown coefficients over the standard monomials of degree 1..`degree`
    (u(0) = 0), restricted to parity parities[k] under the mirror when given and to the
    monomials `kept_monomials` keeps."""
    if degree < 1:
        raise ModelError(f"a feedback law needs degree ≥ 1, got {degree}")
    pm = system.poly
    monos = kept_monomials(system, [m for m in MonomialBasis(Variables(list(pm.x)), degree)
                                    if m.total_degree() > 0 and pm.ideal.is_standard(m)],
                           keep)
    u, variables = [], []
    for k in range(pm.B.shape[1]):
        mk = [m for m in monos if parities is None or mirror.sign(m) == parities[k]]
        coeffs = [Variable(f"{name}{k}_{j}") for j in range(len(mk))]
        variables += coeffs
        u.append(Polynomial({m: Expression(c) for m, c in zip(mk, coeffs)}))
    return u, variables


def controller_function(system: ContactSystem, controller) -> Callable:
    """u(q, v) -> array of inputs, for `simulate(..., controller=)`: the Polynomials in x
    rewritten in the system's q, v (x̃ = q − q₀, s = sin(q − q₀), w = 1 − cos(q − q₀)) and
    compiled to numpy (`simulation.compile_function`)."""
    from ..simulation import compile_function
    pm = system.poly
    back = {}
    for c in pm.coords:
        d = system.q[c.index] - system.q0[c.index]
        if c.kind == "translation":
            back[c.vars[0]] = d
        elif c.kind == "angle":
            back[c.vars[0]], back[c.vars[1]] = sin(d), 1 - cos(d)
    exprs = [P.ToExpression().Substitute(back)
             for P in controller_polynomials(system, controller)]
    return compile_function(system, exprs)


def in_basis(P: Polynomial, U: Polynomial) -> bool:
    """Every monomial of the numeric P is one that the candidate U can hold."""
    allowed = set(U.monomial_to_coefficient_map())
    return all(m in allowed or abs(c.Evaluate()) <= 1e-12
               for m, c in P.monomial_to_coefficient_map().items())


def control_mirror(system, mirror, controller, *fixed):
    """The mirror while the fixed polynomials are invariant and each u_k has the parity its
    input needs (`input_parities`); with those parities. (None, None) otherwise."""
    parities = input_parities(system, mirror)
    if parities is None or not all(mirror.invariant(P) for P in fixed):
        return None, None
    if not all(equal(mirror.apply(P), s * P) for P, s in zip(controller, parities)):
        return None, None
    return mirror, parities
