"""Bisection on a scale ρ of program (33) or (34), serial or parallel.

`bisect_rho` tries one ρ at a time: a ρ counts as verified only when SOLVED and
independently checked (Clarabel's NumericalError near the boundary is never a success).

`kary_bisect` (issue 21) runs k trials per round on k Dask workers — a k-ary search, each
trial an independent program at one ρ, run by `trial(ρ) -> BisectionTrial` on a worker
on the model rebuilt from its polynomial form (`embedded`: the form the conditions are
built from, so the program is the caller's own). The bracket moves as in `bisect_rho`: the
largest verified ρ is its lower end, the least failing ρ above it the upper; the first
round tries ρ_max itself with k − 1 values below it. A worker's word is not the verdict:
the largest verified ρ is solved and checked once more in the caller's process, which
gives the Result its certificate."""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

from ..embedded import model_digest, model_from_json, model_to_json
from ..engine import completed, tune_worker, workers_of
from ..errors import ModelError
from ..sos import Status
from .common import numeric_claim, solve_certified
from .history import BisectionTrial
from .result import Result

__all__ = ["Bisection", "bisect_rho", "kary_bisect", "rebuilt", "portable_model",
           "worker_options"]


@dataclass(frozen=True)
class Bisection:
    """What `bisect_rho` found: the bracket [lo, hi], the best verified solve, history."""
    lo: float
    hi: float
    best: tuple | None          # (solution, verdict, stats) at lo
    history: tuple
    status: Status
    seconds: float

    def result(self, kind, system, shape, g_O, **extra) -> Result:
        lo, hi = self.lo, self.hi
        if self.best is None:
            last = self.history[-1].reason if self.history else ""
            reason = "not verified: no trial ρ was verified" + (f" (last: {last})" if last
                                                                 else "")
            status = self.status if self.history else Status.INTERRUPTED
            return Result(kind, system, False, status, reason, None,
                          {"total_seconds": self.seconds, **extra}, None, None, None,
                          (lo, hi), None, g_O, self.history)
        solution, verdict, stats = self.best
        stats = dict(stats, total_seconds=self.seconds, iterations=len(self.history), **extra)
        status = solution.status if self.status is Status.UNKNOWN else self.status
        claim = numeric_claim(solution)
        assert claim is not None  # a verified solve has values and a claim
        return Result(kind, system, True, status,
                      f"verified for rho = {lo:.5g} (bracket [{lo:.5g}, {hi:.5g}])",
                      claim.V, stats, verdict, solution, lo, (lo, hi), claim.g_I, g_O,
                      self.history, claim=claim, shape=shape)


def bisect_rho(problem_at, hi, solver, options, solver_options, n_samples, widths,
               max_iters, tol, progress) -> Bisection:
    """Bisect on ρ ∈ (0, hi]: problem_at(ρ) → SOSProblem. A ρ counts as verified only when
    SOLVED and independently checked; Ctrl-C returns the bracket reached so far."""
    say = progress or (lambda *_: None)
    lo, best, history = 0.0, None, []
    total = time.perf_counter()
    rho, status = hi, Status.UNKNOWN
    try:
        for it in range(max_iters):
            solution, verdict, stats = solve_certified(problem_at(rho), solver, options,
                                                       solver_options, n_samples, widths)
            ok = verdict.verified
            history.append(BisectionTrial(it, rho, solution.status.value, ok,
                                          stats["solve_seconds_total"],
                                          "" if ok else verdict.reason))
            say(f"bisection {it + 1}/{max_iters}: rho = {rho:.5g} "
                f"{'verified' if ok else 'not verified'} ({solution.status.value}, "
                f"{stats['solve_seconds_total']:.2f} s)")
            if ok:
                lo, best = rho, (solution, verdict, stats)
            else:
                hi = rho
            if hi - lo <= tol * hi:
                break   # also when the upper limit itself verified
            rho = 0.5 * (lo + hi)
    except KeyboardInterrupt:
        status = Status.INTERRUPTED
        say("interrupted: returning the largest rho verified so far")
    return Bisection(lo, hi, best, tuple(history), status, time.perf_counter() - total)


# ------------------------------------------------------------------ on Dask workers
_SYSTEMS: dict = {}          # model digest → the system rebuilt in this (worker) process


def rebuilt(model: dict):
    """The system a recorded model describes, built once per (worker) process."""
    tune_worker()
    key = model_digest(model)
    if key not in _SYSTEMS:
        _SYSTEMS[key] = model_from_json(model)
    return _SYSTEMS[key]


def portable_model(system, options) -> dict:
    """The system's model as JSON for the workers, once the options can go with it:
    settings keyed by this process's variable ids (scale, graded, face) cannot."""
    if options is not None and (options.scale or options.graded or options.face):
        raise ModelError("client=: compile options with scale, graded or face name this "
                         "process's variables and cannot go to a worker; leave them unset")
    return model_to_json(system)


def worker_options(solver: str, solver_options: dict | None) -> dict | None:
    """The solver options on a single-threaded worker: Clarabel on one thread unless the
    caller chose."""
    if solver == "clarabel" and solver_options is None:
        return {"max_threads": 1}
    return solver_options


def _between(lo, hi, count) -> list:
    return [lo + (hi - lo) * j / (count + 1) for j in range(1, count + 1)]


def _kary_search(client, trial, hi, max_iters, tol, say):
    """Rounds of k = (the client's workers) trials on (0, hi] until hi − lo ≤ tol·hi or
    max_iters rounds: (lo, hi, trials, status); lo = 0 when no trial verified; Ctrl-C
    ends it with the bracket reached (status INTERRUPTED)."""
    k = workers_of(client)
    lo, trials, status = 0.0, [], Status.UNKNOWN
    start = time.perf_counter()
    try:
        for it in range(max_iters):
            rhos = [*_between(0.0, hi, k - 1), hi] if it == 0 else _between(lo, hi, k)
            got = sorted(completed([client.submit(trial, rho, pure=False) for rho in rhos]),
                         key=lambda t: t.rho)
            trials += [dataclasses.replace(t, step=len(trials) + j) for j, t in enumerate(got)]
            lo = max([lo] + [t.rho for t in got if t.verified])
            hi = min([hi] + [t.rho for t in got if not t.verified and t.rho > lo])
            say(f"parallel bisection {it + 1}/{max_iters}: {len(got)} trials on {k} workers, "
                f"bracket [{lo:.5g}, {hi:.5g}] ({time.perf_counter() - start:.1f} s)")
            if hi - lo <= tol * hi:
                break
    except KeyboardInterrupt:
        status = Status.INTERRUPTED
        say("interrupted: keeping the bracket reached")
    return lo, hi, trials, status


def kary_bisect(client, trial, problem_at, hi, solver, options, solver_options, n_samples,
                widths, max_iters, tol, progress) -> Bisection:
    """`bisect_rho` with k trials per round on Dask (module docstring): `trial(ρ)` runs on
    a worker; the largest verified ρ is re-solved here through problem_at(ρ)."""
    say = progress or (lambda *_: None)
    start = time.perf_counter()
    lo, hi, trials, status = _kary_search(client, trial, hi, max_iters, tol, say)
    if lo <= 0:
        return Bisection(0.0, hi, None, tuple(trials), status, time.perf_counter() - start)
    say(f"re-solving rho = {lo:.5g} here for its certificate")
    here = bisect_rho(problem_at, lo, solver, options, solver_options, n_samples, widths, 1,
                      tol, progress)
    final = [dataclasses.replace(t, step=len(trials)) for t in here.history]
    if here.best is None:
        lo = 0.0
    status = here.status if here.status is Status.INTERRUPTED else status
    return Bisection(lo, hi, here.best, tuple(trials + final), status,
                     time.perf_counter() - start)
