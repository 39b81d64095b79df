"""Sweep speed on Dask: the same grid of rimless-wheel programs run serially in this process
and as a sweep on a 2-worker LocalCluster (one solver thread each), in the same run, with
the ratio; and the scheduler's overhead per task, from a sweep of trivial bean-bag points.
Prints the figures; asserts nothing about time.

    python benchmarks/sweep_bench.py [--points 4] [--max-iters 3]
"""

import argparse
import tempfile
import time

from contactsos.sweep import run_point, sweep


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=4)
    ap.add_argument("--max-iters", type=int, default=3)
    ap.add_argument("--samples", type=int, default=None, help="n_samples per condition")
    args = ap.parse_args()
    mus = [0.1 + 0.9 * k / max(1, args.points - 1) for k in range(args.points)]
    fixed = {"max_iters": args.max_iters, "solver_options": {"max_threads": 1}}
    if args.samples:
        fixed["n_samples"] = args.samples
    with tempfile.TemporaryDirectory() as serial_dir, tempfile.TemporaryDirectory() as dask_dir:
        t0 = time.perf_counter()
        for k, mu in enumerate(mus):
            run_point("rimless-wheel", {"mu": mu}, "verify", fixed, f"{serial_dir}/{k}.json")
        serial = time.perf_counter() - t0
        t0 = time.perf_counter()
        sweep("rimless-wheel", {"mu": mus}, "verify", out=dask_dir, workers=2, **fixed)
        parallel = time.perf_counter() - t0
    print(
        f"{args.points} rimless-wheel programs (bisection, {args.max_iters} trials): serial "
        f"{serial:.1f} s, Dask 2 workers {parallel:.1f} s (cluster start included): "
        f"speed-up {serial / parallel:.2f}x"
    )
    n = 40
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        done = sweep(
            "bean-bag",
            {"mu": [0.1 + k / n for k in range(n)]},
            "verify-global",
            out=out,
            workers=2,
            n_samples=100,
        )
        wall = time.perf_counter() - t0
    work = sum(r["seconds"] for r in done.rows)
    print(
        f"{n} bean-bag points: wall {wall:.2f} s, work {work:.2f} s on 2 workers: overhead "
        f"≈ {(wall - work / 2) / n * 1000:.0f} ms per task (cluster start included)"
    )


if __name__ == "__main__":
    main()
