"""Program (33): its conditions, its claim, its setup, and the bisection on the inner scale ρ.

Fix G_O = {g_O ≤ 1} and the inner shape s(x) up to scale; for a trial ρ find V with
  V − ε‖x‖² ≥ 0, (9) and (19)–(25) on A ∩ G_O;  V ≥ 1 on A ∩ {g_O = 1};  V ≤ 1 on A ∩ {s ≤ ρ}.
All are linear in V (§IV-B, "an alternate approach to bilinear alternations"), so each ρ is
one convex program. The certified set is the connected component C of Ω₁ ∩ A containing the
rest (Theorem 2); {s ≤ ρ} ∩ A ⊆ C is its inner approximation G_I. A ρ whose program is not
SOLVED, or whose certificate fails the independent check, counts as *not verified at ρ* —
Clarabel's NumericalError near the boundary is never a success. The same bisection serves
program (34) (`safety.py`)."""

from __future__ import annotations

import functools
from dataclasses import replace

from ..conditions import Claim, boundary_condition, lyapunov_conditions
from ..jsonpoly import polynomial_from_json, polynomial_to_json
from ..model import ContactSystem
from ..sos import CompileOptions, SOSProblem
from ..defaults import N_SAMPLES, REGION_MAX_ITERS
from .bisection import bisect_rho, kary_bisect, portable_model, rebuilt, worker_options
from .common import candidate, claim_problem, problem_mirror
from .history import BisectionTrial
from .result import Result
from .shapes import (containment_limit, default_shapes, frame_scale, sampling_widths,
                     shape_polynomial)

DECAY_SHRINK = 2.0      # a decay claim's default G_O: {g_O ≤ 1/2} (`region_setup`)

__all__ = ["outer_conditions", "region_claim", "region_program", "shapes_note",
           "decay_shrink", "scaled_options", "scaled_widths", "region_setup", "bisect_region",
           "region_trial"]


def outer_conditions(system, V, g_O, eps=1e-3, friction="edges", controller=None):
    """The conditions of (33) that live on G_O: V − ε‖x‖² ≥ 0, (9) — or (35) with a
    controller u(x) — and (19)–(25) on A ∩ G_O, and V ≥ 1 on A ∩ {g_O = 1}."""
    conds = lyapunov_conditions(system, V, region=g_O, controller=controller, eps=eps,
                                positivity="local", friction=friction)
    conds.append(boundary_condition(system, V, g_O))
    return conds


def region_claim(V, g_O, g_I, eps=1e-3, friction="edges", inner="sublevel",
                 decay=None) -> Claim:
    """Program (33)'s claim: C invariant within G_O, G_I ∩ A ⊆ Ω₁ (`Claim`); with a
    `decay` rate α, V ≤ e^{−αt} V(0) on C besides."""
    return Claim("region", V, g_O=g_O, g_I=g_I, inner=inner, eps=eps, friction=friction,
                 decay=decay)


def region_program(system, V, decision, g_O, shape, rho, eps=1e-3, friction="edges",
                   mirror=None, decay=None) -> SOSProblem:
    """Program (33) at a fixed inner scale: the SOSProblem for trial ρ."""
    claim = region_claim(V, g_O, (1.0 / rho) * shape, eps, friction, decay=decay)
    return claim_problem(system, claim, decision, mirror=mirror)


def shapes_note(system: ContactSystem, inner, outer) -> str:
    """Which shapes an analysis uses (results' stats["shapes"], the CLI's line)."""
    if inner is not None and outer is not None:
        return "shapes given by the caller"
    note = default_shapes(system, _missing(inner, outer)).note
    return note if inner is None and outer is None else f"{note} (one given by the caller)"


def _missing(inner, outer) -> tuple:
    return tuple(key for key, given in (("inner", inner), ("outer", outer)) if given is None)


def scaled_options(system, options, shape) -> CompileOptions:
    """Options in the frame of `shape` (`shapes.frame_scale`: G_O within a factor √2 of the
    unit ball in every axis), unless the options fix a scale of their own."""
    options = options or CompileOptions()
    if options.scale:
        return options
    return replace(options, scale=frame_scale(system, shape))


def scaled_widths(options, widths) -> dict:
    """Sampling half-widths in the frame of `options.scale`."""
    scaled = dict(options.scale)
    return {vid: (w / scaled[vid] if vid in scaled else w) for vid, w in widths.items()}


def decay_shrink(system: ContactSystem, decay, outer) -> float:
    """DECAY_SHRINK for a decay claim on a default G_O of the energy landscape (declared or
    derived: it reaches the pass), else 1 (`region_setup`)."""
    if decay is None or outer is not None:
        return 1.0
    source = default_shapes(system, ("outer",)).source
    return 1.0 if source.endswith("unit ball") else DECAY_SHRINK


def region_setup(system: ContactSystem, inner, outer, options: CompileOptions | None,
                 decay: float | None = None):
    """Shapes as Polynomials in x, the scaled compile options (G_O ≈ unit ball), the
    sampling half-widths in the scaled frame, and the mirror (None when not applicable).
    With a decay rate and no outer shape given, a default G_O of the energy landscape
    (declared or derived, not the unit ball) shrinks to {g_O ≤ 1/DECAY_SHRINK}: −V̇ ≥ αV
    cannot hold at a resting state other than the rest (V > 0 there, V̇ = 0), and such a
    G_O reaches the pass, an equilibrium."""
    shrink = decay_shrink(system, decay, outer)
    if inner is None or outer is None:
        found = default_shapes(system, _missing(inner, outer))
        inner = found.inner if inner is None else inner
        outer = found.outer if outer is None else outer
    shape = shape_polynomial(system, inner, "inner")
    g_O = shrink * shape_polynomial(system, outer, "outer")
    widths = sampling_widths(system, g_O)
    options = scaled_options(system, options, g_O)
    mirror = problem_mirror(system, options, shape, g_O)
    return shape, g_O, options, scaled_widths(options, widths), mirror


def bisect_region(system: ContactSystem, degree: int, *, inner=None, outer=None,
                  solver: str = "clarabel", max_iters: int = REGION_MAX_ITERS, tol: float = 0.01,
                  rho_max: float | None = None, eps: float = 1e-3, friction: str = "edges",
                  options: CompileOptions | None = None, solver_options: dict | None = None,
                  n_samples: int = N_SAMPLES, progress=None, client=None,
                  decay: float | None = None) -> Result:
    """Program (33) with fixed shapes, ρ bisected on (0, ρ_max] for the largest verified
    {inner ≤ ρ} ∩ A (ρ_max: the largest ρ with {inner ≤ ρ} ⊆ G_O unless given); with a
    Dask `client`, k trials per round on its k workers (`bisection.kary_bisect`); with a
    `decay` rate α, −V̇ ≥ α V is asked of the continuous dynamics (`Claim`)."""
    note = shapes_note(system, inner, outer)
    given = options
    shape, g_O, options, widths, mirror = region_setup(system, inner, outer, options, decay)
    if decay_shrink(system, decay, outer) != 1.0:
        note += f"; G_O shrunk to {{g_O ≤ 1/{DECAY_SHRINK:g}}} for the decay claim"
    hi = rho_max if rho_max is not None else containment_limit(system, shape, g_O)
    V, decision = candidate(system, degree, mirror=mirror)

    def problem_at(rho):
        return region_program(system, V, decision, g_O, shape, rho, eps, friction, mirror,
                              decay)
    search = (problem_at, hi, solver, options, solver_options, n_samples, widths, max_iters,
              tol, progress)
    if client is None:
        found = bisect_rho(*search)
    else:
        trial = functools.partial(
            region_trial, portable_model(system, given), degree, polynomial_to_json(shape),
            polynomial_to_json(g_O), dict(solver=solver, eps=eps, friction=friction,
                                          decay=decay,
                                          options=given,
                                          solver_options=worker_options(solver, solver_options),
                                          n_samples=n_samples))
        found = kary_bisect(client, trial, *search)
    return found.result("region", system, shape, g_O, eps=eps, friction=friction,
                        shapes=note)


def region_trial(model: dict, degree: int, inner, outer, settings: dict,
                 rho: float) -> BisectionTrial:
    """One trial of a parallel bisection, on a worker: (33) at ρ on the rebuilt model,
    shapes as JSON polynomials over its state."""
    system = rebuilt(model)
    x = system.poly.x
    found = bisect_region(system, degree, inner=polynomial_from_json(inner, x, "inner"),
                          outer=polynomial_from_json(outer, x, "outer"), rho_max=rho,
                          max_iters=1, **settings)
    return found.history[-1]
