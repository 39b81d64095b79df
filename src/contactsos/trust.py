"""The trust gate: whether a certificate — a Result or a file — proves its claim, decided
without trusting the solver or the file.

The input may be forged. What must be proved is never read from it: the claim (V, g_I, g_O,
the inner form, the controller, eps, the friction form, the lift, the unsafe sets, the
decay rate) is
turned into the complete list of conditions by `conditions.claim_conditions`, from the model
— Theorem 4 per contact, positivity, ∂G_O, the inner inclusion, each unsafe set — and a
certificate that lists one condition more or less is refused. Each condition is re-expanded
and presolved here (elimination, quotient ring, the recorded state scaling, each value
range-checked), so which conditions are trivial is re-derived; only the multipliers (Gram
matrices, τ coefficients) come from the certificate, and they are checked, not believed:

1. *Margin and residual* (`sos.check`): λ_min of σ₀'s Gram matrix Q₀ (the margin), the
   multipliers' λ_min, and ε = max |coefficient| of p − Σ σ_k g_k − Σ τ_l h_l − σ₀
   recomputed from the polynomials (mod the circle ideal); tolerances relative to the
   identity's scale max(‖p‖, ‖V‖), so scaling V or an identity changes no verdict.
2. *Sufficient criterion* (Löfberg, "Pre- and post-processing sum-of-squares programs in
   practice", IEEE TAC 54(5):1007–1011, 2009): λ_min(Q₀) ≥ N₀·ε + δ₀ with every residual
   monomial a product of σ₀'s basis monomials makes Q₀ + E ⪰ 0 an exact Gram matrix. Where it
   fails (a degenerate face), `sos.exact` rounds to rationals and projects (Peyrl & Parrilo,
   TCS 2008). A condition's identity is *proved* by either.
3. *Samples*: p ≥ −10⁻⁷·max(max|p|, ‖V‖) on up to 10⁵ admissible points (`sampling`; the
   count reached is reported per condition).

A condition *passes* when test 1 passes and no sample is negative; it is *proved* when its
identity is proved by test 2. The certificate is *verified* when every condition passes
(and, for a Result, the solver reported success), and *proved* when every condition is
proved — for the V the certificate carries: the file's V, or the exact V its recorded exact
certificate is for (rational; within 2·`sos.exact.SHARED_BOX` of V relative to ‖V‖). A
recorded exact certificate (rational Gram matrices) is checked in ℚ alone (`sos.exact.
verify_exact`); without one, an exact certificate is searched for. When that needs V moved,
the Validation carries the exact V and certificate found, but a file's proof is not counted
until `certificate.record_exact` writes them in (`contactsos check --record-exact`).
A positivity margin below `conditions.EPS_MIN`·‖V‖, or a decay term below EPS_MIN of its
identity's scale, is refused as too weak to show (`conditions.margin_weakness`,
`decay_weakness`). ρ is re-derived from g_I and the recorded inner shape, never read.
docs/trust.md says what this does and does not guarantee."""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from pydrake.symbolic import Expression, Polynomial, Variable

from .certificate import check_model, finite as cert_number, from_dict, load, result_to_dict
from .analysis.shapes import sampling_widths
from .conditions import (INNER_LABEL, ConditionName, claim_conditions,
                         decay_weakness, lifted_variables, margin_weakness)
from .errors import CertificateError, ModelError
from .defaults import N_SAMPLES
from .poly import max_coefficient
from .sampling import SampleCheck, sample_condition
from .sos import Status
from .sos.check import (Identity, check_identity, construction_size, frame_factor, frame_ratio,
                        plain_fields, reframed_block, reframed_polynomial, untie)
from .sos.exact import SHARED_BOX, ExactReport, exact_identities, verify_exact
from .sos.program import presolve
from .sos.trivial import Case, is_empty_set
from .sos.symmetry import Mirror

__all__ = ["ConditionValidation", "Validation", "validate", "check_file",
           "check_certificate", "EXACT_MOVE"]

BATCHES = 120                # at most BATCHES·n candidate points per condition
EXACT_MOVE = 2 * SHARED_BOX  # an exact V within this of V (relative to ‖V‖) is V's proof
SAME_P = 1e-9                # a recorded p within this (relative) is the model's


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
        return plain_fields(self)


@dataclass(frozen=True)
class Validation:
    """The gate's verdict. `V_exact`: ((Monomial, Fraction), ...), the exact V the proof is
    about when it is not the certificate's float V; `rho`: re-derived from g_I and the inner
    shape (None without a shape)."""
    verified: bool             # every condition passes (and a Result's solver succeeded)
    proved: bool               # and every identity proved, for the V the certificate carries
    reason: str
    conditions: tuple          # tuple[ConditionValidation]
    exact: ExactReport | None
    seconds: float
    source: str = ""           # "result" or the file checked
    rho: float | None = None
    V_exact: tuple | None = None
    claim: object = None
    model: str = ""            # which model was checked (a file's: example or embedded)

    @property
    def decay(self) -> float | None:
        """The decay rate the checked claim states (None without one)."""
        return getattr(self.claim, "decay", None)

    def failed(self) -> list:
        return [c for c in self.conditions if not c.passed]

    def report(self) -> list[dict]:
        return [c.as_dict() for c in self.conditions]

    def as_dict(self) -> dict:
        return {"verified": self.verified, "proved": self.proved, "reason": self.reason,
                "seconds": self.seconds, "source": self.source, "rho": self.rho,
                "decay": self.decay, "model": self.model,
                "conditions": self.report(),
                "exact": self.exact.as_dict() if self.exact is not None else None}

    def summary(self) -> str:
        """A table for the terminal."""
        level = ("VERIFIED AND PROVED" if self.proved else "VERIFIED, NOT PROVED"
                 if self.verified else "NOT VERIFIED")
        lines = [f"{self.source}: {level} — {self.reason} ({self.seconds:.2f} s)"]
        if self.model:
            lines.append(f"  model: {self.model}")
        if self.rho is not None:
            lines.append(f"  ρ = {self.rho:.6g} (re-derived: g_I = shape/ρ)")
        if self.decay is not None:
            lines.append(f"  decay rate α = {self.decay!r} /s: V ≤ e^(−αt) V(0) on the "
                         "certified set")
        lines.append(f"  {'condition':34s} {'margin':>10s} {'N₀ε+δ':>9s} {'residual':>9s} "
                     f"{'Löfberg':>7s} {'exact':>5s} {'samples':>8s} {'worst':>10s}")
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


# ------------------------------------------------------------------ entry points
def validate(result, n_samples: int = N_SAMPLES, exact: bool | None = None) -> Validation:
    """Validate a Result: its certificate, in memory exactly as `save` would write it, goes
    through the same gate as a file (`check_certificate`), and the solver must have
    reported success. exact: True always computes the exact certificate, False never, None
    (default) when some condition fails Löfberg's test; an exact V it finds (V moved) is
    the Validation's `V_exact`, which `Result.save(path, validation)` records."""
    t0 = time.perf_counter()
    solution = result.solution
    if solution is None or not solution.has_values or result.claim is None:
        return Validation(False, False, f"not verified: no solved certificate ({result.reason})",
                          (), None, time.perf_counter() - t0, "result")
    cert = from_dict(result_to_dict(result), "result")
    status_note = ("" if solution.status is Status.SOLVED else
                   f"solver {solution.solver} reported {solution.status.value}")
    return check_certificate(cert, result.system, n_samples, exact, "result", status_note,
                             own_exact=True)


def check_file(path, n_samples: int = N_SAMPLES, exact: bool | None = None,
               system=None) -> Validation:
    """Re-validate a certificate file without a solver (module docstring); `system`: the
    model, when it is not a built-in example the file names."""
    cert = load(path, system)
    if system is None:
        system, where = cert.resolve_model()
    else:
        where = f"{system.name!r} as given (its polynomial form is the file's)"
    found = check_certificate(cert, system, n_samples, exact, str(path))
    return dataclasses.replace(found, model=where)


def check_certificate(cert, system, n_samples: int = N_SAMPLES, exact: bool | None = None,
                      source: str = "the certificate", status_note: str = "",
                      own_exact: bool = False) -> Validation:
    """The gate on a loaded certificate (`certificate.Certificate`) for `system`.
    own_exact: an exact V found here proves the certificate (a Result's: the Validation
    carries it); otherwise (a file) only an exact V the file records does."""
    if not (isinstance(n_samples, int) and not isinstance(n_samples, bool) and n_samples >= 1):
        raise ModelError(f"n_samples = {n_samples!r}: give an integer ≥ 1")
    try:
        return _check(cert, system, n_samples, exact, source, status_note, own_exact)
    except OverflowError as exc:          # e.g. a recorded power that overflows a float
        raise CertificateError(f"{source} holds a number out of range ({exc})") from None


def _check(cert, system, n_samples, exact, source, status_note, own_exact) -> Validation:
    t0 = time.perf_counter()
    check_model(cert, system, source)
    claim = cert.claim(system)
    plan = _plan(cert, system, claim, source)
    samples = [None if is_empty_set(i.trivial) else
               _sample(i, plan.widths(i.condition), n_samples, c.scale)
               for i, c in zip(plan.idents, plan.checks)]
    report, V_exact, counts, note = None, None, True, ""
    if cert.has_exact:
        report, V_exact = _recorded_exact(plan, cert, system)
    elif exact or (exact is None and any(not c.strict for c in plan.checks)):
        report, V_exact, counts, note = _exact_step(plan, own_exact)
    parts = [status_note] if status_note else []
    weak = _weakness(plan)
    if weak:
        parts.append(weak)
    rows = _rows(plan.idents, plan.checks, samples, report, counts, n_samples,
                 V_exact is None)
    parts += [f"{r.name}: {r.note}" for r in rows if not r.passed]
    unsampled = [r.name for r, i in zip(rows, plan.idents)
                 if not is_empty_set(i.trivial) and not r.samples]
    return _verdict(rows, parts, unsampled, note, t0, source, plan, report, V_exact)


# ------------------------------------------------------------------ the plan
@dataclass
class _Plan:
    """What the gate checks: the claim's conditions, presolved in the state's own units
    (`idents`: V numeric, so which conditions are trivial is decided here; `symbolic`:
    V = Σ c_k m_k with c_k unknowns at V's floats, `env`, `var_of`: monomial → c_k), with
    the certificate's multipliers. Tolerances are judged there, against what p is built
    from (`sos.check.construction_size`): no frame the certificate records can move them. A
    trivial condition that is not an empty set keeps a symbolic identity with no
    multiplier, so that an exact V must keep it (p ≡ 0) too. `search`: the same pair in the
    frame the certificate was written in (where its solver worked), for the exact step's
    search; `to_checked`: the ratio that moves what it finds back (`reframed_block`)."""
    system: object
    claim: object
    idents: list
    symbolic: list
    env: dict
    var_of: dict
    checks: list
    rho: float | None
    search: tuple
    to_checked: dict

    def widths(self, cond) -> dict:
        """The sampling box of a condition: G_I's for the inner conditions, else G_O's (θ
        through its bound)."""
        claim = self.claim
        shape = (claim.g_I if claim.g_I is not None and INNER_LABEL in cond.labels
                 else claim.g_O)
        return sampling_widths(self.system, shape)

    @property
    def V_in_constraints(self) -> bool:
        """Whether V enters a constraint (the containment form's V ≥ 1): then an exact V
        cannot be solved for (the identity would be bilinear) and the exact step keeps V."""
        ids = {c.get_id() for c in self.var_of.values()}
        return any(v.get_id() in ids for i in self.symbolic if not i.trivial
                   for g in i.condition.inequalities + i.condition.equalities
                   for c in g.monomial_to_coefficient_map().values()
                   for v in c.GetVariables())


def _plan(cert, system, claim, source) -> _Plan:
    """Every condition the claim requires, presolved in the state's own units, matched one
    to one with the certificate's entries (CertificateError for a missing, extra or
    mismatched one); the certificate's multipliers moved from the frame it was written in
    (its recorded scales, powers of two) to the state's units, exactly."""
    entries = {e["name"]: e for e in cert.conditions}
    if not cert.section("program") or not entries:
        raise CertificateError(f"{source} holds no certificate (the analysis did not solve): "
                               "nothing to re-prove")
    required = claim_conditions(system, claim)
    names = [c.name for c in required]
    missing = [n for n in names if n not in entries]
    extra = sorted(set(entries) - set(names))
    if missing or extra:
        raise CertificateError(
            f"{source} does not certify the conditions its {claim.kind!r} claim requires"
            + (f"; missing: {missing}" if missing else "")
            + (f"; not required: {extra}" if extra else "")
            + ": an incomplete or mismatched file")
    lift = lifted_variables(system) if claim.lift else ()
    written = cert.compile_options(list(system.poly.x) + list(lift))
    terms = claim.V.monomial_to_coefficient_map()
    cs = [Variable(f"V{k}") for k in range(len(terms))]
    env = {c.get_id(): float(e.Evaluate()) for c, e in zip(cs, terms.values())}
    Vs = Polynomial({m: Expression(c) for m, c in zip(terms, cs)})
    symbolic = {c.name: c for c in claim_conditions(system, dataclasses.replace(claim, V=Vs))}
    frames = {}
    for frame, options in (("checked", dataclasses.replace(written, scale=())),
                           ("written", written)):
        ratio = frame_ratio(written.scale, options.scale)
        frames[frame] = _identities(required, symbolic, options, ratio, entries, cert,
                                    system, source)
    (idents, sym), search = frames["checked"], frames["written"]
    checks = [check_identity(i) if i.trivial else check_identity(s, env)
              for i, s in zip(idents, sym)]
    return _Plan(system, claim, idents, sym, env, dict(zip(terms, cs)), checks,
                 _derived_rho(cert, system, claim, source), search,
                 frame_ratio(written.scale, ()))


def _identities(required, symbolic, options, ratio, entries, cert, system, source):
    """(numeric identities, symbolic identities) of the required conditions presolved with
    `options`, the certificate's multipliers moved into that frame by `ratio`."""
    mirror = Mirror.from_signs(system.poly.mirror)     # a tied image is stored "fixed": untie
    idents, sym = [], []
    for cond in required:
        entry = entries[cond.name]
        pre, _, trivial = presolve(cond, options)
        if trivial:                                     # re-derived, whatever the file says
            ident = Identity(cond.name, pre if pre is not None else cond, (), trivial)
            idents.append(ident)
            sym.append(ident if is_empty_set(trivial) else Identity(
                cond.name, presolve(symbolic[cond.name], options)[0]))
            continue
        if entry["trivial"]:
            raise CertificateError(f"{source} calls {cond.name!r} trivial "
                                   f"({entry['trivial']}), but the model's condition is not: "
                                   "a mismatched or edited file")
        _same_p(entry, pre, ratio, source)
        blocks = tuple(reframed_block(b, ratio) for b in cert.blocks(entry, pre))
        idents.append(untie(Identity(cond.name, pre, blocks), mirror))
        sym.append(untie(Identity(cond.name, presolve(symbolic[cond.name], options)[0],
                                  blocks), mirror))
    return idents, sym


def _same_p(entry, pre, ratio, source):
    """The recorded p (in the certificate's frame) is the model's (else the file is of
    another ε, friction or options)."""
    from .certificate import polynomial_from_json
    if entry.get("p") is None:
        raise CertificateError(f"{source}: condition {entry['name']!r} records no p")
    recorded = reframed_polynomial(polynomial_from_json(
        entry["p"], pre.indeterminates, f"the p of {entry['name']!r}"), ratio)
    diff = (pre.p - recorded).monomial_to_coefficient_map().values()
    scale = max_coefficient(pre.p)
    if any(abs(c.Evaluate()) > SAME_P * max(scale, 1e-300) for c in diff):
        raise CertificateError(
            f"{source}: condition {entry['name']!r} re-expanded from the model differs from "
            "the one certified (another ε, decay rate, friction model or compile options?); "
            "re-run the "
            "analysis and save it again")


def _derived_rho(cert, system, claim, source) -> float | None:
    """ρ with g_I = shape/ρ, from the recorded inner shape; the recorded ρ and the bracket's
    lower end must agree with it (CertificateError: an edited file)."""
    shape, rho = cert.shape(system), cert.number("rho")
    bracket = cert.get("bracket")
    if shape is None:
        if rho is not None or bracket is not None:
            raise CertificateError(f"{source} records ρ without the inner shape it scales")
        return None
    if claim.g_I is None:
        raise CertificateError(f"{source} records an inner shape but no g_I")
    S = shape.monomial_to_coefficient_map()
    G = claim.g_I.monomial_to_coefficient_map()
    if not S or not isinstance(bracket, list) or len(bracket) != 2:
        raise CertificateError(f"{source}: an inner shape needs terms and a bracket [lo, hi]")
    lo, hi = (cert_number(v, f"{source}: the bracket's ends") for v in bracket)
    top = max(S, key=lambda m: abs(S[m].Evaluate()))
    if top not in G or G[top].Evaluate() == 0:
        raise CertificateError(f"{source}: g_I is not a multiple of the inner shape")
    derived = S[top].Evaluate() / G[top].Evaluate()
    size = abs(S[top].Evaluate())
    if not derived > 0 or set(S) != set(G) or any(
            abs(S[m].Evaluate() - derived * G[m].Evaluate()) > 1e-12 * size for m in S):
        raise CertificateError(f"{source}: g_I is not the inner shape divided by a ρ > 0")
    if rho is None or abs(rho - derived) > 1e-12 * derived:
        raise CertificateError(f"{source} records ρ = {rho}, but its g_I is the inner shape "
                               f"divided by {derived:.6g}: an edited file")
    if not (abs(lo - derived) <= 1e-12 * derived and hi >= lo):
        raise CertificateError(f"{source}: the bracket {bracket} does not start at ρ = "
                               f"{derived:.6g}")
    return derived


def _weakness(plan) -> str:
    """Why the claim is too weak to certify what it promises ("" when it is not): a
    positivity margin, or a decay rate's term α V det H in (9), below EPS_MIN of the scale
    it is judged against (V's; the continuous identity's construction size), where the
    check's tolerance could absorb it."""
    claim = plan.claim
    out = [weak] if (weak := margin_weakness(claim.V, claim.eps)) else []
    ident = next((i for i in plan.symbolic if i.name == ConditionName.CONTINUOUS), None)
    if ident is not None:       # a missing condition is refused elsewhere
        scale = construction_size(ident.condition.p, plan.env)
        if weak := decay_weakness(plan.system, claim.V, claim.decay, claim.lift, scale):
            out.append(weak)
    return "; ".join(out)


def _sample(ident: Identity, widths, n, scale) -> SampleCheck:
    cond = ident.condition
    return sample_condition(ident.name, cond.p, list(cond.inequalities),
                            list(cond.equalities), cond.indeterminates, cond.ideal.pairs, n=n,
                            half_widths=widths, batches=BATCHES, auxiliary=cond.auxiliary,
                            floor=scale)


# ------------------------------------------------------------------ the exact step
def _homogeneous_scale(claim) -> float:
    """A power of two c with ‖c·V‖ ≈ 1 for a global claim, whose conditions are linear in
    (V, eps) — so c·p, c·Q is the same claim, exactly — and 1 for the others (their level
    sets fix V's scale): the exact step's roundings and faces are then scale-free."""
    if claim.kind != "global":
        return 1.0
    return 2.0 ** -round(math.log2(max_coefficient(claim.V)))


def _times(ident: Identity, c: float, p=None) -> Identity:
    """ident for c·V (c a power of two: exact): p (or the given p) and every multiplier
    times c."""
    if c == 1.0 or (ident.trivial and ident.trivial.case is not Case.ZERO):
        return ident
    cond = ident.condition
    return Identity(ident.name, dataclasses.replace(cond, p=c * (cond.p if p is None else p)),
                    tuple(dataclasses.replace(b, value=(c * b.value if b.kind == "fixed"
                                                        else c * np.asarray(b.value)))
                          for b in ident.blocks), ident.trivial)


def _unscaled(report: ExactReport, c: float) -> ExactReport:
    """An exact report of c·V's identities, for V's: every exact value divided by c."""
    if c == 1.0:
        return report
    f = Fraction(c)
    block = lambda b: dataclasses.replace(b, value=(
        tuple(tuple(v / f for v in row) for row in b.value) if b.kind == "sos"
        else tuple(v / f for v in b.value)))
    records = tuple(dataclasses.replace(r, blocks=tuple(map(block, r.blocks)))
                    for r in report.records)
    return dataclasses.replace(report, records=records,
                               shared=tuple((n, v / f) for n, v in report.shared),
                               shared_change=report.shared_change / c)


def _moved_report(report: ExactReport, ratio) -> ExactReport:
    """An exact report found in the frame the certificate was written in, moved into the
    checked frame: each block's entries times the exact power-of-two factors of its basis
    monomials (`sos.check.reframed_block`, in ℚ)."""
    if not ratio:
        return report

    def block(b):
        R = [Fraction(frame_factor(m, ratio)) for m in b.basis]
        value = (tuple(tuple(v * R[i] * R[j] for j, v in enumerate(row))
                       for i, row in enumerate(b.value)) if b.kind == "sos"
                 else tuple(v * R[i] for i, v in enumerate(b.value)))
        return dataclasses.replace(b, value=value)
    return dataclasses.replace(report, records=tuple(
        dataclasses.replace(r, blocks=tuple(map(block, r.blocks))) for r in report.records))


def _recorded_exact(plan: _Plan, cert, system):
    """(report, exact V or None) of the certificate's recorded exact certificate, checked in
    ℚ (`sos.exact.verify_exact`) for the exact V it records, or for V's floats."""
    V_exact = cert.exact_V(system)
    if V_exact is None:
        idents, pins = plan.idents, []
    else:
        if plan.V_in_constraints:
            raise CertificateError("an exact V is recorded for a claim whose constraints "
                                   "hold V (containment form): no such certificate is written")
        _check_exact_V(plan.claim.V, V_exact, plan.var_of)
        idents, pins = plan.symbolic, [(plan.var_of[m], c) for m, c in V_exact]
    recorded = {i.name: cert.exact_blocks(i.condition) for i in idents if not i.trivial}
    return verify_exact(idents, pins, recorded), V_exact


def _exact_step(plan: _Plan, own_exact):
    """(report, exact V or None, whether it proves the certificate, note): an exact
    certificate searched for (`sos.exact`) — for V's floats first; when that fails, V may
    move within the trust box (unless V enters a constraint), and the exact V found proves
    the certificate only if `own_exact` (a Result's: the Validation carries it); a file must
    record it first (`certificate.record_exact`)."""
    c = _homogeneous_scale(plan.claim)
    numeric, symbolic = plan.search
    back = lambda report: _moved_report(_unscaled(report, c), plan.to_checked)
    report = back(exact_identities([_times(i, c) for i in numeric], {}))
    if report.passed or plan.V_in_constraints:
        return report, None, True, ""
    env = {vid: c * v for vid, v in plan.env.items()}
    moved = back(exact_identities([_times(i, c) for i in symbolic], env))
    if not moved.passed:       # V fixed, the identities were independent: their own passes
        return report, None, True, ""
    by_name = {v.get_name(): m for m, v in plan.var_of.items()}
    found = tuple((by_name[name], value) for name, value in moved.shared if name in by_name)
    if own_exact:
        return moved, found, True, ""
    return moved, found, False, (
        f"an exact V within {moved.shared_change:.2g} of the file's V is proved, but the "
        "file does not record it (`contactsos check FILE --record-exact` writes it in)")


def _check_exact_V(V, V_exact, var_of):
    """A recorded exact V has V's monomials and lies within EXACT_MOVE of it (relative)."""
    coeffs = V.monomial_to_coefficient_map()
    size = max_coefficient(V)
    if {m for m, _ in V_exact} != set(var_of) or len(V_exact) != len(var_of):
        raise CertificateError("the recorded exact V is over other monomials than V")
    far = max(abs(float(c) - coeffs[m].Evaluate()) for m, c in V_exact)
    if far > EXACT_MOVE * size:
        raise CertificateError(f"the recorded exact V differs from V by {far:.3g} "
                               f"({far / size:.3g} of V's scale, more than {EXACT_MOVE:g}): "
                               "it is another function")


# ------------------------------------------------------------------ the verdict
def _rows(idents, checks, samples, report, counts, n_samples, floats) -> list:
    """One ConditionValidation per identity; `counts`: whether the exact report's proofs
    are about the V the certificate carries; `floats`: whether that V is the float one, so
    that Löfberg's test (run on the floats) proves it too."""
    rows = []
    for ident, c, s in zip(idents, checks, samples):
        # p ≡ 0 for V's floats: settled for them, and for an exact V unless it is ZERO
        settled = bool(ident.trivial) and (floats or ident.trivial.case is not Case.ZERO)
        lofberg = c.strict and (floats or bool(settled))                # says nothing of V_exact
        ex = None if report is None or settled else (
            report.record(ident.name).passed and counts)
        notes = [c.note] if c.note else []
        sampled = None if s is None or s.samples == 0 else s.passed
        if s is not None:
            if s.note:
                notes.append(s.note)
            elif s.samples < n_samples:
                notes.append(f"sampled at {s.samples} of the {n_samples} points asked for")
        if not (lofberg or ex):
            why = report.record(ident.name).note if ex is not None else ""
            notes.append("identity not proved: " + (
                "margin below N₀ε + δ" if c.margin < c.bound else "Löfberg's test fails")
                + (f"; exact: {why or 'no exact certificate'}" if ex is not None else ""))
        rows.append(ConditionValidation(
            ident.name, c.margin, c.bound, c.residual, c.multiplier_min_eig, lofberg, ex,
            s.samples if s else 0, s.worst if s else float("nan"), sampled,
            c.passed and sampled is not False, "; ".join(notes)))
    return rows


def _verdict(rows, parts, unsampled, note, t0, source, plan, report, V_exact) -> Validation:
    ok = not parts
    unproved = [r.name for r in rows if r.passed and not r.proved]
    sampled = (f"; {len(unsampled)} with no admissible sample ({', '.join(unsampled)})"
               if unsampled else ", and sampled")
    if not ok:
        reason = "not verified: " + "; ".join(parts)
    elif unproved:
        reason = (f"every condition within tolerance{sampled}; {len(unproved)} of {len(rows)} "
                  f"not proved ({', '.join(unproved)})" + (f": {note}" if note else ""))
    else:
        reason = "every condition proved" + sampled + (
            "" if V_exact is None else " (for the exact V the certificate carries)")
    return Validation(ok, ok and not unproved, reason, tuple(rows), report,
                      time.perf_counter() - t0, source, plan.rho, V_exact, plan.claim)
