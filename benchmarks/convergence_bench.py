"""What proving convergence costs (issue 23, item 4): program (33) bisected on ρ with and
without a decay rate α (−V̇ ≥ αV, docs/theory.md), same shapes rule, same run. Prints a
Markdown table: ρ, its ratio to the run's ρ without decay, trials, seconds. Asserts nothing.

    python benchmarks/convergence_bench.py [--rows bean-bag,wheel-slip]
"""

import argparse
import time
import warnings

import contactsos as cs
from contactsos.examples import bean_bag, rimless_wheel

ROWS = {  # name: (model, degree, bisection steps, eps, decay rates; None first: baseline)
    "bean-bag": (bean_bag, 4, 14, 1e-3, (None, 0.1, 1.0, 3.0, 10.0)),  # unit ball: ρ ≈ 2⁻⁹
    # eps 0.01: the wheel's decaying V has ‖V‖_max ≈ 4e3 in own units (the margin rule)
    "wheel-slip": (lambda: rimless_wheel(mu=0.3), 4, 7, 0.01, (None, 0.01, 0.1)),
}


def bisect(system, degree, decay, max_iters, eps):
    t = time.perf_counter()
    r = cs.verify_region(system, degree, decay=decay, max_iters=max_iters, eps=eps)
    return r, time.perf_counter() - t


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", default=",".join(ROWS))
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)  # shape notes: the table says which
    print("| system | degree | α (1/s) | verified ρ | ρ / ρ(no decay) | trials | seconds |")
    print("|---|---|---|---|---|---|---|")
    for name in args.rows.split(","):
        model, degree, steps, eps, rates = ROWS[name]
        base = None
        for decay in rates:
            r, seconds = bisect(model(), degree, decay, steps, eps)
            rho = r.rho if r.verified else 0.0
            base = rho if decay is None else base
            ratio = f"{rho / base:.3f}" if base else "—"
            print(
                f"| {name} | {degree} | {decay or '—'} | {rho:.4g} | {ratio} | "
                f"{len(r.history)} | {seconds:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
