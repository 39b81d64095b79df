"""Term sparsity against the dense program in the same run (issue 22): each row's SDP
size (largest Gram block, blocks, Σn⁶, variables), build and solve seconds, solver status,
and — for the bisections — the verified ρ and whether `validate` (the trust gate, which
knows nothing of sparsity) passes. Ratios are against the dense row. Asserts nothing
about time.

    python benchmarks/sparsity_bench.py [--modes dense,block,chordal] [--rows programs]
        rows: programs (one program (33)/(34) each), bisection (wheel quartic, stool
        quadratic to tol 0.01), glider (one quartic safety trial at ρ = 0.042), csp (the
        correlative-sparsity graph of each condition of program (33), every example)
"""

import argparse
import time
import warnings

from growth import build

from contactsos.analysis.common import candidate
from contactsos.analysis.region import verify_region
from contactsos.analysis.regional import region_program, region_setup
from contactsos.analysis.safety import verify_safety
from contactsos.examples import EXAMPLES, perching_glider, rimless_wheel, stool
from contactsos.examples.perching_glider import unsafe_sets
from contactsos.sos import CompileOptions, compile_problem
from contactsos.trust import validate

PROGRAMS = [
    ("rimless wheel, quartic V, (33) at ρ = 0.5", rimless_wheel, 4, 0.5),
    ("stool, quadratic V, (33) at ρ = 2", stool, 2, 2.0),
]
BISECTIONS = [("rimless wheel, quartic V", rimless_wheel, 4), ("stool, quadratic V", stool, 2)]


def _size(size):
    b = size.psd_blocks
    return f"{b[0]} | {len(b)} | {sum(n**6 for n in b):.1e} | {size.decision_variables}"


def program_row(make, degree, rho, mode):
    program, build_s = build(make(), degree, mode, rho)
    solution = program.solve("clarabel")
    return (
        _size(program.size),
        build_s,
        solution.solve_seconds,
        f"{solution.status.value} ({solution.raw_status})",
    )


def bisection_row(make, degree, mode):
    t = time.perf_counter()
    result = verify_region(make(), degree, options=CompileOptions(sparsity=mode))
    total = time.perf_counter() - t
    checked = validate(result).verified
    return result, total, checked


def glider_row(mode):
    glider = perching_glider()
    t = time.perf_counter()
    result = verify_safety(
        glider,
        unsafe_sets(glider),
        degree=4,
        quadratic_in_v=True,
        rho_max=0.042,
        max_iters=1,
        options=CompileOptions(sparsity=mode),
    )
    total = time.perf_counter() - t
    trial = result.history[0]
    return result, total, trial


def csp_rows(degree=2):
    """Per example: the conditions of (33) whose correlative-sparsity graph (variables
    joined when they share a monomial of p or a constraint, Waki et al. 2006) is complete —
    then no variable split exists to exploit."""
    print("\n| example | conditions | with a complete csp graph | variables (largest) |")
    print("|---|---|---|---|")
    for name, make in EXAMPLES.items():
        system = make()
        shape, g_O, options, _, mirror = region_setup(system, None, None, None)
        V, decision = candidate(system, degree, mirror=mirror)
        problem = region_program(system, V, decision, g_O, shape, 0.5, mirror=mirror)
        program = compile_problem(problem, options)
        complete, widest, count = 0, 0, 0
        for rec in program.records:
            if rec.trivial:
                continue
            count += 1
            cond = rec.condition
            groups = [
                {v.get_id() for v in m.GetVariables()}
                for m in cond.p.monomial_to_coefficient_map()
            ]
            groups += [
                {v.get_id() for v in g.indeterminates()}
                for g in (*cond.inequalities, *cond.equalities)
            ]
            ids = set().union(*groups)
            pairs = {(a, b) for grp in groups for a in grp for b in grp if a < b}
            complete += len(pairs) == len(ids) * (len(ids) - 1) // 2
            widest = max(widest, len(ids))
        print(f"| {name} | {count} | {complete} | {widest} |", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--modes", default="dense,block,chordal")
    ap.add_argument("--rows", default="programs")
    args = ap.parse_args()
    modes = ["" if m == "dense" else m for m in args.modes.split(",")]
    rows = args.rows.split(",")
    warnings.simplefilter("ignore", UserWarning)
    if "csp" in rows:
        csp_rows()
    if "programs" in rows:
        print(
            "| program | sparsity | largest | blocks | Σn⁶ | variables | build s | solve s "
            "| status |\n|---|---|---|---|---|---|---|---|---|"
        )
        for label, make, degree, rho in PROGRAMS:
            base = None
            for mode in modes:
                size, build, solve, status = program_row(make, degree, rho, mode)
                base = base or solve
                print(
                    f"| {label} | {mode or 'dense'} | {size} | {build:.2f} | {solve:.2f} "
                    f"({base / solve:.2f}×) | {status} |",
                    flush=True,
                )
    if "bisection" in rows:
        print(
            "\n| bisection to tol 0.01 | sparsity | verified ρ | bracket | largest | "
            "validate | total s |\n|---|---|---|---|---|---|---|"
        )
        for label, make, degree in BISECTIONS:
            base = None
            for mode in modes:
                result, total, checked = bisection_row(make, degree, mode)
                base = base or total
                lo, hi = result.bracket
                print(
                    f"| {label} | {mode or 'dense'} | {result.rho:.4f} | [{lo:.4f}, "
                    f"{hi:.4f}] | {result.stats.get('largest_block')} | {checked} | "
                    f"{total:.0f} ({base / total:.2f}×) |",
                    flush=True,
                )
    if "glider" in rows:
        print(
            "\n| glider, quartic V₀(q) + vᵀP(q)v, (34) at ρ = 0.042 | sparsity | status | "
            "largest | solve s | total s |\n|---|---|---|---|---|---|"
        )
        for mode in modes:
            result, total, trial = glider_row(mode)
            print(
                f"| glider | {mode or 'dense'} | {trial.status}, verified {trial.verified} "
                f"| {result.stats.get('largest_block')} | {trial.solve_seconds:.0f} | "
                f"{total:.0f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
