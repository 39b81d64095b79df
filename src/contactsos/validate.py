"""Validation of a result or a certificate file, condition by condition, without trusting
the solver.

For every condition of Theorem 4 (and (33)'s boundary and inner conditions):

1. *Margin and residual* (`sos.check`): the certificate is projected onto the
   coefficient-matching equalities; λ_min of σ₀'s Gram matrix Q₀ (the margin), the smallest
   λ_min of the multipliers' Gram matrices, and ε = max |coefficient| of
   p − Σ σ_k g_k − Σ τ_l h_l − σ₀ recomputed from the polynomials (mod the circle ideal).
2. *Sufficient criterion* (Löfberg, "Pre- and post-processing sum-of-squares programs in
   practice", IEEE TAC 54(5):1007–1011, 2009): if every multiplier Gram matrix has
   λ_min ≥ δ_k, every monomial of the residual is a product b_i b_j of σ₀'s N₀ basis
   monomials, and

       λ_min(Q₀) ≥ N₀·ε + δ₀,      δ = N·u·‖Q‖_F  (u the unit round-off),

   then the residual is bᵀEb with ‖E‖₂ ≤ N₀ε and Q₀ + E ⪰ 0 is an exact Gram matrix:
   the condition holds. Where it fails (a solution on a degenerate face, margin ≈ 0), the
   identity can still be proved exactly: `sos.exact` rounds to rationals and projects
   (Peyrl & Parrilo, TCS 2008). A condition's identity is *proved* by either.
3. *Samples*: p ≥ −10⁻⁷·max(1, max|p|) on ≥ 10⁵ admissible points (`sampling`); on the
   contact conditions φ_i = 0 holds exactly, the presolve having eliminated the translation
   it fixes, so the samples lie on the boundary of A. A set with no admissible sample by
   rejection (an equality such as g_O = 1 that is not eliminated) is reported not sampled.

A condition *passes* when the tolerance test of step 1 passes and no sample is negative (the
standard of the analyses' `verified`); it is *proved* when, in addition, its identity is
proved by Löfberg's test or exactly. The result is verified when the solver reported success
and every condition passes, and proved when every condition is. `check_file` does the same
from a certificate file alone: the conditions are re-expanded from the model the file names,
with the file's V, g_O, g_I and Gram matrices (its exact step lets V's coefficients move
from the printed floats, within `sos.exact.SHARED_BOX`, as for a Result)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.symbolic import Expression, Polynomial, Variable

from .certificate import load, polynomial_from_json
from .conditions import (FRICTION_MODES, INNER_LABEL, UNSAFE_PREFIX, boundary_condition,
                         inner_condition, inner_containment_condition, lifted_variables,
                         lyapunov_conditions)
from .errors import CertificateError
from .sampling import SampleCheck, sample_condition
from .sos import Status
from .sos.check import (Identity, check_identity, identities, numeric_polynomial,
                        problem_psd_min, untie)
from .sos.exact import ExactReport, exact_identities
from .sos.program import presolve
from .sos.symmetry import Mirror

__all__ = ["ConditionValidation", "Validation", "validate", "check_file"]

N_SAMPLES = 100_000
BATCHES = 120                # at most BATCHES·n candidate points per condition


@dataclass(frozen=True)
class ConditionValidation:
    """One condition's report. `passed`: tolerance test and samples; `proved`: its identity
    also proved (Löfberg's test or exactly). `exact` is None when no exact certificate was
    attempted; `sampled` is None when the set had no admissible sample."""
    name: str
    margin: float
    bound: float               # N₀·ε + δ₀, what the margin must cover (Löfberg)
    residual: float
    multiplier_min_eig: float
    lofberg: bool
    exact: bool | None
    samples: int
    worst_sample: float
    sampled: bool | None
    passed: bool
    note: str = ""

    @property
    def proved(self) -> bool:
        return self.lofberg or bool(self.exact)

    def as_dict(self) -> dict:
        return {k: (float(v) if isinstance(v, (float, np.floating)) else v)
                for k, v in self.__dict__.items()}


@dataclass(frozen=True)
class Validation:
    verified: bool             # solver success, tolerance tests and samples
    proved: bool               # and every identity proved (Löfberg's test or exact)
    reason: str
    conditions: tuple          # tuple[ConditionValidation]
    exact: ExactReport | None
    seconds: float
    source: str = ""           # "result" or the file checked

    def failed(self) -> list:
        return [c for c in self.conditions if not c.passed]

    def report(self) -> list[dict]:
        return [c.as_dict() for c in self.conditions]

    def as_dict(self) -> dict:
        return {"verified": self.verified, "proved": self.proved, "reason": self.reason,
                "seconds": self.seconds,
                "source": self.source, "conditions": self.report(),
                "exact": self.exact.as_dict() if self.exact is not None else None}

    def summary(self) -> str:
        """A table for the terminal."""
        level = ("VERIFIED AND PROVED" if self.proved else "VERIFIED, NOT PROVED"
                 if self.verified else "NOT VERIFIED")
        lines = [f"{self.source}: {level} — {self.reason} ({self.seconds:.2f} s)",
                 f"  {'condition':34s} {'margin':>10s} {'N₀ε+δ':>9s} {'residual':>9s} "
                 f"{'Löfberg':>7s} {'exact':>5s} {'samples':>8s} {'worst':>10s}"]
        for c in self.conditions:
            exact = "—" if c.exact is None else ("yes" if c.exact else "NO")
            lines.append(
                f"  [{'ok ' if c.passed else 'FAIL'}{'*' if c.passed and not c.proved else ' '}] "
                f"{c.name[:27]:27s} {c.margin:10.3g} "
                f"{c.bound:9.2g} {c.residual:9.2g} {'yes' if c.lofberg else 'no':>7s} "
                f"{exact:>5s} {c.samples:8d} {c.worst_sample:10.3g}"
                + (f"  {c.note}" if c.note else ""))
        if self.verified and not self.proved:
            lines.append("  * passes the tolerance test and the samples; identity not proved")
        if self.exact is not None:
            lines.append(f"  exact certificate: {'passed' if self.exact.passed else 'FAILED'} "
                         f"in {self.exact.seconds:.2f} s ({self.exact.rows} rows, "
                         f"{self.exact.unknowns} unknowns; V moved by "
                         f"{self.exact.shared_change:.2g})"
                         + (f" — {self.exact.note}" if not self.exact.passed else ""))
        return "\n".join(lines)


def _widths(system, cond, g_O, g_I, options) -> dict:
    """The sampling box of a condition: G_I's for the inner conditions, else G_O's (θ through
    its bound), divided by the program's scaling of each variable."""
    from .analysis.shapes import sampling_widths
    shape = g_I if g_I is not None and INNER_LABEL in cond.labels else g_O
    widths = sampling_widths(system, shape)
    scale = dict(options.scale) if options is not None else {}
    return {vid: (w / scale[vid] if vid in scale else w) for vid, w in widths.items()}


def _sample(ident: Identity, env, widths, n) -> SampleCheck | None:
    cond = ident.condition
    if ident.trivial.startswith("the set is empty"):
        return None
    num = lambda p: numeric_polynomial(p, env)
    return sample_condition(ident.name, num(cond.p), [num(g) for g in cond.inequalities],
                            [num(h) for h in cond.equalities], cond.indeterminates,
                            cond.ideal.pairs, n=n, half_widths=widths, batches=BATCHES,
                            auxiliary=cond.auxiliary)


def _exact_note(report: ExactReport, name: str) -> str:
    return report.record(name).note or "no exact certificate"


def _validate(idents, env, samples, n_samples, problem=None, exact=None, psd_min=np.inf,
              status_note="", source="result", t0=None, exact_input=None) -> Validation:
    """Combine the identity checks, the samples and (when asked or needed) the exact
    certificate into one Validation. exact_input: () → (identities, env) for the exact step
    when it differs from the checked ones (`check_file`: V's coefficients as unknowns)."""
    checks = [check_identity(i, env) for i in idents]
    need = any(not c.strict for c in checks)
    report = None
    if exact or (exact is None and need):
        report = exact_identities(*(exact_input() if exact_input else (idents, env)), problem)
    rows = []
    for ident, c, s in zip(idents, checks, samples):
        ex = None if report is None or ident.trivial else report.record(ident.name).passed
        notes = [c.note] if c.note else []
        sampled = None if s is None or s.samples == 0 else s.passed
        if s is not None:
            if s.note:
                notes.append(s.note)
            elif s.samples < n_samples and s.samples:
                notes.append(f"only {s.samples} admissible samples")
        if not (c.strict or ex):
            notes.append("identity not proved: " + (
                "margin below N₀ε + δ" if c.margin < c.bound else "Löfberg's test fails")
                + ("" if ex is None else "; exact: " + _exact_note(report, ident.name)))
        rows.append(ConditionValidation(
            ident.name, c.margin, c.bound, c.residual, c.multiplier_min_eig, c.strict, ex,
            s.samples if s else 0, s.worst if s else float("nan"), sampled,
            c.passed and sampled is not False, "; ".join(notes)))
    parts = [f"{r.name}: {r.note}" for r in rows if not r.passed]
    if psd_min < 0:
        parts.append(f"a problem PSD matrix has λ_min = {psd_min:.3g}")
    if status_note:
        parts.insert(0, status_note)
    unproved = [r.name for r in rows if r.passed and not r.proved]
    ok = not parts
    if not ok:
        reason = "not verified: " + "; ".join(parts)
    elif unproved:
        reason = (f"every condition within tolerance and sampled; {len(unproved)} of "
                  f"{len(rows)} not proved ({', '.join(unproved)})")
    else:
        reason = "every condition proved and sampled"
    return Validation(ok, ok and not unproved, reason, tuple(rows), report,
                      time.perf_counter() - (t0 or time.perf_counter()), source)


def validate(result, n_samples: int = N_SAMPLES, exact: bool | None = None) -> Validation:
    """Validate a Result (see the module docstring). exact: True always computes the exact
    certificate, False never, None (default) when some condition fails Löfberg's test."""
    t0 = time.perf_counter()
    solution = result.solution
    if solution is None or not solution.has_values:
        return Validation(False, False, f"not verified: no solved certificate ({result.reason})",
                          (), None, time.perf_counter() - t0)
    status_note = ("" if solution.status is Status.SOLVED else
                   f"solver {solution.solver} reported {solution.status.value}")
    idents, env = identities(solution)
    program = solution.program
    samples = [_sample(i, env, _widths(result.system, i.condition, result.g_O, result.g_I,
                                       program.options), n_samples) for i in idents]
    return _validate(idents, env, samples, n_samples, program.problem, exact,
                     problem_psd_min(program, env), status_note, "result", t0)


def _model_conditions(cert, system, V, g_O, g_I, names, lift=()) -> dict:
    """The conditions the file names, re-expanded from the model (by name); lift: the
    variables z of a lifted H⁻¹ (`lyapunov_conditions`)."""
    positivity = {"global": "global", "safety": None}.get(cert["kind"], "local")
    stats = cert.get("stats") or {}
    eps = float(stats.get("eps", 1e-3))
    controller = ([polynomial_from_json(u, system.poly.x) for u in cert["controller"]]
                  if cert.get("controller") else None)
    out = {}
    shaped = ([boundary_condition(system, V, g_O)] if g_O is not None else []) + (
        [inner_condition(system, V, g_I), inner_containment_condition(system, V, g_I, g_O)]
        if g_I is not None else [])
    if cert["kind"] == "safety" and stats.get("unsafe"):     # (34): the recorded sets
        from .analysis.safety import unsafe_conditions
        sets = {name: [polynomial_from_json(u, system.poly.x) for u in us]
                for name, us in stats["unsafe"].items()}
        shaped += unsafe_conditions(system, V, sets, g_O)
    for c in shaped:
        out[c.name] = c
    for friction in FRICTION_MODES:       # the names tell the friction model apart
        for c in lyapunov_conditions(system, V, region=g_O, controller=controller, eps=eps,
                                     positivity=positivity, friction=friction, lift=lift):
            out.setdefault(c.name, c)
        if names <= set(out):
            break
    return out


def _same(a, b, tol=1e-9) -> bool:
    diff = (a - b).monomial_to_coefficient_map().values()
    scale = max([1.0] + [abs(c.Evaluate()) for c in a.monomial_to_coefficient_map().values()])
    return all(abs(c.Evaluate()) <= tol * scale for c in diff)


def check_file(path, n_samples: int = N_SAMPLES, exact: bool | None = None,
               system=None) -> Validation:
    """Re-validate a certificate file without a solver: conditions re-expanded from the
    model, identities re-proved from the file's Gram matrices, fresh samples. exact: as in
    `validate`, with V's coefficients unknowns of the exact system near the file's values, as
    for a Result (a tight condition holds only up to the rounding of V's printed floats);
    its re-centring rounds (`sos.exact`) solve small SDPs. The report says how far the
    exact V is from the file's (`ExactReport.shared_change`)."""
    t0 = time.perf_counter()
    cert = load(path, system)
    system = system or cert.system()
    x = system.poly.x
    V, g_O, g_I = (cert.polynomial(k, x) for k in ("V", "g_O", "g_I"))
    if not cert.conditions:
        raise CertificateError(f"{path} holds no certificate (the analysis did not solve): "
                               "nothing to re-prove")
    names = {e["name"] for e in cert.conditions}
    lift = lifted_variables(system) if (cert.get("stats") or {}).get("lift") else ()
    model = _model_conditions(cert, system, V, g_O, g_I, names, lift)
    missing = sorted(names - set(model))
    if missing:
        why = ("its unsafe sets are not recorded in the file; validate the Result from Python"
               if any(m.startswith(UNSAFE_PREFIX) for m in missing) else
               "a mismatched file")
        raise CertificateError(f"{path} certifies conditions {missing} that the model does not "
                               f"produce for a {cert['kind']!r} result: {why}")
    options = cert.compile_options(list(x) + list(lift))
    mirror = Mirror.from_signs(system.poly.mirror)   # a tied image is stored "fixed": untie
    idents, samples, blocks = [], [], {}
    for entry in cert.conditions:
        pre, _, trivial = presolve(model[entry["name"]], options)
        if entry.get("trivial"):
            if not trivial:
                raise CertificateError(f"{path} calls {entry['name']!r} trivial "
                                       f"({entry['trivial']}), but the model's condition is "
                                       "not: a mismatched or edited file")
            ident = Identity(entry["name"], pre, (), trivial)
        else:
            recorded = entry.get("p")
            if recorded is None or not _same(pre.p, polynomial_from_json(recorded,
                                                                         pre.indeterminates)):
                raise CertificateError(
                    f"{path}: condition {entry['name']!r} re-expanded from the model differs "
                    "from the one certified (another ε, friction model or compile options?); "
                    "re-run the analysis and save it again")
            blocks[entry["name"]] = cert.blocks(entry, pre)
            ident = untie(Identity(entry["name"], pre, blocks[entry["name"]]), mirror)
        idents.append(ident)
        samples.append(_sample(ident, {}, _widths(system, pre, g_O, g_I, options), n_samples))

    def shared_V():
        """The identities again with V = Σ c_k m_k, c_k unknowns starting at the file's (a
        second expansion, on demand: which conditions are trivial, e.g. V̇ ≡ 0 for a given
        energy, is decided for the file's numeric V, as when it was saved)."""
        terms = V.monomial_to_coefficient_map()
        cs = [Variable(f"V{k}") for k in range(len(terms))]
        Vs = Polynomial({m: Expression(c) for m, c in zip(terms, cs)})
        env = {c.get_id(): float(e.Evaluate()) for c, e in zip(cs, terms.values())}
        conds = _model_conditions(cert, system, Vs, g_O, g_I, names, lift)
        out = [ident if ident.trivial else untie(Identity(
            ident.name, presolve(conds[ident.name], options)[0], blocks[ident.name]), mirror)
            for ident in idents]
        return out, env

    return _validate(idents, {}, samples, n_samples, None, exact, np.inf, "", str(path), t0,
                     shared_V if V is not None else None)
