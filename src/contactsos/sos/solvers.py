"""The one module that talks to SDP solvers (through Drake's MathematicalProgram).

"clarabel" (the default) is the `clarabel` package on the program's standard form
(`sos.conic`, supernodal faer factorisation); "clarabel-drake" is Drake's own Clarabel
interface (QDLDL, one thread), used for "clarabel" when the package is missing.

A solve returns a `Status` read from the solver's own report, not Drake's `is_success()`
(which is true for SCS "solved inaccurate" and Clarabel "AlmostSolved"). Solvers that can
abort the process (CSDP) run in a forked child, so a crash becomes `Status.CRASHED`; bad
input — an unknown solver or option, an option of the wrong type — is no crash: it raises
SolverError in the caller (options are checked before the fork, `check_options`)."""

from __future__ import annotations

import difflib
import enum
import multiprocessing as mp
import os
import time
import traceback

import numpy as np
from pydrake.solvers import (
    ClarabelSolver, CsdpSolver, MosekSolver, ScsSolver, SolverOptions,
)

from ..errors import SolverError
from .conic import clarabel_available, solve_clarabel

__all__ = ["Status", "SOLVERS", "available_solvers", "check_options", "run_solver"]


class Status(enum.Enum):
    SOLVED = "solved"
    INACCURATE = "inaccurate"            # solver's "almost solved" / "solved inaccurate"
    INFEASIBLE = "infeasible"            # primal infeasible: no certificate of this form
    DUAL_INFEASIBLE = "dual infeasible"
    NUMERICAL_ERROR = "numerical error"  # common near the feasibility boundary
    ITERATION_LIMIT = "iteration limit"
    CRASHED = "crashed"                  # the solver process died
    INTERRUPTED = "interrupted"
    UNKNOWN = "unknown"

    @property
    def ok(self) -> bool:
        return self is Status.SOLVED


SOLVERS = {"clarabel": ClarabelSolver, "clarabel-drake": ClarabelSolver, "csdp": CsdpSolver,
           "scs": ScsSolver, "mosek": MosekSolver}


def available_solvers() -> list[str]:
    return [name for name, cls in SOLVERS.items() if cls().available() and cls().enabled()]


def _direct(name: str) -> bool:
    return name == "clarabel" and clarabel_available()


def _solver(name: str):
    key = str(name).lower()
    if key not in SOLVERS:
        raise SolverError(f"unknown solver {name!r}; available here: {available_solvers()} "
                          f"(known: {list(SOLVERS)})")
    s = SOLVERS[key]()
    if not (s.available() and s.enabled()):
        why = "needs a licence (MOSEKLM_LICENSE_FILE)" if key == "mosek" else "not built"
        raise SolverError(f"solver {name!r} is not usable here ({why}); available: "
                          f"{available_solvers()}")
    return s


def clarabel_settings() -> list[str]:
    """The names the `clarabel` package's DefaultSettings takes (its solver options)."""
    import clarabel
    settings = clarabel.DefaultSettings()
    return sorted(k for k in dir(settings)
                  if not k.startswith("_") and not callable(getattr(settings, k)))


def _unknown(name: str, key, known: list[str]) -> SolverError:
    close = difflib.get_close_matches(str(key), known, n=3)
    hint = f"; did you mean {' or '.join(map(repr, close))}?" if close else ""
    return SolverError(f"unknown option {key!r} for solver {name!r}{hint} Known options: "
                       f"{', '.join(known)}")


def check_options(name: str, options) -> None:
    """SolverError, before any solve, for solver options the solver would refuse: not a
    dict of str keys, an unknown Clarabel setting (the package's names, `clarabel`) or a
    value of the wrong type. For Drake's interfaces the value types are checked here and
    unknown names by Drake in the solve, which `run_solver` reports as SolverError too."""
    if options is None:
        return
    if not isinstance(options, dict):
        raise SolverError(f"solver_options must be a dict {{name: value}}, got "
                          f"{type(options).__name__}")
    for key in options:
        if not isinstance(key, str):
            raise SolverError(f"solver option names are strings; got {key!r}")
    if _direct(name):
        import clarabel
        known = clarabel_settings()
        settings = clarabel.DefaultSettings()
        for key, val in options.items():
            if key not in known:
                raise _unknown(name, key, known)
            try:
                setattr(settings, key, val)
            except (TypeError, ValueError, OverflowError) as exc:
                raise SolverError(f"solver option {key}={val!r} for {name!r}: {exc}") from None
        return
    solver = _solver(name)
    opts = SolverOptions()
    for key, val in options.items():
        try:
            opts.SetOption(solver.solver_id(), key, val)
        except (TypeError, ValueError) as exc:
            raise SolverError(f"solver option {key}={val!r} for {name!r}: values are "
                              f"numbers or strings ({exc})") from None


UNRECOGNIZED = "were not recognized"      # Drake's message for unknown option names


CLARABEL = {"Solved": Status.SOLVED, "AlmostSolved": Status.INACCURATE,
            "PrimalInfeasible": Status.INFEASIBLE, "AlmostPrimalInfeasible": Status.INFEASIBLE,
            "DualInfeasible": Status.DUAL_INFEASIBLE,
            "AlmostDualInfeasible": Status.DUAL_INFEASIBLE,
            "MaxIterations": Status.ITERATION_LIMIT, "MaxTime": Status.ITERATION_LIMIT,
            "NumericalError": Status.NUMERICAL_ERROR,
            "InsufficientProgress": Status.NUMERICAL_ERROR}


def _status(name: str, result) -> tuple[Status, str]:
    details = result.get_solver_details()
    if name.startswith("clarabel"):
        raw = str(details.status)
        return CLARABEL.get(raw, Status.UNKNOWN), raw
    if name == "scs":
        code = int(details.scs_status)
        table = {1: Status.SOLVED, 2: Status.INACCURATE, -2: Status.INFEASIBLE,
                 -1: Status.DUAL_INFEASIBLE, -6: Status.INFEASIBLE, -7: Status.DUAL_INFEASIBLE,
                 -3: Status.UNKNOWN, -4: Status.NUMERICAL_ERROR, -5: Status.INTERRUPTED,
                 0: Status.UNKNOWN, 3: Status.ITERATION_LIMIT}
        return table.get(code, Status.UNKNOWN), f"scs_status {code}"
    if name == "csdp":
        code = int(details.return_code)
        table = {0: Status.SOLVED, 1: Status.INFEASIBLE, 2: Status.DUAL_INFEASIBLE,
                 3: Status.INACCURATE, 4: Status.ITERATION_LIMIT}
        return table.get(code, Status.NUMERICAL_ERROR), f"csdp return code {code}"
    if name == "mosek":
        raw = str(result.get_solution_result())
        sol = int(details.solution_status)
        # MSK_SOL_STA_OPTIMAL = 1, PRIM_INFEAS_CER = 3, DUAL_INFEAS_CER = 4
        table = {1: Status.SOLVED, 3: Status.INFEASIBLE, 4: Status.DUAL_INFEASIBLE}
        return table.get(sol, Status.UNKNOWN), f"{raw}, solution status {sol}"
    return Status.UNKNOWN, str(result.get_solution_result())


def _solve_here(prog, name, options):
    if _direct(name):
        raw, x, cost, seconds = solve_clarabel(prog, options)
        return CLARABEL.get(raw, Status.UNKNOWN), raw, x, float(cost), seconds
    solver = _solver(name)
    opts = SolverOptions()
    for key, val in (options or {}).items():
        opts.SetOption(solver.solver_id(), key, val)
    t = time.perf_counter()
    try:
        result = solver.Solve(prog, None, opts)
    except RuntimeError as exc:
        if UNRECOGNIZED in str(exc):
            raise SolverError(f"{exc} (solver {name!r}: check the spelling of "
                              "solver_options' names against the solver's settings)") from None
        raise
    seconds = time.perf_counter() - t
    status, raw = _status(name, result)
    x = result.GetSolution(prog.decision_variables()) if status not in (
        Status.CRASHED,) else None
    cost = result.get_optimal_cost()
    return status, raw, np.asarray(x, dtype=float), float(cost), seconds


def _child(conn, prog, name, options):
    try:
        conn.send(("ok", _solve_here(prog, name, options)))
    except SolverError as exc:    # bad input (an option): the parent raises it again
        conn.send(("solver-error", str(exc)))
    except BaseException as exc:  # the parent reports it; nothing may escape a fork
        conn.send(("error", f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))
    finally:
        conn.close()
        os._exit(0)


ISOLATED_BY_DEFAULT = {"csdp", "clarabel", "clarabel-drake", "scs", "mosek"}


def run_solver(prog, name: str = "clarabel", options: dict | None = None,
               isolate: bool | None = None):
    """Solve `prog`; returns (Status, raw status, solution vector, cost, seconds).

    isolate: run in a forked child so that a solver abort (CSDP's exit, a segfault on a
    degenerate program) cannot take the caller down; default on (≈ 10 ms a solve)."""
    _solver(name)  # validate the name and the options before forking
    name = name.lower()
    check_options(name, options)
    if prog.num_vars() == 0:  # nothing to decide (every condition was trivial)
        return Status.SOLVED, "empty program: nothing to solve", np.zeros(0), 0.0, 0.0
    if isolate is None:
        isolate = name in ISOLATED_BY_DEFAULT
    if not isolate:
        return _solve_here(prog, name, options)
    ctx = mp.get_context("fork")
    parent, child = ctx.Pipe(duplex=False)
    t = time.perf_counter()
    proc = ctx.Process(target=_child, args=(child, prog, name, options))
    proc.start()
    child.close()
    try:
        kind, payload = parent.recv()
    except EOFError:
        proc.join()
        return (Status.CRASHED, f"solver process died (exit code {proc.exitcode})", None,
                float("nan"), time.perf_counter() - t)
    except KeyboardInterrupt:     # Ctrl-C: stop the solver too, then let the caller keep
        proc.terminate()          # what it has computed so far
        proc.join()
        raise
    proc.join()
    if kind == "solver-error":
        raise SolverError(payload)
    if kind == "error":
        return Status.CRASHED, payload, None, float("nan"), time.perf_counter() - t
    return payload
