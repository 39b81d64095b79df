"""Dask beside the serial path, in the same run on the rimless wheel: the bisection of
program (33) one ρ at a time against the k-ary search on a 2-worker LocalCluster (two ρ
per round), and validate_by_simulation's trajectories in this process, on two forked
processes and on the two Dask workers — the per-worker rate and what 10⁶ trajectories of
3 s would take. Prints the figures; asserts nothing about time.

    python benchmarks/dask_bench.py [--n 2000] [--degree 2]
"""

import argparse
import time

import contactsos as cs
from contactsos.engine import engine
from contactsos.examples import rimless_wheel
from contactsos.simcheck import validate_by_simulation


def bisections(wheel, degree, client):
    t0 = time.perf_counter()
    serial = cs.verify_region(wheel, degree)
    t1 = time.perf_counter()
    kary = cs.verify_region(wheel, degree, client=client)
    t2 = time.perf_counter()
    print("| bisection | trials | bracket | seconds |\n|---|---|---|---|")
    for label, r, sec in (("serial", serial, t1 - t0), ("k-ary, 2 workers", kary, t2 - t1)):
        lo, hi = r.bracket
        print(f"| {label} | {len(r.history)} | [{lo:.5g}, {hi:.5g}] | {sec:.1f} |")
    print(
        f"speed-up {(t1 - t0) / (t2 - t1):.2f}x (degree {degree}; the k-ary run re-solves "
        "its best ρ here once)\n"
    )
    return serial


def simulations(wheel, result, n, client):
    print("| where | trajectories of 3 s | seconds | per worker, trajectories/s |")
    print("|---|---|---|---|")
    runs = (
        ("this process", dict(workers=1), 1),
        ("2 forked processes", dict(workers=2), 2),
        ("2 Dask workers", dict(client=client), 2),
    )
    rates = {}
    for label, where, workers in runs:
        t = time.perf_counter()
        report = validate_by_simulation(wheel, result, n=n, T=3.0, **where)
        sec = time.perf_counter() - t
        assert report.passed, report.summary()
        rates[label] = n / sec / workers
        print(f"| {label} | {n} | {sec:.1f} | {rates[label]:.1f} |")
    rate = rates["2 Dask workers"]
    print(
        f"\n10⁶ trajectories at {rate:.1f}/s per worker: {1e6 / rate / 3600:.1f} worker-hours "
        f"({1e6 / rate / 3600 / 32:.2f} h on 32 workers)"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--degree", type=int, default=2)
    args = ap.parse_args()
    wheel = rimless_wheel()
    t = time.perf_counter()
    with engine(workers=2) as client:
        print(f"LocalCluster of 2 workers started in {time.perf_counter() - t:.1f} s\n")
        result = bisections(wheel, args.degree, client)
        simulations(wheel, result, args.n, client)


if __name__ == "__main__":
    main()
