"""The gate every `verify_*` passes through: a result is *verified* only when

1. the solver reported success (its own status, not Drake's `is_success()`),
2. the projected certificate passes the Gram-margin / residual check (`sos.check`), and
   its positivity margin is not too small for V's scale (`conditions.margin_weakness`,
   the trust gate's rule),
3. every condition holds on sampled admissible points (`sampling`; up to n_samples each,
   the count reached named in the reason when a thin set gets fewer).

Otherwise the reason names the failing condition and by how much."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..conditions import INNER_LABEL as INNER, ConditionName, decay_weakness, margin_weakness
from ..defaults import N_SAMPLES
from ..sampling import inner_box, sample_condition
from ..sos import ProgramCheck, Status, check_solution
from ..sos.check import (construction_size, decision_values, frame_ratio,
                         numeric_polynomial as _numeric, reframed_polynomial, scale_floor)
from ..sos.program import Solution
from ..sos.trivial import is_empty_set

__all__ = ["Verdict", "certify", "numeric_solution_env"]

ITERATE_TOL = 1e-5        # Gram margin / residual accepted for an alternation's iterate


@dataclass(frozen=True)
class Verdict:
    verified: bool
    reason: str
    check: ProgramCheck | None
    samples: tuple            # tuple[sampling.SampleCheck]

    def report(self) -> list[dict]:
        """One row per condition: margin, residual, worst sampled value, pass/fail."""
        rows = {}
        for c in (self.check.conditions if self.check else ()):
            rows[c.name] = {"condition": c.name, "margin": c.margin,
                            "multiplier_min_eig": c.multiplier_min_eig,
                            "residual": c.residual, "strict": c.strict,
                            "sos_passed": c.passed, "note": c.note}
        for s in self.samples:
            row = rows.setdefault(s.name, {"condition": s.name})
            row.update({"samples": s.samples, "worst_sample": s.worst,
                        "sample_passed": s.passed})
            if s.note:
                row["note"] = (row.get("note", "") + "; " + s.note).strip("; ")
        return list(rows.values())


def numeric_solution_env(solution: Solution) -> dict:
    """{decision-variable id: value} after projection onto the equalities."""
    return decision_values(solution)


def _weakness(solution: Solution, env) -> str:
    """The gate's rules on the claim's margins (`conditions.margin_weakness`,
    `decay_weakness`), for the numeric V, in the state's own units as the check was; ""
    without a claim or when they hold."""
    problem = solution.program.problem
    claim = problem.claim
    if claim is None:
        return ""
    V = _numeric(claim.V, env)
    weak = [margin_weakness(V, claim.eps)]
    continuous = [r for r in solution.program.records if r.name == ConditionName.CONTINUOUS]
    if claim.decay is not None and continuous:
        own = reframed_polynomial(continuous[0].condition.p,
                                  frame_ratio(solution.program.options.scale, ()))
        weak.append(decay_weakness(problem.system, V, claim.decay, claim.lift,
                                   construction_size(own, env)))
    return "; ".join(w for w in weak if w)


def certify(solution: Solution, n_samples: int = N_SAMPLES, half_widths=None,
            seed: int = 0, allow_inaccurate: bool = False) -> Verdict:
    """Apply the three tests above to a solved program. `allow_inaccurate` lets an
    "inaccurate" solve through to tests 2–3, checked to ITERATE_TOL: for the intermediate
    iterates of an alternation only (the next half-step re-solves every multiplier but the
    one it holds fixed, and the reported certificate is re-proved from scratch), never for
    a reported certificate."""
    accepted = (Status.SOLVED, Status.INACCURATE) if allow_inaccurate else (Status.SOLVED,)
    tol = ITERATE_TOL if allow_inaccurate else None
    if solution.status not in accepted:
        return Verdict(False, f"solver {solution.solver} reported {solution.status.value} "
                       f"({solution.raw_status}): not verified", None, ())
    check = (check_solution(solution) if tol is None
             else check_solution(solution, tol, tol, fixed_ok=True))
    if not check.passed:                # no samples can rescue it: spare their cost
        parts = [f"{c.name}: {c.note}" for c in check.failed()] or [
            f"a region matrix has λ_min = {check.psd_min_eig:.3g}"]
        return Verdict(False, "not verified: " + "; ".join(parts), check, ())
    env = numeric_solution_env(solution)
    weak = _weakness(solution, env)
    if weak:
        return Verdict(False, "not verified: " + weak, check, ())
    floor = scale_floor(solution.program.problem.V, env, solution.program.options.scale)
    samples = []
    for rec in solution.program.records:
        cond = rec.condition
        if is_empty_set(rec.trivial):
            continue
        gs = [_numeric(g, env) for g in cond.inequalities]
        widths = half_widths or {}
        if INNER in cond.labels:        # V ≤ 1 on G_I: sample inside G_I's own box
            widths = inner_box(gs[cond.labels.index(INNER)], cond.indeterminates,
                               cond.ideal.pairs, widths)
        samples.append(sample_condition(
            rec.name, _numeric(cond.p, env), gs,
            [_numeric(h, env) for h in cond.equalities], cond.indeterminates,
            cond.ideal.pairs, n=n_samples, half_widths=widths, seed=seed,
            auxiliary=cond.auxiliary, floor=floor, **({} if tol is None else {"tol": tol})))
    bad_samples = [s for s in samples if not s.passed]
    if bad_samples:
        parts = [f"{s.name}: {s.note} (x = {np.round(s.worst_point, 4).tolist()})"
                 for s in bad_samples]
        return Verdict(False, "not verified: " + "; ".join(parts), check, tuple(samples))
    thin = [f"{s.name} ({s.samples})" for s in samples if s.samples < n_samples]
    return Verdict(True, "verified" + (f"; sampled at fewer than {n_samples} admissible "
                                       f"points: {', '.join(thin)}" if thin else ""),
                   check, tuple(samples))
