"""Pieces shared by the analyses: Lyapunov candidates, user shapes, one solve-and-certify."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from pydrake.symbolic import Expression, MonomialBasis, Polynomial, Variable, Variables

from ..conditions import EPS_MIN, Claim, claim_conditions, positive_number
from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions, SOSProblem, Status, compile_problem
from ..sos.program import face_of
from ..sos.check import gram_polynomial, numeric_polynomial
from ..sos.symmetry import Mirror
from ..defaults import N_SAMPLES
from .certify import certify, numeric_solution_env

__all__ = ["candidate", "degree_in", "kept_monomials", "fixed_polynomial",
           "solve_certified", "numeric", "problem_mirror", "multiplier_polynomials",
           "check_arguments", "power_of_two", "claim_problem", "numeric_claim",
           "predicted_block", "guard_size"]


def power_of_two(d: float) -> float:
    """The power of two nearest d (> 0) in ratio: x = d·x̂ is then exact in binary floating
    point, so a scaled program's compiled coefficients are the original's, exactly — what an
    exact certificate (`sos.exact`) of a tight condition needs (docs/exact_rimless_wheel.md)."""
    return 2.0 ** round(math.log2(d))


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def check_arguments(**given) -> None:
    """Refuse, with a ModelError naming the fix, an analysis argument out of its range:
    degree and n_samples (integers ≥ 1), max_iters (an integer ≥ 0), eps (a finite number
    ≥ EPS_MIN), tol (a finite number in (0, 1)), decay (a finite number > 0). None means
    "not given"."""
    for name, v in given.items():
        if v is None:
            continue
        if name in ("degree", "V_degree", "u_degree", "n_samples", "iterate_samples"):
            if not (_is_int(v) and v >= 1):
                raise ModelError(f"{name} = {v!r}: give an integer ≥ 1")
        elif name == "max_iters":
            if not (_is_int(v) and v >= 0):
                raise ModelError(f"{name} = {v!r}: give an integer ≥ 0")
        elif name == "eps":
            if not (positive_number(v) and v >= EPS_MIN):
                raise ModelError(f"eps = {v!r}: the positivity margin must be a finite number "
                                 f"≥ {EPS_MIN:g} (relative to V's scale; below that the check's "
                                 "tolerance could absorb it and V would not be shown positive "
                                 "definite)")
        elif name == "decay":
            if not positive_number(v):
                raise ModelError(f"decay = {v!r}: give the rate α of −V̇ ≥ α V, a finite "
                                 "number > 0 (in 1/s)")
        elif name == "tol":
            if not (positive_number(v) and v < 1):
                raise ModelError(f"tol = {v!r}: give a relative tolerance in (0, 1)")
        else:
            raise TypeError(f"check_arguments: unknown argument {name!r}")


def problem_mirror(system: ContactSystem, options: CompileOptions | None, *fixed) -> Mirror | None:
    """The system's declared reflection when every fixed polynomial (shapes, a given V, a
    controller) is invariant under it and `options.symmetry` is on; else None. Searching a
    mirror-invariant V is then no loss (average a certificate with its image)."""
    mirror = Mirror.from_signs(system.poly.mirror)
    if mirror is None or not (options or CompileOptions()).symmetry:
        return None
    return mirror if all(P is None or mirror.invariant(P) for P in fixed) else None


def predicted_block(system: ContactSystem, degree: int, lift: bool = False) -> int:
    """The σ₀ Gram block of the continuous condition (9) for a V of `degree`, from the bases
    alone: p = −(∂V/∂pos·q̇·det H + ∂V/∂v·adj(H) f) has degree d_p = degree − 1 + max(deg q̇
    + deg det H, deg adj(H)·C) (lifted: −(∂V/∂pos·q̇ + ∂V/∂v·z), one more variable per
    velocity), so σ₀ spans the standard monomials of degree ≤ ⌈d_p/2⌉; halved under a
    declared mirror (its parity split)."""
    pm = system.poly
    deg = lambda polys: max([0] + [P.TotalDegree() for P in polys])
    if lift:
        grow, variables = max(deg(pm.qdot.values()), 1), list(pm.x) + list(pm.velocities)
    else:
        grow = max(deg(pm.qdot.values()) + pm.detH.TotalDegree(), deg(pm.Hinv_times(pm.C)))
        variables = list(pm.x)
    half = -(-(degree - 1 + grow) // 2)
    n = sum(1 for m in MonomialBasis(Variables(variables), half) if pm.ideal.is_standard(m))
    return -(-n // 2) if pm.mirror else n


def guard_size(system: ContactSystem, degree: int, options: CompileOptions | None,
               lift: bool = False, progress=None) -> None:
    """Say the predicted size (to `progress`), and refuse, before anything is built, a V
    whose predicted largest Gram block exceeds options.max_block (solve time grows like
    the block's sixth power). With term sparsity the dense σ₀ block is no bound: the
    compiled program's plan, made before any Gram matrix, is guarded instead
    (`sos.program`)."""
    options = options or CompileOptions()
    limit = options.max_block
    block = predicted_block(system, degree, lift)
    coeffs = sum(1 for m in MonomialBasis(Variables(list(system.poly.x)), degree)
                 if system.poly.ideal.is_standard(m)) - 1
    size = (f"a V of degree {degree} on {system.name} ({len(system.poly.x)} state variables, "
            f"≈ {coeffs} coefficients) predicts Gram blocks ≈ {block} wide")
    sparse = f", before {options.sparsity} term sparsity" if options.sparsity else ""
    if progress is not None:
        progress(f"size: {size}{sparse} (limit {limit})")
    if block > limit and not options.sparsity:
        raise ModelError(
            f"{size}, past the limit {limit}: a solve would take hours to days (time grows "
            "like the block's sixth power). Lower the degree, try term sparsity "
            "(CompileOptions(sparsity='chordal'), CLI --sparsity chordal), or raise "
            "CompileOptions(max_block=...) (CLI --max-block) to try anyway.")


def candidate(system: ContactSystem, degree: int, name: str = "V",
              mirror: Mirror | None = None, keep=None) -> tuple[Polynomial, list]:
    """A polynomial of the given degree in the analysis state with unknown coefficients,
    no constant term (V(0) = 0), in the quotient basis (at most linear in each w);
    with a mirror, only its invariant monomials; with `keep`, only the monomials
    `kept_monomials` keeps."""
    if degree < 1:
        raise ModelError(f"a Lyapunov candidate needs degree ≥ 1, got {degree}")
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


def claim_problem(system: ContactSystem, claim: Claim, decision=(), **fields) -> SOSProblem:
    """The SOSProblem of `claim`'s complete conditions (`conditions.claim_conditions`), over
    `decision` (the searched coefficients the claim's polynomials hold)."""
    return SOSProblem(claim_conditions(system, claim), list(decision), V=claim.V, claim=claim,
                      system=system, **fields)


def numeric_claim(solution) -> Claim | None:
    """The claim of a solved certificate program with the (projected) solution substituted,
    or None when it has no claim or no values."""
    claim = solution.program.problem.claim
    if claim is None or not solution.has_values:
        return None
    env = numeric_solution_env(solution)
    num = lambda P: None if P is None else numeric_polynomial(P, env)
    return dataclasses.replace(
        claim, V=num(claim.V), g_O=num(claim.g_O), g_I=num(claim.g_I),
        controller=None if claim.controller is None else tuple(map(num, claim.controller)),
        unsafe=tuple((name, tuple(map(num, us))) for name, us in claim.unsafe))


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
