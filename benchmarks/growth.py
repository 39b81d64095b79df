"""The growth law (issue 22), dense programs: for every example, its state dimension and
contacts against the size of program (33) at a fixed ρ (half the containment limit of the
default shapes) — the largest Gram block predicted from the bases alone
(`analysis.common.predicted_block`, what the size guard reads) beside the compiled one, the
blocks' total Σn², the decision variables, and the build seconds; one solve where the
largest block is at most --solve-below wide. Prints a Markdown table; asserts nothing
about time.

    python benchmarks/growth.py [--degree 2] [--solve-below 60]
"""

import argparse
import time
import warnings

from contactsos.analysis.common import candidate, predicted_block
from contactsos.analysis.regional import region_program, region_setup
from contactsos.analysis.shapes import containment_limit
from contactsos.examples import EXAMPLES
from contactsos.sos import compile_problem


def row(name, degree, solve_below):
    system = EXAMPLES[name]()
    shape, g_O, options, _, mirror = region_setup(system, None, None, None)
    rho = 0.5 * containment_limit(system, shape, g_O)
    V, decision = candidate(system, degree, mirror=mirror)
    t = time.perf_counter()
    program = compile_problem(
        region_program(system, V, decision, g_O, shape, rho, mirror=mirror), options
    )
    build = time.perf_counter() - t
    size = program.size
    solve = "—"
    if size.largest_block <= solve_below:
        solution = program.solve("clarabel")
        solve = f"{solution.solve_seconds:.2f} ({solution.status.value})"
    return (
        f"| {name} | {system.n} | {len(system.poly.x)} | {len(system.contacts)} | "
        f"{predicted_block(system, degree)} | {size.largest_block} | "
        f"{sum(b * b for b in size.psd_blocks)} | {size.decision_variables} | {build:.2f} | "
        f"{solve} |"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--degree", type=int, default=2)
    ap.add_argument("--solve-below", type=int, default=60)
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)  # derived-shape notes: sizes are the point
    print(f"program (33), V of degree {args.degree}, dense (no term or correlative sparsity)\n")
    print(
        "| example | q | x | contacts | predicted block | largest block | Σ n² | variables "
        "| build s | solve s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in EXAMPLES:
        try:
            print(row(name, args.degree, args.solve_below), flush=True)
        except Exception as exc:  # a row that cannot be built says why, the others go on
            print(f"| {name} | {type(exc).__name__}: {str(exc)[:80]} |", flush=True)


if __name__ == "__main__":
    main()
