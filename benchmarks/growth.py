"""The growth law (issue 22): for every example, its state dimension and contacts against
the size of program (33) at a fixed ρ (half the containment limit of the default shapes),
dense and with term sparsity in the same run — the largest Gram block predicted from the
bases alone (`analysis.common.predicted_block`, the size guard's first estimate) beside the
compiled ones, Σn⁶ (the blocks' factorisation cost), the build seconds, and one solve
where the largest block is at most --solve-below wide. Prints a Markdown table; asserts
nothing about time.

    python benchmarks/growth.py [--degree 2] [--solve-below 60] [--sparsity chordal]
                                [--examples bean-bag,rimless-wheel,...]
"""

import argparse
import time
import warnings

from contactsos.analysis.common import candidate, predicted_block
from contactsos.analysis.regional import region_program, region_setup
from contactsos.analysis.shapes import containment_limit
from contactsos.examples import EXAMPLES
from contactsos.sos import CompileOptions, compile_problem


def build(system, degree, sparsity="", rho=None):
    """(compiled program (33), build seconds) at ρ (default: half the containment limit of
    the default shapes), with the analyses' own setup (frame, mirror, scaling)."""
    shape, g_O, options, _, mirror = region_setup(
        system, None, None, CompileOptions(sparsity=sparsity)
    )
    rho = 0.5 * containment_limit(system, shape, g_O) if rho is None else rho
    V, decision = candidate(system, degree, mirror=mirror)
    problem = region_program(system, V, decision, g_O, shape, rho, mirror=mirror)
    t = time.perf_counter()
    program = compile_problem(problem, options)
    return program, time.perf_counter() - t


def compiled(system, degree, sparsity, solve_below):
    """(largest block, Σn⁶, build s, solve s or "—") of program (33) at half the limit."""
    program, build_s = build(system, degree, sparsity)
    size = program.size
    solve = "—"
    if size.largest_block <= solve_below:
        solution = program.solve("clarabel")
        solve = f"{solution.solve_seconds:.2f} ({solution.status.value})"
    return size.largest_block, sum(b**6 for b in size.psd_blocks), build_s, solve


def row(name, degree, sparsity, solve_below):
    system = EXAMPLES[name]()
    dense = compiled(system, degree, "", solve_below)
    sparse = compiled(system, degree, sparsity, solve_below)
    pair = lambda i, f: " / ".join(f.format(r[i]) for r in (dense, sparse))
    return (
        f"| {name} | {system.n} | {len(system.poly.x)} | {len(system.contacts)} | "
        f"{predicted_block(system, degree)} | {pair(0, '{}')} | {pair(1, '{:.1e}')} | "
        f"{pair(2, '{:.2f}')} | {pair(3, '{}')} |"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--degree", type=int, default=2)
    ap.add_argument("--solve-below", type=int, default=60)
    ap.add_argument("--sparsity", default="chordal", choices=("block", "chordal"))
    ap.add_argument(
        "--examples",
        default=",".join(EXAMPLES),
        help="comma-separated example names (default: all)",
    )
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)  # derived-shape notes: sizes are the point
    print(f"program (33), V of degree {args.degree}; each pair: dense / {args.sparsity}\n")
    print(
        "| example | q | x | contacts | predicted block | largest block | Σ n⁶ "
        "| build s | solve s |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.examples.split(","):
        try:
            print(row(name, args.degree, args.sparsity, args.solve_below), flush=True)
        except Exception as exc:  # a row that cannot be built says why, the others go on
            print(f"| {name} | {type(exc).__name__}: {str(exc)[:80]} |", flush=True)


if __name__ == "__main__":
    main()
