"""The projection every check starts with (issue 22): `sos.check.least_norm_correction`
(pivoted Cholesky of AAᵀ per component, on unit rows) against LSQR at tolerance 10⁻¹⁵ (the
code it replaced), on the same solved programs in the same run: seconds, the residual
max |A d − r| each leaves, how far apart the two corrections are, and the rank found.
Asserts nothing about time.

    python benchmarks/projection_bench.py [--rows wheel,stool,wheel6]
        wheel: rimless wheel, quartic V, (33) at ρ = 0.5, chordal; stool: quadratic V at
        ρ = 2, chordal; wheel6: sextic V at ρ = 0.5, chordal (a 400 s solve)
"""

import argparse
import time
import warnings

import numpy as np
from growth import build
from scipy.sparse.linalg import lsqr

from contactsos.examples import rimless_wheel, stool
from contactsos.sos.check import _equality_system, least_norm_correction

ROWS = {
    "wheel": ("rimless wheel, quartic V, ρ = 0.5", rimless_wheel, 4, 0.5),
    "stool": ("stool, quadratic V, ρ = 2", stool, 2, 2.0),
    "wheel6": ("rimless wheel, sextic V, ρ = 0.5", rimless_wheel, 6, 0.5),
}


def lsqr_correction(A, r):
    """The baseline: LSQR as `least_norm_correction` ran it before 2026-12-18."""
    return lsqr(A, r, atol=1e-15, btol=1e-15, iter_lim=20 * A.shape[1])[0]


def timed(f, A, r):
    t = time.perf_counter()
    d = f(A, r)
    return d, time.perf_counter() - t


def row(label, make, degree, rho):
    program, _ = build(make(), degree, "chordal", rho)
    solution = program.solve("clarabel")
    A, b = _equality_system(program.prog)
    r = b - A @ solution.x
    base, t_base = timed(lsqr_correction, A, r)
    new, t_new = timed(least_norm_correction, A, r)
    res = lambda d: np.max(np.abs(A @ d - r))
    print(
        f"| {label} | {A.shape[0]} × {A.shape[1]} | {np.max(np.abs(r)):.1e} | "
        f"{t_base:.2f} | {res(base):.1e} | {t_new:.3f} ({t_base / t_new:.0f}×) | "
        f"{res(new):.1e} | {np.max(np.abs(new - base)):.1e} |",
        flush=True,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rows", default="wheel,stool")
    args = ap.parse_args()
    warnings.simplefilter("ignore", UserWarning)
    print(
        "| program | A | max r | LSQR s | LSQR residual | factorised s | residual | "
        "max difference |\n|---|---|---|---|---|---|---|---|"
    )
    for key in args.rows.split(","):
        row(*ROWS[key])


if __name__ == "__main__":
    main()
