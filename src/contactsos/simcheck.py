"""Simulation cross-checks of certificates (paper §V, Fig. 7b).

`empirical_region` simulates from a grid of initial states on a 2-D slice of state space
(the slice conventions of `plot.slice_grid`) and labels which converge to the equilibrium
set; `overlay_region` marks them on a `plot.plot_slice` axis (red stars: converged).

`validate_by_simulation` draws random initial states in a certified set and checks that the
trajectories keep the certificate's promise: V never rises — V(x(t)) ≤ V(x(0)) and ≤ level,
each up to tol times V's scale on the sampled set (max(level, max V(x(0)))), so the test
means the same for V and 10⁻⁹·V — G_O is never left (regional results), no unsafe set is
entered (safety results). It accepts a
`Result` or the dict of a certificate file (`certificate.load`).

Trajectories run in batches (`simulate_many`) on `workers` forked processes, or, given a
dask.distributed `client=`, as one Dask task per batch on its workers: the job they receive
is the `CompiledModel` and the certificate's compiled polynomials (numbers and generated
code, never the symbolic model), sent to each worker once. A trajectory
whose velocity stays within `rest_tol` of zero over a step stops early (Status.AT_REST): it
sits at a fixed point of the time-invariant step map, which the rest of the horizon would
repeat. KeyboardInterrupt returns what was computed so far, marked `interrupted`.
"""

from __future__ import annotations

import multiprocessing
import pickle
import signal
import time
from dataclasses import dataclass
from collections.abc import Callable

import numpy as np
from pydrake.symbolic import Expression, Variable

from .analysis.control import controller_function
from .analysis.result import Result
from .analysis.safety import unsafe_polynomials
from .analysis.shapes import default_shapes, shape_polynomial
from .certificate import Certificate, check_model, from_dict
from .engine import completed, optional, tune_worker, workers_of
from .errors import CertificateError, ContactSOSError
from .model import ContactSystem
from .plot import coordinate_index, slice_states
from .poly import compile_polynomial, evaluate
from .simulation import StopReason, compile_function, compiled, simulate_many
from .sos import Status

__all__ = ["CONVERGED", "NOT_CONVERGED", "FAILED", "INADMISSIBLE", "NOT_RUN", "LABELS",
           "EmpiricalRegion", "Escape", "EscapeBound", "SimulationReport", "escape_bound",
           "empirical_region", "overlay_region", "plot_trajectory",
           "validate_by_simulation", "certificate_result"]

CONVERGED, NOT_CONVERGED, FAILED, INADMISSIBLE, NOT_RUN = 1, 0, -1, -2, -3
LABELS = {CONVERGED: "converged", NOT_CONVERGED: "not converged", FAILED: "step failed",
          INADMISSIBLE: "inadmissible", NOT_RUN: "not run (interrupted)"}
PENETRATION_TOL = 1e-6
"""A sample with φ_i < −PENETRATION_TOL has left the admissible set A."""
REST_TOL = 1e-9
"""|v| ≤ REST_TOL before and after a step stops a trajectory at rest (Status.AT_REST)."""
CONVERGENCE_TOL = 1e-3
"""A final analysis state x with ‖x‖∞ ≤ CONVERGENCE_TOL has reached the equilibrium set."""


# ------------------------------------------------------------------- batched runner
_JOB = None     # (compiled model, simulate_many keywords, summarize) read by forked workers


def run_chunk(job, chunk):
    """One batch of a simulation job: (first row, summarize(trajectories)). Module-level,
    so Dask workers import it; the job holds numbers and generated code only."""
    tune_worker()
    model, kwargs, summarize = job
    start, Q, V = chunk
    return start, summarize(simulate_many(model, Q, V, **kwargs))


def _run_forked(chunk):
    return run_chunk(_JOB, chunk)


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # the parent handles Ctrl-C


def _chunks(system, Q, V, kwargs, summarize, workers: int, batch: int, client=None):
    """Simulate the rows of Q, V in batches of `batch` — on the Dask `client`'s workers
    when one is given, else on `workers` forked processes; yields (first row,
    summarize(trajectories)) per batch as batches finish."""
    global _JOB
    if not (isinstance(workers, int) and workers >= 1 and isinstance(batch, int)
            and batch >= 1):
        raise ContactSOSError(f"workers and batch must be integers ≥ 1; got {workers!r}, "
                              f"{batch!r}")
    width = workers if client is None else workers_of(client)
    size = min(batch, -(-len(Q) // width))            # at least one batch per worker
    parts = [(s, Q[s:s + size], V[s:s + size]) for s in range(0, len(Q), size)]
    if not parts:
        return
    job = (compiled(system), kwargs, summarize)
    simulate_many(job[0], Q[:1], V[:1], 0.0)           # the start is valid, before any work
    if client is not None:
        yield from _on_dask(client, job, parts)
        return
    _JOB = job
    try:
        if workers == 1 or len(parts) <= 1:
            for part in parts:
                yield _run_forked(part)
            return
        context = multiprocessing.get_context("fork")
        with context.Pool(min(workers, len(parts)), initializer=_ignore_sigint) as pool:
            yield from pool.imap_unordered(_run_forked, parts)
    finally:
        _JOB = None


def _on_dask(client, job, parts):
    """The batches as Dask tasks: the job sent to every worker once, then one task per
    batch; unfinished tasks are cancelled however the caller stops."""
    try:            # hash=False: a key of its own, which no other call's release forgets
        shared = client.scatter([job], broadcast=True, hash=False)[0]
    except (TypeError, AttributeError, pickle.PicklingError) as exc:  # a symbol inside
        raise ContactSOSError(
            f"the simulation job cannot be sent to Dask workers ({type(exc).__name__}: "
            f"{exc}); a controller or unsafe test must be plain Python/numpy (or give "
            "expressions, which are compiled)") from None
    yield from completed([client.submit(run_chunk, shared, part, pure=False)
                          for part in parts])


def _collect(system, Q, V, kwargs, summarize, workers: int, batch: int, rows: list,
             on_batch: Callable | None = None, client=None) -> None:
    """rows[i] = summarize's entry for row i of Q, V, filled batch by batch as `_chunks`
    finishes them, with on_batch(rows filled) after each batch. The worker processes are
    stopped however it ends; a KeyboardInterrupt propagates, leaving finished batches in."""
    runs = _chunks(system, Q, V, kwargs, summarize, workers, batch, client)
    done = 0
    try:
        for first, chunk in runs:
            rows[first:first + len(chunk)] = chunk
            done += len(chunk)
            if on_batch is not None:
                on_batch(done)
    finally:
        runs.close()            # stops the worker processes


def _say(progress):
    return progress or (lambda *_: None)


# ------------------------------------------------------------------------- slices
def _admissible(system, Q, V):
    """φ_i ≥ 0 for every contact, per row of Q, V (as `plot.slice_grid`)."""
    X = system.poly.states(Q, V)
    ok = np.ones(len(Q), dtype=bool)
    for phi in system.poly.phi:
        ok &= evaluate(phi, system.poly.x, X) >= 0
    return ok


def _converged(states, q, v, tol) -> bool:
    """The analysis state (`states`: a `model.StateMap`) is within tol of the origin: the
    trajectory reached the equilibrium set."""
    return bool(np.abs(states(q, v)).max() <= tol)


@dataclass(frozen=True, eq=False)
class EmpiricalRegion:
    """Which initial states of a slice converge to the equilibrium set.

    axes, fixed: the slice (as `plot.slice_grid`); X1, X2: its grid (meshgrids);
    label:       per grid point one of LABELS (an int array; all arrays are read-only);
    T, dt, tol:  horizon, step, and the convergence test ‖x(T)‖∞ ≤ tol on the analysis
                 state; interrupted: stopped by KeyboardInterrupt (points NOT_RUN)."""
    system: ContactSystem
    axes: tuple
    fixed: dict
    X1: np.ndarray
    X2: np.ndarray
    label: np.ndarray
    T: float
    dt: float
    tol: float
    seconds: float
    interrupted: bool = False

    @property
    def converged(self) -> np.ndarray:
        return self.label == CONVERGED

    def counts(self) -> dict:
        return {name: int((self.label == code).sum()) for code, name in LABELS.items()}


def empirical_region(system: ContactSystem, axes, fixed=None, grid=21, T: float = 5.0,
                     controller: Callable | None = None, *, dt: float = 1e-3,
                     tol: float = CONVERGENCE_TOL, rest_tol: float | None = REST_TOL,
                     workers: int = 2, batch: int = 125, progress=None,
                     client=None) -> EmpiricalRegion:
    """Simulate from every admissible point of a slice (`slice_states`) for T seconds and
    label it CONVERGED when the final state is within `tol` of the equilibrium set (the
    rest, any value of ignored coordinates), NOT_CONVERGED, FAILED (the step solver
    failed) or INADMISSIBLE (φ < 0: not simulated). client: a dask.distributed Client
    (or scheduler address) to run the batches on its workers instead of `workers`
    forked processes."""
    start = time.perf_counter()
    X1, X2, Q, V = slice_states(system, axes, fixed, grid)
    label = np.full(X1.size, INADMISSIBLE)
    ok = np.flatnonzero(_admissible(system, Q, V))
    label[ok] = NOT_RUN
    say = _say(progress)

    states = system.poly.state_map

    def summarize(trajs):        # numbers only: it may run on a Dask worker
        return [FAILED if tr.status is StopReason.STEP_FAILED else
                CONVERGED if _converged(states, tr.q[-1], tr.v[-1], tol) else NOT_CONVERGED
                for tr in trajs]

    kwargs = dict(T=T, dt=dt, controller=controller, chatter_window=None, rest_tol=rest_tol)
    labels: list = [None] * ok.size

    def report(done):
        say(f"empirical region: {done}/{ok.size} states simulated, "
            f"{labels.count(CONVERGED)} converged ({time.perf_counter() - start:.1f} s)")
    interrupted = False
    try:
        with optional(client) as dask_client:
            _collect(system, Q[ok], V[ok], kwargs, summarize, workers, batch, labels, report,
                     dask_client)
    except KeyboardInterrupt:
        interrupted = True
        say(f"interrupted after {ok.size - labels.count(None)}/{ok.size} states")
    label[ok] = [NOT_RUN if code is None else code for code in labels]
    label = label.reshape(X1.shape)
    for arr in (X1, X2, label):
        arr.flags.writeable = False
    return EmpiricalRegion(system, tuple(axes), dict(fixed or {}), X1, X2, label, T, dt, tol,
                           time.perf_counter() - start, interrupted)


def overlay_region(region: EmpiricalRegion, ax=None, show_others: bool = True):
    """Mark an empirical region on a matplotlib axis (e.g. one drawn by `plot.plot_slice`
    with the same axes): converged initial states as red stars (Fig. 7b), the others as
    grey dots and failed steps as black crosses. Returns the handles by label."""
    import matplotlib.pyplot as plt
    if ax is None:
        _, ax = plt.subplots(figsize=(6, 4.5))
    styles = {CONVERGED: dict(marker="*", color="#d62728", s=40, label="converged"),
              NOT_CONVERGED: dict(marker=".", color="0.45", s=12, label="not converged"),
              FAILED: dict(marker="x", color="k", s=20, label="step failed")}
    handles = {"ax": ax}
    for code, style in styles.items():
        mask = region.label == code
        if mask.any() and (show_others or code == CONVERGED):
            handles[LABELS[code]] = ax.scatter(region.X1[mask], region.X2[mask], zorder=5,
                                               **style)
    return handles


def plot_trajectory(system: ContactSystem, traj, series=None, path=None):
    """Positions and velocities of a Trajectory against time, and a third panel with
    `series` ({label: values per sample}, e.g. V(x(t)) or the energy) when given; saved
    as PNG to `path` if given. Returns the figure."""
    import matplotlib
    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    panels = 3 if series else 2
    fig, axes = plt.subplots(panels, 1, figsize=(7, 2.4 * panels), sharex=True)
    for ax, data, names, what in ((axes[0], traj.q, system.q, "positions"),
                                  (axes[1], traj.v, system.v, "velocities")):
        for j, x in enumerate(names):
            ax.plot(traj.t, data[:, j], label=x.get_name())
        ax.set_ylabel(what)
        ax.legend(loc="upper right", fontsize=8)
    for label, values in (series or {}).items():
        axes[2].plot(traj.t, values, label=label)
    if series:
        axes[2].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(f"{system.name}: {traj.status.value} — {traj.message}")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig


# --------------------------------------------------------------------- validation
@dataclass(frozen=True)
class Escape:
    """A trajectory that broke the certificate's promise (or whose step failed)."""
    index: int
    q0: tuple
    v0: tuple
    t: float
    reason: str
    worst_V: float


@dataclass(frozen=True, eq=False)
class SimulationReport:
    """What `validate_by_simulation` found.

    passed:    every requested trajectory was simulated, none escaped, no step failed.
    worst_V:   the largest V(x(t)) over all samples of all trajectories (worst_index: which).
    escapes:   trajectories that broke a promise — exceeded level + tol, rose, fell slower
               than e^{−αt} V(0) (a decay claim), left G_O or A, or entered an unsafe
               set — with their initial states; failures: trajectories whose step failed.
    converged: trajectories ending within CONVERGENCE_TOL of the equilibrium set
               (informative: an invariance certificate does not promise convergence; a decay
               claim does, and its bound e^{−αt} V(0) is among the promises checked)."""
    system: str
    kind: str
    sampled: str
    level: float
    tol: float
    n: int
    simulated: int
    passed: bool
    worst_V: float
    worst_index: int | None
    escapes: tuple[Escape, ...]
    failures: tuple[Escape, ...]
    converged: int
    at_rest: int
    T: float
    dt: float
    acceptance: float
    seconds: float
    interrupted: bool = False

    def summary(self) -> str:
        head = (f"{self.system} ({self.kind}): {'PASSED' if self.passed else 'FAILED'} — "
                f"{self.simulated}/{self.n} trajectories of {self.T:g} s from {self.sampled}"
                f"{' (interrupted)' if self.interrupted else ''}")
        lines = [head,
                 f"  worst V = {self.worst_V:.6g} (level {self.level:g} + tol {self.tol:g}); "
                 f"{len(self.escapes)} escapes, {len(self.failures)} failed steps; "
                 f"{self.converged} converged, {self.at_rest} at rest before T; "
                 f"{self.seconds:.1f} s (sampling acceptance {self.acceptance:.3g})"]
        for e in (self.escapes + self.failures)[:10]:
            lines.append(f"  #{e.index}: {e.reason} at t = {e.t:g} s from q0 = "
                         f"{np.round(e.q0, 6).tolist()}, v0 = {np.round(e.v0, 6).tolist()}")
        return "\n".join(lines)

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in (
            "system", "kind", "sampled", "level", "tol", "n", "simulated", "passed",
            "worst_V", "worst_index", "converged", "at_rest", "T", "dt", "acceptance",
            "seconds", "interrupted")}
        out["escapes"] = [vars(e) | {"q0": list(e.q0), "v0": list(e.v0)} for e in self.escapes]
        out["failures"] = [vars(e) | {"q0": list(e.q0), "v0": list(e.v0)}
                           for e in self.failures]
        return out


def _check_fingerprint(system, fingerprint, name):
    check_model({"system": {"fingerprint": fingerprint, "name": name}}, system,
                 "the certificate")


def certificate_result(system: ContactSystem, certificate) -> Result:
    """A Result, or a certificate file's dict turned into one (V, g_I, g_O, ρ, controller)."""
    if isinstance(certificate, Result):
        _check_fingerprint(system, certificate.system.fingerprint, certificate.system.name)
        if certificate.V is None:
            raise ContactSOSError(f"the result has no V ({certificate.reason}): nothing to "
                                  "validate")
        return certificate
    if not isinstance(certificate, dict):
        raise ContactSOSError(f"expected a Result or a certificate dict (certificate.load), "
                              f"got {type(certificate).__name__}")
    cert = certificate if isinstance(certificate, Certificate) else from_dict(certificate)
    check_model(cert, system, cert.path)
    claim = cert.claim(system)
    try:
        status = Status(cert["status"])
    except ValueError:
        raise CertificateError(f"{cert.path}: unknown status {cert['status']!r}") from None
    return Result(cert["kind"], system, bool(cert["verified"]), status,
                  str(cert.get("reason", "")), claim.V, rho=cert.number("rho"),
                  g_I=claim.g_I, g_O=claim.g_O, controller=claim.controller, claim=claim,
                  shape=cert.shape(system))


def _unsafe_tests(system, unsafe) -> list[Callable]:
    """Unsafe sets → tests f(Q, V) -> bool per row. A set is a callable f(Q, V) (rows of
    q and v) or expressions u_k in q, v: X_u = {u_k ≥ 0 for every k} (34)."""
    tests = []
    for item in unsafe or ():
        if callable(item) and not isinstance(item, (Expression, Variable)):
            tests.append(item)
            continue
        exprs = list(item) if isinstance(item, (list, tuple)) else [item]
        f = compile_function(system, exprs)
        tests.append(lambda Q, V, f=f: np.all(f(Q, V) >= 0, axis=1))
    return tests


def _box_sampler(system, inside, rng, bounds):
    """A box in the coordinates [q (not ignored), v] around the rest that contains the set
    {inside}: an axis search from the rest, then sides grown while accepted samples come
    within 20 % of a face (angles capped at ±π). `bounds` ({Variable: (lo, hi)}) fixes
    sides. Returns draw(count) -> uniform states in the box (rows of [q, v])."""
    every = system.q + system.v
    ignored = {x.get_id() for x in system.ignore}
    angle = np.array([x.get_id() in {y.get_id() for y in system.angles} for x in every])
    center = np.concatenate([system.q0, np.zeros(system.n)])
    coords = np.array([j for j, x in enumerate(every) if x.get_id() not in ignored])
    cap = np.where(angle[coords], np.pi, 1e3)
    if not inside(center[None])[0]:
        raise ContactSOSError("the rest state is not in the set to sample (need V(0) < 1, "
                              "g_I(0) ≤ 1, resp. V(0) ≤ level): nothing certified around it")
    ladder = 2.0 ** (-np.arange(80)[::-1] / 2)          # 1e-12 … 1, increasing
    reach = np.zeros((2, len(coords)))                  # rows: below, above the rest
    for c, j in enumerate(coords):
        for side, sign in enumerate((-1.0, 1.0)):
            pts = np.tile(center, (ladder.size, 1))
            pts[:, j] += sign * cap[c] * ladder
            ok = inside(pts)
            count = ladder.size if ok.all() else int(np.argmin(ok))   # inside from 0 out
            reach[side, c] = cap[c] * ladder[count - 1] if count else 0.0
    lo = np.maximum.reduce([1.5 * reach[0], 0.25 * reach[1], 1e-9 * cap])
    hi = np.maximum.reduce([1.5 * reach[1], 0.25 * reach[0], 1e-9 * cap])
    pinned = np.zeros(len(coords), dtype=bool)
    for var, (a, b) in (bounds or {}).items():
        hit = np.flatnonzero(coords == coordinate_index(system, var))
        if not hit.size or not a < b:
            raise ContactSOSError(f"bounds for {var}: need a sampled coordinate and lo < hi")
        c = hit[0]
        lo[c], hi[c], pinned[c] = center[coords[c]] - a, b - center[coords[c]], True

    def draw(count):
        S = np.tile(center, (count, 1))
        S[:, coords] = center[coords] - lo + rng.random((count, len(coords))) * (lo + hi)
        return S

    for _ in range(40):
        S = draw(20_000)
        off = S[inside(S)][:, coords] - center[coords]
        grow_lo = (off < -0.8 * lo).any(axis=0) & ~pinned
        grow_hi = (off > 0.8 * hi).any(axis=0) & ~pinned
        if not (grow_lo.any() or grow_hi.any()):
            return draw
        lo[grow_lo] *= 1.5
        hi[grow_hi] *= 1.5
        unbounded = (np.maximum(lo, hi) > cap) & ~angle[coords]
        if unbounded.any():
            names = [every[coords[c]].get_name() for c in np.flatnonzero(unbounded)]
            raise ContactSOSError(f"the set to sample seems unbounded along {names} (beyond "
                                  "±1e3); pass bounds={Variable: (lo, hi)}")
        lo, hi = np.minimum(lo, cap), np.minimum(hi, cap)
    return draw


def _sample(system, inside, n, rng, bounds):
    """n states uniform (in q, v) in {inside}, by rejection from `_box_sampler`'s box."""
    draw = _box_sampler(system, inside, rng, bounds)
    kept, drawn, accepted = [], 0, 0
    while accepted < n:
        if drawn >= 20_000_000:
            raise ContactSOSError(f"only {accepted} of {drawn} draws fell in the set to "
                                  "sample: it is too thin for rejection sampling")
        S = draw(min(50_000, max(1000, 4 * n)))
        drawn += len(S)
        kept.append(S[inside(S)])
        accepted += len(kept[-1])
    S = np.concatenate(kept)[:n]
    return S[:, :system.n], S[:, system.n:], accepted / drawn


def validate_by_simulation(system: ContactSystem, certificate, n: int = 1000,
                           T: float = 3.0, seed: int = 0, progress=None, workers: int = 2, *,
                           dt: float = 1e-3, tol: float = 1e-3, level: float | None = None,
                           unsafe=None, controller: Callable | None = None, bounds=None,
                           rest_tol: float | None = REST_TOL, batch: int = 125,
                           penetration: float = PENETRATION_TOL,
                           client=None) -> SimulationReport:
    """Simulate n trajectories from random states in the certified set and check the
    certificate along them (module docstring).

    certificate: a `Result`, or the dict of a certificate file (`certificate.load(path)`).
    Sampled set: G_I ∩ A ∩ Ω₁ (`Result.inner_contains`) when the certificate has g_I; else
    {V ≤ level} ∩ A (level default 1). Checked at every sample: V ≤ level and V ≤ V(x(0)),
    each up to tol·s with s = max(level, max V(x(0))) (tol: the integration tolerance,
    relative; the worst V is reported), V ≤ e^{−αt} V(x(0)) likewise when the claim has a
    decay rate α (`Claim.decay`), g_O ≤ 1 + tol when there is a G_O,
    φ ≥ −penetration, and outside every `unsafe` set — callables f(Q, V) -> bool per
    row, or expressions u_k in q, v for X_u = {u_k ≥ 0} (required for safety results).
    controller: u(q, v) for a closed-loop certificate (kind "control"; default: the
    certificate's own controller, `control.controller_function`).
    Uniform initial states by rejection from a box (`bounds` fixes its sides).
    penetration: the stepper keeps φ_i + dt J_i v⁺ ≥ 0, linear in the step, so a foot on a
    rotating body sinks by O(dt² ω² r); raise it for such bodies rather than count that as
    leaving A.
    client: a dask.distributed Client (or scheduler address): the batches run on its
    workers (the job holds the compiled model and certificate, numbers and code only)."""
    start = time.perf_counter()
    result = certificate_result(system, certificate)
    controller = _closed_loop(system, result, unsafe, controller)
    if not (isinstance(n, int) and n >= 1 and tol >= 0):
        raise ContactSOSError(f"need an integer n ≥ 1 and tol ≥ 0; got n = {n!r}, tol = {tol}")
    lvl, sampled, inside = _sampled_set(system, result, level)
    tests = _unsafe_tests(system, unsafe)
    Q0, V0, acceptance = _sample(system, inside, n, np.random.default_rng(seed), bounds)
    scale = max(lvl, float(np.max(np.abs(result.value(Q0, V0))))) if len(Q0) else lvl
    summarize = _promise_checks(system, result, tests, lvl, tol * scale, tol, penetration)
    kwargs = dict(T=T, dt=dt, controller=controller, chatter_window=None, rest_tol=rest_tol)
    with optional(client) as dask_client:
        rows, interrupted = _checked_runs(system, Q0, V0, kwargs, summarize, workers, batch,
                                          _say(progress), start, dask_client)
    return _report(system, result, rows, Q0, V0, sampled, lvl, tol, T, dt, acceptance,
                   time.perf_counter() - start, interrupted)


def _closed_loop(system, result, unsafe, controller):
    """The controller to simulate with, once the result's promise has what it needs: unsafe
    sets for a safety result, a controller for a control result (default: its own)."""
    if result.kind == "safety" and not unsafe:
        raise ContactSOSError("a safety certificate promises to avoid unsafe sets: pass "
                              "them as unsafe=[...]")
    if result.kind == "control" and controller is None:
        if not result.controller:
            raise ContactSOSError("a control certificate holds for the closed loop: pass "
                                  "controller=u(q, v)")
        controller = controller_function(system, result.controller)
    return controller


def _sampled_set(system, result, level):
    """The certified set to sample from: (its level, its name, its membership test of rows
    [q, v]) — G_I ∩ A ∩ Ω₁ at level 1 when the result has g_I, else {V ≤ level} ∩ A."""
    if result.g_I is not None:
        if level not in (None, 1, 1.0):
            raise ContactSOSError("a regional certificate certifies Ω₁: level must be 1")
        lvl, sampled = 1.0, "G_I ∩ A ∩ Ω₁"
    else:
        lvl = 1.0 if level is None else float(level)
        if not (np.isfinite(lvl) and lvl > 0):
            raise ContactSOSError(f"level must be a finite number > 0, got {level}")
        sampled = f"{{V ≤ {lvl:g}}} ∩ A"

    def inside(S):
        Q, V = S[:, :system.n], S[:, system.n:]
        if result.g_I is not None:
            return result.inner_contains(Q, V)
        return result.admissible(Q, V) & (result.value(Q, V) <= lvl)
    return lvl, sampled, inside


def _promise_checks(system, result, tests, lvl, slack, tol, penetration):
    """summarize(trajectories) -> per trajectory the row `_report` reads: (max V, time and
    reason of the first broken promise (None, None: none), converged, status, message, end
    time)."""
    pm = system.poly          # compiled here: summarize holds numbers, for Dask workers
    states, V = pm.state_map, compile_polynomial(result.V, pm.x)
    decay = result.decay
    g_O = None if result.g_O is None else compile_polynomial(result.g_O, pm.x)
    phis = [(compile_polynomial(phi, pm.x), name)
            for phi, name in zip(pm.phi, system.contact_names)]

    def broken(tr, X, values):
        """(mask over the samples, reason) per promise of the certificate."""
        checks = [(values > lvl + slack, f"V > {lvl:g}(1 + {tol:g})"),
                  (values > values[0] + slack, f"V rose by more than {tol:g} of its scale")]
        if decay:
            checks.append((values > values[0] * np.exp(-decay * (tr.t - tr.t[0])) + slack,
                           f"V above e^(−{decay:g} t) V(0) by more than {tol:g} of its scale"))
        if g_O is not None:
            checks.append((g_O(X) > 1 + tol, "left G_O"))
        for phi, name in phis:
            checks.append((phi(X) < -penetration, f"penetrated {name}"))
        for j, test in enumerate(tests):
            checks.append((np.asarray(test(tr.q, tr.v), dtype=bool).reshape(-1),
                           f"entered unsafe set {j}"))
        return checks

    def summarize(trajs):
        out = []
        for tr in trajs:
            X = states(tr.q, tr.v)
            values = V(X)
            first = [(int(np.argmax(m)), why) for m, why in broken(tr, X, values) if m.any()]
            k, why = min(first) if first else (None, None)
            out.append((float(values.max()), None if k is None else float(tr.t[k]), why,
                        _converged(states, tr.q[-1], tr.v[-1], CONVERGENCE_TOL),
                        tr.status.value, tr.message, float(tr.t[-1])))
        return out
    return summarize


def _checked_runs(system, Q0, V0, kwargs, summarize, workers, batch, say, start, client):
    """The summarized trajectories from the rows of Q0, V0 (None: not simulated) and
    whether a KeyboardInterrupt stopped them, with progress said after each batch."""
    rows: list = [None] * len(Q0)

    def report(done):
        seen = [r for r in rows if r is not None]
        say(f"validate-sim: {done}/{len(rows)} trajectories, "
            f"{sum(r[2] is not None for r in seen)} escapes, worst V "
            f"{max(r[0] for r in seen):.6g} ({time.perf_counter() - start:.1f} s)")
    try:
        _collect(system, Q0, V0, kwargs, summarize, workers, batch, rows, report, client)
    except KeyboardInterrupt:
        done = sum(r is not None for r in rows)
        say(f"interrupted after {done}/{len(rows)} trajectories: reporting those")
        return rows, True
    return rows, False


def _report(system, result, rows, Q0, V0, sampled, lvl, tol, T, dt, acceptance, seconds,
            interrupted) -> SimulationReport:
    done = [(i, r) for i, r in enumerate(rows) if r is not None]
    escapes, failures = [], []
    for i, (worst, t, why, _, status, message, end) in done:
        if why is not None:
            escapes.append(Escape(i, tuple(Q0[i]), tuple(V0[i]), t, why, worst))
        elif status == StopReason.STEP_FAILED.value:
            failures.append(Escape(i, tuple(Q0[i]), tuple(V0[i]), end, message, worst))
    worst_index = max(done, key=lambda ir: ir[1][0])[0] if done else None
    passed = not interrupted and len(done) == len(rows) and not escapes and not failures
    return SimulationReport(
        system=system.name, kind=result.kind, sampled=sampled, level=lvl, tol=tol,
        n=len(rows), simulated=len(done), passed=passed,
        worst_V=rows[worst_index][0] if done else float("nan"), worst_index=worst_index,
        escapes=tuple(escapes), failures=tuple(failures),
        converged=sum(r[3] for _, r in done),
        at_rest=sum(r[4] == StopReason.AT_REST.value for _, r in done), T=T, dt=dt,
        acceptance=acceptance, seconds=seconds, interrupted=interrupted)


# ------------------------------------------------------------ safety: an upper bound
@dataclass(frozen=True, eq=False)
class EscapeBound:
    """What `escape_bound` found. rho: the least g_I(x₀) over simulated starts x₀ ∈ A whose
    trajectory entered an unsafe set (inf if none did): no certificate of (34) verifies
    G_I(ρ) for ρ > rho, as G_I(ρ) ∩ A then holds a start that reaches X_u — numerical
    evidence (a time-stepped trajectory, confirmed at dt/2), not a proof. start: that x₀
    (q0, v0), entering `unsafe` at time t. rounds: (ρ sampled, trajectories, escapes) per
    round."""
    system: str
    rho: float
    q0: tuple | None
    v0: tuple | None
    unsafe: str | None
    t: float | None
    rounds: tuple[tuple[float, int, int], ...]
    T: float
    dt: float
    seconds: float
    interrupted: bool = False

    def summary(self) -> str:
        head = (f"{self.system}: simulated escape bound ρ = {self.rho:.4g}" if self.q0 else
                f"{self.system}: no simulated start reached an unsafe set")
        lines = [head + (" (interrupted)" if self.interrupted else "")]
        if self.q0:
            lines.append(f"  from q0 = {np.round(self.q0, 6).tolist()}, v0 = "
                         f"{np.round(self.v0, 6).tolist()}: enters {self.unsafe!r} at "
                         f"t = {self.t:.3g} s")
        lines += [f"  G_I({r:.4g}): {m} trajectories of {self.T:g} s, {e} escapes"
                  for r, m, e in self.rounds]
        return "\n".join(lines)


def _entries(system, sets):
    """summarize(trajectories) -> per trajectory (time, set name) of its first sample in an
    unsafe set {u_k ≥ 0 for every k}, or None."""
    pm = system.poly
    states = pm.state_map
    tests = {name: [compile_polynomial(u, pm.x) for u in us] for name, us in sets.items()}

    def summarize(trajs):
        out = []
        for tr in trajs:
            X = states(tr.q, tr.v)
            hits = []
            for name, fs in tests.items():
                inside = np.all([f(X) >= 0 for f in fs], axis=0)
                if inside.any():
                    hits.append((float(tr.t[int(np.argmax(inside))]), name))
            out.append(min(hits) if hits else None)
        return out
    return summarize


def escape_bound(system: ContactSystem, unsafe, rho: float, *, inner=None, n: int = 2000,
                 rounds: int = 6, T: float = 3.0, dt: float = 1e-3, seed: int = 0,
                 workers: int = 2, progress=None, client=None) -> EscapeBound:
    """An upper bound on the ρ that program (34) can verify, by simulation: sample n states
    uniformly in {inner < ρ} ∩ A, simulate them for T, and take the least inner(x₀) of a
    start that enters an unsafe set (its escape confirmed at dt/2); resample below it, for
    up to `rounds` rounds or until no sampled start escapes. `unsafe` as for
    `verify_safety` (a `Cover` is tested through its exact set); `inner` defaults to the
    system's "inner" shape. Beside the first-contact bound (G_I meets X_u) it brackets the
    true optimum from above with states that do reach X_u (docs/benchmarks.md). client:
    as for `validate_by_simulation`."""
    start = time.perf_counter()
    if not (isinstance(n, int) and n >= 1 and isinstance(rounds, int) and rounds >= 1
            and np.isfinite(rho) and rho > 0):
        raise ContactSOSError(f"need integers n, rounds ≥ 1 and a finite ρ > 0; got n = {n!r}, "
                              f"rounds = {rounds!r}, ρ = {rho!r}")
    g = compile_polynomial(shape_polynomial(           # g_I, the inner shape
        system, default_shapes(system, ("inner",)).inner if inner is None else inner,
        "inner"), system.poly.x)
    summarize = _entries(system, unsafe_polynomials(system, unsafe))
    kwargs = dict(T=T, dt=dt, chatter_window=None, rest_tol=REST_TOL)
    rng, say = np.random.default_rng(seed), _say(progress)
    best, done, interrupted = None, [], False
    try:
        with optional(client) as dask_client:
            for _ in range(rounds):
                Q0, V0 = _starts_below(system, g, rho, n, rng)
                found = _escaping(system, Q0, V0, kwargs, summarize, workers, dask_client)
                confirmed = _confirmed_escape(system, summarize, Q0, V0, found,
                                              g(system.poly.states(Q0, V0)), T, dt)
                done.append((rho, n, len(found)))          # the round and its bound at once
                best = confirmed or best
                say(f"escape-bound: G_I({rho:.4g}): {len(found)} of {n} escape"
                    + (f"; least confirmed g_I = {confirmed[0]:.4g}" if confirmed else "")
                    + f" ({time.perf_counter() - start:.0f} s)")
                if confirmed is None:
                    break
                rho = confirmed[0]
    except KeyboardInterrupt:
        interrupted = True
        say("escape-bound: interrupted; reporting the rounds done")
    rho_b, q0, v0, t, name = best if best else (np.inf, None, None, None, None)
    return EscapeBound(system.name, rho_b, q0, v0, name, t, tuple(done), T, dt,
                       time.perf_counter() - start, interrupted)


def _starts_below(system, g, rho, n, rng):
    """n initial states (rows of Q0, V0) uniform in {g < ρ} ∩ A."""
    pm = system.poly

    def inside(S):
        Q, V = S[:, :system.n], S[:, system.n:]
        return (g(pm.states(Q, V)) < rho) & _admissible(system, Q, V)
    Q0, V0, _ = _sample(system, inside, n, rng, None)
    return Q0, V0


def _escaping(system, Q0, V0, kwargs, summarize, workers, client) -> list[int]:
    """The rows of Q0, V0 whose simulated trajectory enters an unsafe set (`_entries`)."""
    hits: list = [None] * len(Q0)
    _collect(system, Q0, V0, kwargs, summarize, workers, 125, hits, client=client)
    return [i for i, h in enumerate(hits) if h is not None]


def _confirmed_escape(system, summarize, Q0, V0, found, levels, T, dt):
    """Of the (at most three) escaping starts `found` of least g_I (`levels`), the first
    whose escape a re-simulation at dt/2 repeats — a time-stepping artefact is not evidence:
    (g_I(x₀), q0, v0, time, unsafe set), or None."""
    for i in sorted(found, key=lambda i: levels[i])[:3]:
        again = summarize(simulate_many(system, Q0[i:i + 1], V0[i:i + 1], T, dt / 2,
                                        chatter_window=None, rest_tol=REST_TOL))[0]
        if again is not None:
            return (float(levels[i]), tuple(Q0[i]), tuple(V0[i])) + again
    return None
