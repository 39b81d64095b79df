"""Simulator speed on the rimless wheel: steps per second of one trajectory and of batches,
and the wall time of validating the regional certificate with 1,000 trajectories × 3 s on
two worker processes (with the early stop at rest, and over the full horizon). Prints the
figures; asserts nothing about time.

    python benchmarks/simulate_bench.py [--n 1000] [--workers 2]
"""

import argparse
import math
import time

import numpy as np

import contactsos as cs
from contactsos.examples import rimless_wheel
from contactsos.simcheck import validate_by_simulation
from contactsos.simulation import simulate, simulate_many

ALPHA = math.pi / 8


def rocking_states(count, seed=0):
    """Random single-support tilts |θ| ≤ 0.2 with velocities ~ N(0, 0.3²)."""
    rng = np.random.default_rng(seed)
    theta = rng.uniform(-0.2, 0.2, count)
    Q = np.column_stack([np.zeros(count), np.cos(np.abs(theta) - ALPHA), theta])
    return Q, rng.normal(scale=0.3, size=(count, 3))


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    wheel = rimless_wheel()
    simulate(wheel, *rocking_states(1), 0.01)  # compile once

    print("| run | trajectories | steps each | seconds | trajectory-steps/s |")
    print("|---|---|---|---|---|")
    q0, v0 = rocking_states(1, seed=1)
    t = time.perf_counter()
    traj = simulate(wheel, q0[0], v0[0], 3.0)
    sec = time.perf_counter() - t
    print(
        f"| one trajectory (`simulate`) | 1 | {len(traj.t) - 1} | {sec:.2f} | "
        f"{(len(traj.t) - 1) / sec:,.0f} |"
    )
    for batch in (10, 125, 250):
        Q, V = rocking_states(batch, seed=2)
        t = time.perf_counter()
        simulate_many(wheel, Q, V, 3.0)
        sec = time.perf_counter() - t
        print(
            f"| batch (`simulate_many`) | {batch} | 3000 | {sec:.2f} | {batch * 3000 / sec:,.0f} |"
        )

    t = time.perf_counter()
    result = cs.verify_region(wheel, degree=2)
    print(f"\nregional certificate: {result.reason} ({time.perf_counter() - t:.1f} s)")
    for rest_tol, label in (
        (1e-9, "stop at rest (|v| ≤ 1e-9 over a step)"),
        (None, "full 3 s horizon"),
    ):
        report = validate_by_simulation(
            wheel, result, n=args.n, T=3.0, workers=args.workers, rest_tol=rest_tol
        )
        print(f"\nvalidate_by_simulation, {args.n} × 3 s, {args.workers} workers, {label}:")
        print(report.summary())


if __name__ == "__main__":
    main()
