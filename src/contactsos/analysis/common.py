"""Pieces shared by the analyses: Lyapunov candidates, user shapes, one solve-and-certify."""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.symbolic import Expression, MonomialBasis, Polynomial, Variable, Variables

from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions, SOSProblem, Status, compile_problem
from ..sos.program import face_of
from ..sos.check import gram_polynomial, numeric_polynomial
from ..sos.symmetry import Mirror
from .certify import N_SAMPLES, certify, numeric_solution_env

__all__ = ["candidate", "degree_in", "kept_monomials", "fixed_polynomial",
           "solve_certified", "numeric", "problem_mirror",
           "multiplier_polynomials"]


def problem_mirror(system: ContactSystem, options: CompileOptions | None, *fixed) -> Mirror | None:
    """The system's declared reflection when every fixed polynomial (shapes, a given V, a
    controller) is invariant under it and `options.symmetry` is on; else None. Searching a
    mirror-invariant V is then no loss (average a certificate with its image)."""
    mirror = Mirror.from_signs(system.poly.mirror)
    if mirror is None or not (options or CompileOptions()).symmetry:
        return None
    return mirror if all(P is None or mirror.invariant(P) for P in fixed) else None


def candidate(system: ContactSystem, degree: int, name: str = "V",
              mirror: Mirror | None = None, keep=None) -> tuple[Polynomial, list]:
    """A polynomial of the given degree in the analysis state with unknown coefficients,
    no constant term (V(0) = 0), in the quotient basis (at most linear in each w);
    with a mirror, only its invariant monomials; with `keep`, only the monomials
    `kept_monomials` keeps."""
    if degree < 1:
        raise ValueError(f"a Lyapunov candidate needs degree ≥ 1, got {degree}")
    pm = system.poly
    monos = [m for m in MonomialBasis(Variables(list(pm.x)), degree)
             if m.total_degree() > 0 and pm.ideal.is_standard(m)
             and (mirror is None or mirror.sign(m) > 0)]
    monos = kept_monomials(system, monos, keep)
    coeffs = [Variable(f"{name}{k}") for k in range(len(monos))]
    V = Polynomial({m: Expression(c) for m, c in zip(monos, coeffs)})
    return V, coeffs


def degree_in(m, ids: set) -> int:
    """Degree of a monomial, or of a polynomial's monomials, in the variables `ids`."""
    if isinstance(m, Polynomial):
        return max((degree_in(mono, ids) for mono in m.monomial_to_coefficient_map()),
                   default=0)
    return sum(k for v, k in m.get_powers().items() if v.get_id() in ids)


def kept_monomials(system: ContactSystem, monos: list, keep) -> list:
    """The monomials m with keep(velocity degree of m, total degree of m) (all for keep
    None): a structure for V or u (the energy's, `control.STRUCTURES`)."""
    if keep is None:
        return list(monos)
    ids = {v.get_id() for v in system.poly.velocities}
    return [m for m in monos if keep(degree_in(m, ids), m.total_degree())]


def fixed_polynomial(system: ContactSystem, V, what="V", shift=True) -> Polynomial:
    """A user's V (pydrake expression in q, v, or "energy") → Polynomial in x, shifted so
    V(rest) = 0 when `shift`."""
    pm = system.poly
    if isinstance(V, str):
        if V != "energy":
            raise ModelError(f"{what}={V!r}: give a pydrake expression in the system's q, v or "
                             "'energy'")
        if pm.energy is None:
            raise ModelError(f"{what}='energy' but {system.name} has no energy; pass "
                             "energy= to ContactSystem or use from_lagrangian")
        return pm.energy
    P = V if isinstance(V, Polynomial) and _in_state(V, pm) else pm.convert(V, what)
    if shift:
        P = P - Polynomial(P.EvaluatePartial({x: 0.0 for x in pm.x}).ToExpression())
    return P


def _in_state(P: Polynomial, pm) -> bool:
    ids = {x.get_id() for x in pm.x}
    return all(v.get_id() in ids for v in P.indeterminates())


REGULARIZATIONS = (0.0, 1e-4, 1e-2, 1e-3)
ITERATE_REGULARIZATIONS = (0.0, 1e-3)     # an alternation's half-step has fallbacks of its own
CENTER = 1e-3           # margin bound of the facial-reduction attempt (`CompileOptions.center`)


def solve_certified(problem: SOSProblem, solver: str, options: CompileOptions | None,
                    solver_options=None, n_samples: int = N_SAMPLES, half_widths=None,
                    regularizations=REGULARIZATIONS, iterate: bool = False):
    """Compile, solve, and certify; returns (solution, verdict, stats).

    Degenerate SOS programs (no strictly feasible point, e.g. dV/dt ≡ 0 in free flight for
    an energy-like V) often end as Clarabel "AlmostSolved". Two remedies, every attempt
    recorded in stats: after an unregularised "almost solved", the same program on the
    face that solution sits on (`sos.program.face_of`: Gram monomials with ≈ 0 diagonal
    left out, a restriction, so its certificate is one of the original); then each weight
    in `regularizations` in turn (the trace regularisation of Appendix C), until one gives
    a SOLVED and independently checked certificate.
    iterate: an alternation's intermediate step, for which an "inaccurate" solve whose
    certificate passes the independent check is good enough to continue from."""
    options = options or CompileOptions()
    attempts = []
    if iterate:
        regularizations = ITERATE_REGULARIZATIONS

    def attempt(opts, **tag):
        solution = compile_problem(problem, opts).solve(solver, solver_options)
        verdict = certify(solution, n_samples=n_samples, half_widths=half_widths,
                          allow_inaccurate=iterate)
        attempts.append({**tag, "status": solution.status.value,
                         "verified": verdict.verified, "solve_seconds": solution.solve_seconds,
                         **({} if verdict.verified else {"reason": verdict.reason})})
        return solution, verdict

    for weight in regularizations:
        solution, verdict = attempt(dataclasses.replace(options, regularize=weight),
                                    regularize=weight)
        if verdict.verified or solution.status in (Status.INFEASIBLE, Status.CRASHED):
            break
        if weight == 0.0 and not iterate and solution.status is Status.INACCURATE:
            # the face of the unregularised (maximal-rank) solution; a second round would
            # read zeros off a centred solution on the face's boundary, which are not forced
            face = face_of(solution)
            if face:
                solution, verdict = attempt(
                    dataclasses.replace(options, face=options.face | face, center=CENTER),
                    regularize=0.0, face=len(face), center=CENTER)
                if verdict.verified:
                    break
    stats = dict(solution.stats, attempts=attempts,
                 solve_seconds_total=sum(a["solve_seconds"] for a in attempts))
    return solution, verdict, stats


def numeric(solution, P: Polynomial) -> Polynomial:
    """P with the (projected) solution values substituted."""
    return numeric_polynomial(P, numeric_solution_env(solution))


def multiplier_polynomials(solution, condition: str) -> dict:
    """{label: numeric multiplier} of one condition in a solved program (σ₀ as "σ₀")."""
    env = numeric_solution_env(solution)
    for rec in solution.program.records:
        if rec.name != condition:
            continue
        out = {}
        for m in ([rec.sigma0] if rec.sigma0 is not None else []) + rec.multipliers:
            if m.fixed is not None:
                poly = numeric_polynomial(m.fixed, env)
            elif m.free:
                poly = Polynomial({b: Expression(env[c.get_id()])
                                   for b, c in zip(m.basis, m.gram)})
            else:
                Q = np.vectorize(lambda v: env[v.get_id()], otypes=[float])(m.gram)
                poly = gram_polynomial(m.basis, Q)
            out[m.label] = out[m.label] + poly if m.label in out else poly
        return out
    names = [r.name for r in solution.program.records]
    raise KeyError(f"no condition {condition!r}; conditions are {names}")
