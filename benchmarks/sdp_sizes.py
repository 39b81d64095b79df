"""SDP sizes and build vs solve seconds, each lever against the naive formulation in the
same run (bean bag energy, rimless-wheel quadratic region program at a fixed ρ).

    python benchmarks/sdp_sizes.py
"""

import time

from contactsos.analysis.common import candidate
from contactsos.analysis.region import default_shapes, region_program
from contactsos.analysis.shapes import shape_polynomial
from contactsos.conditions import lyapunov_conditions
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.sos import CompileOptions, SOSProblem, compile_problem

VARIANTS = {
    "naive (free ideal multipliers, no elimination, no forced-zero drop)":
        CompileOptions(eliminate=False, quotient=False, drop_forced=False),
    "+ quotient ring s²+c²=1": CompileOptions(eliminate=False, drop_forced=False),
    "+ eliminate φ_i = 0": CompileOptions(drop_forced=False),
    "+ drop monomials forced zero (all levers)": CompileOptions(),
}


def run(label, problem):
    print(f"\n## {label}\n")
    print("| variant | PSD blocks | largest | variables | eq rows | build s | solve s | status |")
    print("|---|---|---|---|---|---|---|---|")
    base = None
    for name, opts in VARIANTS.items():
        t = time.perf_counter()
        prog = compile_problem(problem, opts)
        build = time.perf_counter() - t
        sol = prog.solve("clarabel")
        size = prog.size
        base = base or sol.solve_seconds
        print(f"| {name} | {len(size.psd_blocks)} | {size.largest_block} | "
              f"{size.decision_variables} | {size.equality_rows} | {build:.3f} | "
              f"{sol.solve_seconds:.3f} ({base / max(sol.solve_seconds, 1e-9):.1f}× faster) | "
              f"{sol.status.value} |")


def main():
    bag = bean_bag()
    run("bean bag, energy, program (30)",
        SOSProblem(lyapunov_conditions(bag, bag.poly.energy, positivity="global")))
    w = rimless_wheel()
    inner, outer = default_shapes(w)
    shape, g_O = shape_polynomial(w, inner, "inner"), shape_polynomial(w, outer, "outer")
    for degree in (2,):
        V, dec = candidate(w, degree)
        run(f"rimless wheel, degree-{degree} V, program (33) at ρ = 0.5",
            region_program(w, V, dec, g_O, shape, 0.5))


if __name__ == "__main__":
    main()
