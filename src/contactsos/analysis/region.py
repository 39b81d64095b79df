"""Regional verification, program (33): the façade over its two methods — bisection on the
inner scale ρ with fixed shapes (`regional.bisect_region`) and the bilinear alternation
that searches G_I and G_O too (`alternation.alternate_region`)."""

from __future__ import annotations

from ..engine import optional
from ..errors import ModelError
from ..model import ContactSystem
from ..sos import CompileOptions
from .alternation import alternate_region
from ..defaults import N_SAMPLES, REGION_MAX_ITERS
from .common import check_arguments, guard_size
from .regional import bisect_region
from .result import Result

__all__ = ["verify_region"]


def verify_region(system: ContactSystem, degree: int = 2, method: str = "bisection", *,
                  inner=None, outer=None, solver: str = "clarabel",
                  max_iters: int = REGION_MAX_ITERS, tol: float = 0.01,
                  rho_max: float | None = None, eps: float = 1e-3,
                  friction: str = "edges", initial: Result | None = None,
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, progress=None, client=None,
                  decay: float | None = None) -> Result:
    """Largest verified inner set for a V of `degree` (program (33)).

    inner, outer: shapes (expressions in q, v with sin/cos allowed; Polynomials or matrices
    over the analysis state); default: the example's documented shapes.
    method: "bisection": fixed shapes, ρ bisected for the largest {inner ≤ ρ} ∩ A; the
    result's bracket [ρ_ok, ρ_fail]: ρ_ok verified, ρ_fail did not (solver status or
    independent check). "alternation": G_I, G_O searched too (Appendix C, see
    `alternation.alternate_region`), starting from {inner ≤ ρ₀} small and G_O = outer,
    or from `initial`, a verified region result (a quadratic V's, to improve on it).
    What is certified is the connected component of Ω₁ ∩ A containing the rest
    (Theorem 2); `Result.inner_contains` tests its inner approximation G_I ∩ G_O ∩ A.
    client: a dask.distributed Client (or scheduler address): the bisection tries k values
    of ρ per round on its k workers (`bisection.kary_bisect`).
    decay: a rate α > 0 asks −V̇ ≥ α V of the continuous dynamics besides (bisection only):
    every solution from C then converges to the rest, V(x(t)) ≤ e^{−αt} V(x(0))
    (docs/theory.md, "Exponential convergence")."""
    check_arguments(degree=degree, eps=eps, n_samples=n_samples, max_iters=max_iters, tol=tol,
                    decay=decay)
    guard_size(system, degree, options, progress=progress)
    common = dict(inner=inner, outer=outer, solver=solver, max_iters=max_iters, tol=tol,
                  eps=eps, friction=friction, options=options, solver_options=solver_options,
                  n_samples=n_samples, progress=progress)
    if method == "alternation":
        if decay is not None:
            raise ModelError("decay= is asked by the bisection (fixed shapes); use "
                             "method='bisection' or leave decay unset")
        if client is not None:
            raise ModelError("client= runs the bisection's trials in parallel; an "
                             "alternation's steps depend on each other: use "
                             "method='bisection' or leave client unset")
        return alternate_region(system, degree, initial=initial, **common)
    if method != "bisection":
        raise ModelError(f"method must be 'bisection' or 'alternation', got {method!r}")
    if initial is not None:
        raise ModelError("initial= starts an alternation; use method='alternation'")
    with optional(client) as dask_client:
        return bisect_region(system, degree, rho_max=rho_max, client=dask_client,
                             decay=decay, **common)
