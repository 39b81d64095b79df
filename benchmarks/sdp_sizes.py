"""SDP sizes and build vs solve seconds, each lever against the naive formulation in the
same run (bean bag energy; rimless-wheel region program (33) at a fixed ρ, quadratic and
quartic V). Levers are cumulative; a solve is stopped after TIME_LIMIT seconds.

    python benchmarks/sdp_sizes.py [--quartic]
"""

import sys
import time

from contactsos.analysis.common import candidate
from contactsos.analysis.regional import region_program, region_setup
from contactsos.conditions import lyapunov_conditions
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.sos import CompileOptions, SOSProblem, compile_problem
from contactsos.sos.symmetry import Mirror

TIME_LIMIT = 600.0
VARIANTS = {  # compile options, solver; the last lever is the factorisation, not the program
    "naive (free ideal multipliers, no elimination, no forced-zero drop, no pruning, no "
    "symmetry)": (
        CompileOptions(
            eliminate=False, quotient=False, drop_forced=False, symmetry=False, newton=False
        ),
        "clarabel-drake",
    ),
    "+ quotient ring s²+c²=1": (
        CompileOptions(eliminate=False, drop_forced=False, symmetry=False, newton=False),
        "clarabel-drake",
    ),
    "+ eliminate φ_i = 0": (
        CompileOptions(drop_forced=False, symmetry=False, newton=False),
        "clarabel-drake",
    ),
    "+ drop monomials forced zero": (
        CompileOptions(symmetry=False, newton=False),
        "clarabel-drake",
    ),
    "+ Newton pruning along gradings": (CompileOptions(symmetry=False), "clarabel-drake"),
    "+ mirror symmetry (Drake's Clarabel: QDLDL)": (CompileOptions(), "clarabel-drake"),
    "+ supernodal factorisation (clarabel package, faer; all levers)": (
        CompileOptions(),
        "clarabel",
    ),
}


def run(label, make_problem, skip_naive=False):
    """make_problem(options) → (SOSProblem, options) (the mirror decides the candidate V;
    the options may gain the state scaling)."""
    print(f"\n## {label}\n")
    print("| variant | PSD blocks | largest | variables | eq rows | build s | solve s | status |")
    print("|---|---|---|---|---|---|---|---|")
    base = None
    for name, (opts, solver) in VARIANTS.items():
        problem, opts = make_problem(opts)
        t = time.perf_counter()
        prog = compile_problem(problem, opts)
        build = time.perf_counter() - t
        size = prog.size
        if skip_naive and not opts.symmetry:
            print(
                f"| {name} | {len(size.psd_blocks)} | {size.largest_block} | "
                f"{size.decision_variables} | {size.equality_rows} | {build:.3f} | "
                f"not run (> {TIME_LIMIT:.0f} s) | — |",
                flush=True,
            )
            base = base or -TIME_LIMIT  # a lower bound: ratios print as "≥"
            continue
        sol = prog.solve(solver, {"time_limit": TIME_LIMIT})
        base = base or sol.solve_seconds
        ratio = abs(base) / max(sol.solve_seconds, 1e-9)
        print(
            f"| {name} | {len(size.psd_blocks)} | {size.largest_block} | "
            f"{size.decision_variables} | {size.equality_rows} | {build:.3f} | "
            f"{sol.solve_seconds:.3f} ({'≥ ' if base < 0 else ''}{ratio:.1f}×) | "
            f"{sol.status.value} |",
            flush=True,
        )


def main():
    bag = bean_bag()
    run(
        "bean bag, energy, program (30)",
        lambda o: (
            SOSProblem(
                lyapunov_conditions(bag, bag.poly.energy, positivity="global"),
                mirror=Mirror.from_signs(bag.poly.mirror) if o.symmetry else None,
            ),
            o,
        ),
    )
    w = rimless_wheel()
    for degree in (2, 4) if "--quartic" in sys.argv else (2,):

        def make(opts, degree=degree):
            shape, g_O, opts, _, mirror = region_setup(w, None, None, opts)
            V, dec = candidate(w, degree, mirror=mirror)
            return region_program(w, V, dec, g_O, shape, 0.5, mirror=mirror), opts

        run(
            f"rimless wheel, degree-{degree} V, program (33) at ρ = 0.5",
            make,
            skip_naive=degree > 2,
        )


if __name__ == "__main__":
    main()
