"""Command line: `contactsos list | verify-global | verify | design | verify-safety | check |
report | demo | simulate | sweep | validate-sim`.

Exit status: 0 verified, 1 not verified, 2 bad input (one line on stderr, never a traceback;
an unexpected exception is reported as an internal error, also with 2 — never 1, which
would claim "not verified"), 130 interrupted (what finished is saved first). A certificate
file that already exists is replaced only by a result at least as strong; a weaker one is
written beside it as <stem>.new.json."""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import sys
import tempfile
import traceback

from .errors import ContactSOSError
from .defaults import GATE_SAMPLES, N_SAMPLES, REGION_MAX_ITERS

EXIT_NOT_VERIFIED = 1
EXIT_ERROR = 2
EXIT_INTERRUPTED = 130
SIM_GRID = 9        # simulated initial states per axis of a "simulate" slice (Fig. 7b)
DEBUG_ENV = "CONTACTSOS_DEBUG"


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _say(text) -> None:
    """One line on stderr."""
    print(_one_line(text), file=sys.stderr, flush=True)


# --------------------------------------------------------------- argument types
def _number(text, kind, want):
    try:
        value = kind(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"{text!r} is not {want}") from None
    if kind is float and not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not {want}")
    return value


def _ranged(name, kind, low, strict: bool, want: str):
    """An argparse type `name`: a finite `kind` (int or float) ≥ low (> low when `strict`;
    no bound for low None)."""
    def parse(text):
        value = _number(text, kind, want)
        if low is not None and (value <= low if strict else value < low):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        return value
    parse.__name__ = name
    return parse


positive_int = _ranged("positive_int", int, 1, False, "an integer ≥ 1")
nonnegative_int = _ranged("nonnegative_int", int, 0, False, "an integer ≥ 0")
finite_float = _ranged("finite_float", float, None, False, "a finite number")
positive_float = _ranged("positive_float", float, 0.0, True, "a finite number > 0")
nonnegative_float = _ranged("nonnegative_float", float, 0.0, False, "a finite number ≥ 0")


class _Parser(argparse.ArgumentParser):
    """argparse with its errors on one line: "contactsos: error: <command>: <message>"."""

    def error(self, message):
        command = self.prog.removeprefix("contactsos").strip()
        where = f"{command}: " if command else ""
        self.exit(EXIT_ERROR, f"contactsos: error: {where}{_one_line(message)} (see "
                              f"`{self.prog} --help`)\n")


# ------------------------------------------------------------------ outputs
def _writable_dir(path, flag="--out") -> str:
    """Create the folder `path` and prove it writable (a temporary file created and
    deleted), before any work: ContactSOSError naming `flag` otherwise."""
    try:
        os.makedirs(path, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".contactsos-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ContactSOSError(f"{flag} {path}: cannot write there ({exc.strerror or exc}); "
                              "choose a folder you can write") from None
    return path


def _writable_file(path, flag) -> str:
    """`path` can be written as a file: not a folder, in a writable (created) folder."""
    if os.path.isdir(path):
        raise ContactSOSError(f"{flag} {path} is a folder; give a file name")
    _writable_dir(os.path.dirname(os.path.abspath(path)), flag)
    return path


def _check_outputs(args) -> None:
    """Every place the command will write, checked before it runs (no solve is wasted on an
    output that cannot be written)."""
    if getattr(args, "out", None):
        _writable_dir(args.out, "--out")
    for attr, flag in (("json", "--json"), ("checkpoint", "--checkpoint")):
        if getattr(args, attr, None):
            _writable_file(getattr(args, attr), flag)


class _PipeSafe:
    """sys.stdout that survives its reader going away (`contactsos list | head -1`): on a
    BrokenPipeError the stream is pointed at os.devnull and the command goes on, so it still
    finishes its work, writes its files and returns its real exit code."""

    def __init__(self, stream):
        self._stream = stream
        self.diverted = False

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._divert()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._divert()

    def _divert(self):
        self.diverted = True
        try:
            fd = self._stream.fileno()
        except (AttributeError, OSError, ValueError):
            fd = None
        if fd is not None:       # the stream's own buffer then drains into os.devnull
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, fd)
            os.close(devnull)
        else:
            self._stream = open(os.devnull, "w", encoding="utf-8")

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _examples():
    from .examples import EXAMPLES
    return EXAMPLES


def _system(args):
    """The model of a command: the example named, or `--model SPEC`'s factory, built with
    --param NAME=VALUE overrides (`_factory`)."""
    factory, label = _factory(args)
    known = list(inspect.signature(factory).parameters)
    kwargs = {}
    for item in args.param or ():
        key, sep, value = item.partition("=")
        if not sep or key not in known:
            raise ContactSOSError(f"--param {item!r}: give NAME=VALUE with NAME one of "
                                  f"{label}'s parameters {known}")
        try:
            kwargs[key] = float(value)
        except ValueError:
            raise ContactSOSError(f"--param {item!r}: {value!r} is not a number") from None
    from .model import ContactSystem
    system = factory(**kwargs)
    if not isinstance(system, ContactSystem):
        raise ContactSOSError(f"{label} returned {type(system).__name__}, not a ContactSystem")
    return system


def _factory(args):
    """(factory, label) for the example `args.example` or `args.model`."""
    from .factories import resolve_factory
    model, example = getattr(args, "model", None), getattr(args, "example", None)
    if model and example:
        raise ContactSOSError(f"give an example name or --model, not both ({example!r} "
                              f"and --model {model!r})")
    if model:
        if ":" not in model:
            raise ContactSOSError(f"--model {model!r}: give FILE.py:factory or "
                                  "package.module:factory (the function that builds the "
                                  "system)")
        return resolve_factory(model)
    if not example:
        raise ContactSOSError("name an example (`contactsos list`) or give --model "
                              "FILE.py:factory or package.module:factory")
    return resolve_factory(example)


def _example_name(args):
    """The built-in example a command runs on (None for --model): its tables (unsafe sets,
    initial controllers, slices) apply only then."""
    return None if getattr(args, "model", None) else args.example


GATE_INTERRUPTED = "the trust gate was interrupted (Ctrl-C): not checked"


def _gate(result):
    """The trust gate on a verified, finished result (`trust.validate`: every identity in
    the state's own units, GATE_SAMPLES per condition, no exact step), printed; None for a
    result that is not verified or was interrupted. A gate that is interrupted or fails
    to run refuses (GATE_INTERRUPTED, or its error), so the result is still saved."""
    if not result.verified or _interrupted(result):
        return None
    from .trust import Validation, validate
    try:
        validation = validate(result, n_samples=GATE_SAMPLES, exact=False)
    except (KeyboardInterrupt, ContactSOSError) as exc:
        reason = (GATE_INTERRUPTED if isinstance(exc, KeyboardInterrupt)
                  else f"the trust gate refused it: {str(exc).splitlines()[0]}")
        validation = Validation(False, False, reason, (), None, 0.0, "result")
    print(f"  trust gate: {'VERIFIED' if validation.verified else 'NOT VERIFIED'} — "
          f"{validation.reason}")
    if validation.verified and result.decay is not None:
        print(f"  converges: V ≤ e^(−{result.decay!r} t) V(0) on the certified set")
    return validation


def _print_result(result, out_dir, stem):
    """Print the result and the gate's verdict on it (`_gate`); with `out_dir`, save both
    (`_save_guarded`). Returns (the path written or None, the gate's Validation or None)."""
    print(f"{result.system.name}: {'VERIFIED' if result.verified else 'NOT VERIFIED'} "
          f"— {result.reason}")
    st = result.stats
    if st:
        print(f"  solver {st.get('solver')} ({st.get('raw')}); SDP: "
              f"{st.get('psd_blocks') and len(st['psd_blocks'])} "
              f"PSD blocks, largest {st.get('largest_block')}, {st.get('decision_variables')} "
              f"variables, {st.get('equality_rows')} equality rows; build "
              f"{st.get('build_seconds', 0):.2f} s, solve {st.get('solve_seconds', 0):.2f} s")
    if result.rho is not None:
        print(f"  rho = {result.rho:.6g}, bracket {result.bracket}")
    for row in result.report():
        flag = "ok " if row.get("sos_passed", True) and row.get("sample_passed", True) else "FAIL"
        print(f"  [{flag}] {row['condition']}: margin {row.get('margin', float('nan')):.3g}, "
              f"residual {row.get('residual', float('nan')):.2g}, worst sample "
              f"{row.get('worst_sample', float('nan')):.3g} over {row.get('samples', 0)}")
    validation = _gate(result)
    if out_dir:
        return _save_guarded(result, os.path.join(out_dir, f"{stem}.json"),
                             validation), validation
    return None, validation


def _save_guarded(result, path, validation=None) -> str:
    """Save `result` (with the gate's `validation`) at `path` unless a stronger certificate
    is there (`certificate.save_guarded`); print where it went. Returns the path written."""
    from .certificate import save_guarded
    target, reason = save_guarded(result, path, validation)
    if reason is None:
        print(f"  wrote {target}")
    else:
        print(f"  kept {path}: {reason}; wrote the new result to {target}")
    return target


def _figure_path(saved, out_dir, name) -> str:
    """A figure beside the saved certificate: <name>.new.png when the certificate went to
    <stem>.new.json (the kept certificate's figure is not replaced either)."""
    path = os.path.join(out_dir, name)
    from .certificate import beside
    return beside(path) if saved and saved.endswith(".new.json") else path


def _exit_code(result, saved=None, validation=None) -> int:
    """0 verified (by the analysis and, given its `validation`, by the gate), 1 not
    verified; 130 with one line on stderr when interrupted (after what finished was
    saved)."""
    from .sos.solvers import Status
    if result.status is Status.INTERRUPTED:
        where = f"; what finished is saved in {saved}" if saved else ""
        _say(f"contactsos: interrupted (Ctrl-C){where}")
        return EXIT_INTERRUPTED
    if validation is not None and validation.reason == GATE_INTERRUPTED:
        _say(f"contactsos: interrupted (Ctrl-C) in the trust gate; the result is saved in "
             f"{saved} as not verified" if saved else "contactsos: interrupted (Ctrl-C)")
        return EXIT_INTERRUPTED
    gated = validation is None or validation.verified
    return 0 if result.verified and gated else EXIT_NOT_VERIFIED


def _interrupted(result) -> bool:
    from .sos.solvers import Status
    return result.status is Status.INTERRUPTED


def cmd_list(args):
    for name, fn in sorted(_examples().items()):
        doc = (fn.__module__ and sys.modules[fn.__module__].__doc__ or "").strip().splitlines()
        print(f"{name:16s} {doc[0] if doc else ''}")
    return 0


def cmd_verify_global(args):
    from .analysis import verify_global
    system = _system(args)
    V = None if args.V is None else args.V
    if V is not None and V != "energy":
        raise ContactSOSError("--V takes 'energy' on the command line; use the Python API "
                              "for other candidates")
    result = verify_global(system, V, degree=args.degree, solver=args.solver,
                           options=_options(args), progress=print)
    saved, gate = _print_result(result, args.out, f"{system.name}_global")
    return _exit_code(result, saved, gate)


def cmd_verify(args):
    from .analysis import verify_region
    system = _system(args)
    with _dask(args) as client:
        result = verify_region(system, degree=args.degree, method=args.method,
                               solver=args.solver, max_iters=args.max_iters,
                               options=_options(args), progress=print, client=client,
                               decay=args.decay,
                               **({} if args.eps is None else {"eps": args.eps}))
    if "shapes" in result.stats:
        print(f"  {result.stats['shapes']}")
    saved, gate = _print_result(result, args.out, system.name)
    if args.out and result.V is not None and not _interrupted(result):
        _save_figure(_example_name(args), result,
                     _figure_path(saved, args.out, system.name + "_slice.png"))
    return _exit_code(result, saved, gate)


def _dask(args):
    """The Dask client of --scheduler, or of a local cluster of --workers, or none."""
    from contextlib import nullcontext
    from .engine import engine
    if args.scheduler or args.workers:
        return engine(scheduler=args.scheduler, workers=args.workers)
    return nullcontext(None)


def _save_figure(example, result, path, controller=None):
    """The example's slices (`examples.SLICES`, else `plot.save_slice`); a slice marked
    "simulate" gets the initial states of its grid that converge (`simcheck`, Fig. 7b)."""
    from .examples import SLICES
    from .plot import save_slice, save_slices
    from .simcheck import empirical_region, overlay_region
    if example not in SLICES:
        print(f"  wrote {save_slice(result, path)}")
        return
    slices, overlays = SLICES[example](result.system), []
    for spec in slices:
        region = None
        if spec.get("simulate"):
            region = empirical_region(result.system, spec["axes"], spec.get("fixed"),
                                      grid=SIM_GRID, controller=controller, progress=print)
        overlays.append(None if region is None else
                        (lambda ax, region=region: overlay_region(region, ax)))
    print(f"  wrote {save_slices(result, path, slices, overlays)}")


def cmd_design(args):
    from .analysis import design_controller
    from .examples import INITIAL_CONTROLLERS
    system = _system(args)
    if not system.u:
        raise ContactSOSError(f"{system.name!r} has no inputs (B) to design a controller for; "
                              f"examples with inputs: {sorted(INITIAL_CONTROLLERS)}")
    initial = INITIAL_CONTROLLERS.get(_example_name(args), lambda s: None)(system)
    result = design_controller(system, u_degree=args.u_degree, V_degree=args.V_degree,
                               controller=initial, tol=args.tol, max_iters=args.max_iters,
                               solver=args.solver, checkpoint=args.checkpoint,
                               n_samples=args.samples, iterate_samples=max(1, args.samples // 10),
                               structure=args.structure, options=_options(args),
                               progress=print)
    saved, gate = _print_result(result, args.out, f"{system.name}_controller")
    if args.out and result.V is not None and not _interrupted(result):
        from .analysis.control import controller_function
        _save_figure(_example_name(args), result,
                     _figure_path(saved, args.out, system.name + "_controller_slice.png"),
                     controller_function(system, result.controller))
    return _exit_code(result, saved, gate)


def _print_report(report, json_path):
    """A check's or a simulation's summary on the terminal, and as JSON at --json."""
    print(report.summary())
    if json_path:
        with open(json_path, "w") as fh:
            json.dump(report.as_dict(), fh, indent=1, ensure_ascii=False)
        print(f"  wrote {json_path}")


def cmd_check(args):
    from .trust import check_file
    validation = check_file(args.file, n_samples=args.samples,
                            exact={"auto": None, "yes": True, "no": False}[args.exact],
                            system=_system(args) if args.model else None)
    _print_report(validation, args.json)
    if args.record_exact:
        _record_exact(args.file, validation)
    return 0 if validation.verified else EXIT_NOT_VERIFIED


def _record_exact(path, validation):
    """--record-exact: write the exact certificate found into the file (a stronger file: its
    proof is then about the V it carries), when it passed and the file lacks one."""
    from .certificate import load, record_exact
    if load(path).has_exact:
        print(f"  {path} already records its exact certificate")
    elif validation.verified and validation.exact is not None and validation.exact.passed:
        record_exact(path, validation)
        print(f"  recorded the exact certificate in {path}: `contactsos check` now proves "
              "it in exact arithmetic alone")
    else:
        print(f"  no exact certificate to record ({validation.reason})")


def cmd_report(args):
    from .report import write_report
    for path in write_report(args.file, args.out, n_samples=args.samples):
        print(f"wrote {path}")
    return 0


def cmd_demo(args):
    from .demo import run_demo
    return 0 if run_demo(args.out, progress=print, quartic=args.quartic) else EXIT_NOT_VERIFIED


def cmd_verify_safety(args):
    from .analysis import verify_safety
    from .factories import unsafe_sets_of
    system = _system(args)
    sets = unsafe_sets_of(args.model or args.example, system)
    if args.unsafe:
        wanted = [n.strip() for n in args.unsafe.split(",")]
        missing = [n for n in wanted if n not in sets]
        if missing:
            raise ContactSOSError(f"unknown unsafe sets {missing}; {system.name} has "
                                  f"{sorted(sets)}")
        sets = {n: sets[n] for n in wanted}
    outer = None
    if args.outer_energy is not None:
        if system.poly.energy is None or not args.outer_energy > 0:
            raise ContactSOSError(f"--outer-energy {args.outer_energy}: needs a level > 0 (J "
                                  f"above the rest) and an example with an energy")
        outer = (1.0 / args.outer_energy) * system.poly.energy
    result = verify_safety(system, sets, outer=outer, degree=args.degree,
                           quadratic_in_v=args.quadratic_in_v, solver=args.solver,
                           max_iters=args.max_iters, rho_max=args.rho_max,
                           options=_options(args), progress=print)
    saved, gate = _print_result(result, args.out, f"{system.name}_safety")
    if _interrupted(result):
        return _exit_code(result, saved, gate)
    st = result.stats
    print(f"  first contact of G_I(ρ) with each unsafe set: {st.get('first_contact')}"
          f"; tightest: {st.get('tightest')}; closest to V = 1 (sampled): {st.get('binding')}")
    if "energy_level" in st:
        print(f"  largest safe energy level E* = {st['energy_level']:.4g}; G_I(ρ) ⊆ {{E < E*}} "
              f"up to ρ = {st['energy_rho']:.4g}")
    if args.escape_bound:
        from .simcheck import escape_bound
        bound = escape_bound(system, sets, st["first_contact"][st["tightest"]], progress=print)
        print(bound.summary())
    if args.out and result.V is not None and _example_name(args) == "perching-glider":
        from .examples.perching_glider import figure5_slices
        from .plot import save_safety_slices
        path = _figure_path(saved, args.out, f"{system.name}_safety_fig5.png")
        save_safety_slices(result, path, figure5_slices(system), sets, st.get("energy_level"))
        print(f"  wrote {path}")
    return _exit_code(result, saved, gate)


def cmd_sweep(args):
    from .sweep import parse_range, sweep
    _factory(args)                        # one model named, and it exists
    model = args.model or args.example    # the workers resolve it again by name
    grid = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ContactSOSError(f"--param {item!r}: give NAME=a:b:n, NAME=a,b,c or "
                                  "NAME=VALUE")
        grid[key] = parse_range(value)
    if args.degree:
        grid["degree"] = sorted(set(args.degree))
    if not grid:
        raise ContactSOSError("sweep needs at least one --param NAME=a:b:n or --degree")
    fixed = {"max_iters": args.max_iters} if args.max_iters else {}
    result = sweep(model, grid, args.analysis, out=args.out, scheduler=args.scheduler,
                   workers=args.workers, progress=print, **fixed)
    print(result.summary())
    if result.figure:
        print(f"  wrote {result.figure}")
    if result.interrupted:
        _say("contactsos: interrupted (Ctrl-C); the finished points are saved")
        return EXIT_INTERRUPTED
    return 0 if result.rows and all(r.get("verified") for r in result.rows) else \
        EXIT_NOT_VERIFIED


def _initial_state(system, text):
    """--x0: 'name=value,...' over the names of q and v (others: the rest q₀, v = 0), or
    2n numbers (q, then v)."""
    import numpy as np
    items = [t for t in text.replace(" ", "").split(",") if t]
    coords = system.q + system.v
    values = dict(zip((x.get_name() for x in coords), [*system.q0, *np.zeros(system.n)]))
    try:
        if items and all("=" in t for t in items):
            for name, _, val in (t.partition("=") for t in items):
                if name not in values:
                    raise ContactSOSError(f"--x0: {name!r} is not a coordinate of "
                                          f"{system.name}; use {list(values)}")
                values[name] = float(val)
            state = np.array(list(values.values()))
        elif any("=" in t for t in items) or len(items) != 2 * system.n:
            raise ContactSOSError(f"--x0 takes name=value pairs over {list(values)} or "
                                  f"{2 * system.n} numbers (q, then v); got {text!r}")
        else:
            state = np.array([float(t) for t in items])
    except ValueError:
        raise ContactSOSError(f"--x0: {text!r} holds a value that is not a number") from None
    if not np.all(np.isfinite(state)):
        raise ContactSOSError(f"--x0: {text!r} holds a value that is not finite (nan or inf)")
    return state[:system.n], state[system.n:]


def _progress_bar(label):
    def show(k, n):
        done = int(30 * k / n)
        print(f"\r{label} [{'#' * done}{'.' * (30 - done)}] {100 * k // n:3d}%",
              end="\n" if k >= n else "", file=sys.stderr, flush=True)
    return show


def cmd_simulate(args):
    from .certificate import load
    from .simcheck import certificate_result, plot_trajectory
    from .simulation import StopReason, compile_function, simulate
    cert = load(args.certificate) if args.certificate else None
    if cert is not None and not args.example and not args.model:
        system = cert.system()                 # the model the certificate embeds
    else:
        system = _system(args)
    q0, v0 = _initial_state(system, args.x0)
    gaps = system.gaps(q0)
    if gaps.size and gaps.min() < -1e-9:
        lowest = system.contact_names[int(gaps.argmin())]
        raise ContactSOSError(f"--x0 penetrates: φ({lowest}) = {gaps.min():.3g} < 0; raise "
                              f"the body (the rest is q = {system.q0.round(6).tolist()})")
    traj = simulate(system, q0, v0, args.T, dt=args.dt, progress=_progress_bar("simulate"))
    series = {}
    if system.energy is not None:
        energy = compile_function(system, system.energy)
        series["energy above the rest"] = energy(traj.q, traj.v) - energy(system.q0)
    if cert is not None:
        result = certificate_result(system, load(args.certificate, system))
        series["V (certificate)"] = result.value(traj.q, traj.v)
    print(f"{system.name}: {traj.status.value} — {traj.message}; final q = "
          f"{traj.q[-1].round(6).tolist()}, v = {traj.v[-1].round(6).tolist()}")
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, f"{system.name}_trajectory.png")
    plot_trajectory(system, traj, series, path)
    print(f"  wrote {path}")
    return EXIT_NOT_VERIFIED if traj.status is StopReason.STEP_FAILED else 0


def cmd_validate_sim(args):
    from .certificate import load
    from .simcheck import validate_by_simulation
    data = load(args.file)
    system = _system(args) if args.model else data.system()
    data = load(args.file, system)
    report = validate_by_simulation(
        system, data, n=args.n, T=args.T, seed=args.seed, workers=args.workers, dt=args.dt,
        tol=args.tol, level=args.level, client=args.scheduler,
        progress=lambda line: print(line, file=sys.stderr, flush=True))
    _print_report(report, args.json)
    if report.interrupted:
        _say("contactsos: interrupted (Ctrl-C); the summary above covers the trajectories "
             "that finished")
        return EXIT_INTERRUPTED
    return 0 if report.passed else EXIT_NOT_VERIFIED


def _example_arguments(parser, help=None, analysis=True):
    """The example's name or --model, their --param overrides (`_system`); for an
    analysis, the size guard --max-block and --sparsity."""
    parser.add_argument("example", nargs="?", default=None,
                        help=help or "a built-in example (`contactsos list`)")
    _model_arguments(parser)
    if analysis:
        parser.add_argument("--max-block", type=positive_int, default=None, metavar="N",
                            help="refuse a program whose predicted largest Gram block is wider "
                                 "(default 150; sizes are printed when it is refused)")
        parser.add_argument("--sparsity", choices=("dense", "block", "chordal"),
                            default="dense",
                            help="term sparsity: Gram blocks per component (block) or clique "
                                 "(chordal) of each multiplier's term-sparsity graph, a "
                                 "restriction that may lose ρ (default dense)")


def _model_arguments(parser, required_note=""):
    parser.add_argument("--model", default=None, metavar="FILE.py:factory",
                        help="a model of one's own: FILE.py:factory or package.module:factory, "
                             "a function returning a ContactSystem" + required_note)
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a parameter of the example or factory, e.g. mu=0.1 (repeatable)")


def _options(args):
    """CompileOptions from --max-block and --sparsity (None: the defaults)."""
    from .sos import CompileOptions
    given = {} if args.max_block is None else {"max_block": args.max_block}
    if args.sparsity != "dense":
        given["sparsity"] = args.sparsity
    return CompileOptions(**given) if given else None


def build_parser() -> argparse.ArgumentParser:
    from .analysis.control import STRUCTURES
    from .sos.solvers import SOLVERS
    p = _Parser(prog="contactsos", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the example systems").set_defaults(fn=cmd_list)
    g = sub.add_parser("verify-global", help="program (30): global Lyapunov certificate")
    _example_arguments(g)
    g.add_argument("--V", default=None, help="'energy' to check the total energy")
    g.add_argument("--degree", type=positive_int, default=2, help="degree of the searched V")
    g.add_argument("--solver", default="clarabel", choices=sorted(SOLVERS))
    g.add_argument("--out", default=None, help="folder for the JSON certificate")
    g.set_defaults(fn=cmd_verify_global)
    r = sub.add_parser("verify", help="program (33): regional certificate")
    _example_arguments(r)
    r.add_argument("--degree", type=positive_int, default=2)
    r.add_argument("--method", default="bisection", choices=["bisection", "alternation"])
    r.add_argument("--solver", default="clarabel", choices=sorted(SOLVERS))
    r.add_argument("--max-iters", type=positive_int, default=REGION_MAX_ITERS,
                   help="bisection steps or alternation iterations (verify_region's default)")
    r.add_argument("--workers", type=positive_int, default=None,
                   help="try this many ρ per bisection round on local Dask workers "
                        "(default: one at a time, here)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="try ρ on the workers of an existing Dask scheduler")
    r.add_argument("--decay", type=positive_float, default=None, metavar="RATE",
                   help="prove convergence to the rest too: −dV/dt ≥ RATE·V along the "
                        "continuous dynamics, so V ≤ e^(−RATE t) V(0) (bisection only)")
    r.add_argument("--eps", type=positive_float, default=None,
                   help="positivity margin: V ≥ eps‖x‖² on G_O (default: verify_region's); "
                        "a verdict needs it ≥ EPS_MIN (1e-6) of V's largest coefficient")
    r.add_argument("--out", default=None)
    r.set_defaults(fn=cmd_verify)
    ds = sub.add_parser("design", help="Algorithm 1: a feedback law and its certificate")
    _example_arguments(ds, "an example with inputs (wall-pendulum, balancing-robot)")
    ds.add_argument("--u-degree", type=positive_int, default=3)
    ds.add_argument("--V-degree", type=positive_int, default=4)
    ds.add_argument("--tol", type=nonnegative_float, default=0.01,
                    help="stop when Trace G_I falls by less than this fraction")
    ds.add_argument("--max-iters", type=positive_int, default=50)
    ds.add_argument("--structure", default="general", choices=sorted(STRUCTURES),
                    help="mechanical: V = V0(q) + r(q)'v + v'Pv, u = u0(q) + K(q)v, multiplier "
                         "velocity degrees held to their condition's (fast when H is constant)")
    ds.add_argument("--solver", default="clarabel", choices=sorted(SOLVERS))
    ds.add_argument("--checkpoint", default=None,
                    help="JSON written after every iteration; resumes when it exists")
    ds.add_argument("--samples", type=positive_int, default=N_SAMPLES,
                    help="admissible samples per condition behind the certificate")
    ds.add_argument("--out", default=None)
    ds.set_defaults(fn=cmd_design)
    c = sub.add_parser("check", help="re-validate a certificate file (no solver run)")
    c.add_argument("file")
    c.add_argument("--samples", type=positive_int, default=N_SAMPLES,
                   help="admissible samples per condition")
    c.add_argument("--exact", default="auto", choices=["auto", "yes", "no"],
                   help="exact rational certificate: where Löfberg's test fails (auto)")
    c.add_argument("--json", default=None, help="also write the report as JSON here")
    _model_arguments(c, " (default: the example the file names, else the model it embeds)")
    c.add_argument("--record-exact", action="store_true",
                   help="write the exact certificate found (rational Gram matrices, and the "
                        "exact V when the proof moved V) into the file")
    c.set_defaults(fn=cmd_check)
    rp = sub.add_parser("report", help="slice figures and a one-page Markdown summary")
    rp.add_argument("file")
    rp.add_argument("--out", default="out")
    rp.add_argument("--samples", type=positive_int, default=N_SAMPLES)
    rp.set_defaults(fn=cmd_report)
    d = sub.add_parser("demo", help="the flagship job: bean bag and rimless wheel")
    d.add_argument("--out", default="out")
    d.add_argument("--quartic", action="store_true",
                   help="also the quartic-V alternation on the rimless wheel (minutes)")
    d.set_defaults(fn=cmd_demo)
    sf = sub.add_parser("verify-safety", help="program (34): safe set of initial states")
    _example_arguments(sf, "an example with unsafe sets (perching-glider)")
    sf.add_argument("--degree", type=positive_int, default=3,
                    help="degree of V (3: the glider's energy)")
    sf.add_argument("--quadratic-in-v", action=argparse.BooleanOptionalAction, default=True,
                    help="search V = V0(q) + v'P(q)v only, the energy's structure (default; "
                         "the glider's general cubic is ill-conditioned)")
    sf.add_argument("--unsafe", default=None,
                    help="comma-separated names of the example's unsafe sets (default all; the "
                         "glider's 'foot force' is proved through its 64 half-plane pieces)")
    sf.add_argument("--outer-energy", type=finite_float, default=None, metavar="E_O",
                    help="G_O = {E ≤ E_O} (J above the rest) instead of the whole space: V̇ ≤ 0 "
                         "and V ≥ 1 on X_u are then needed only there (the glider's quartic "
                         "beats the energy this way)")
    sf.add_argument("--rho-max", type=finite_float, default=None,
                    help="the first ρ to try (default: the first-contact bound)")
    sf.add_argument("--escape-bound", action="store_true",
                    help="also simulate an upper bound on ρ: the least g_I of a start whose "
                         "trajectory reaches an unsafe set (simcheck.escape_bound)")
    sf.add_argument("--solver", default="clarabel", choices=sorted(SOLVERS))
    sf.add_argument("--max-iters", type=positive_int, default=10)
    sf.add_argument("--out", default=None)
    sf.set_defaults(fn=cmd_verify_safety)
    s = sub.add_parser("simulate", help="time-step an example, plot its trajectory")
    _example_arguments(s, analysis=False)
    s.add_argument("--x0", required=True,
                   help="initial state: name=value,... over q and v (others at rest), or "
                        "2n numbers (q, then v)")
    s.add_argument("--T", type=positive_float, default=3.0, help="horizon in seconds")
    s.add_argument("--dt", type=positive_float, default=1e-3)
    s.add_argument("--certificate", default=None,
                   help="a certificate file: also plot V (and, with no example or --model, "
                        "simulate the model it embeds)")
    s.add_argument("--out", default="out", help="folder for the trajectory PNG")
    s.set_defaults(fn=cmd_simulate)
    sw = sub.add_parser("sweep", help="one analysis over a grid of parameters, on Dask")
    sw.add_argument("example", nargs="?", default=None,
                    help="a built-in example (`contactsos list`)")
    sw.add_argument("--model", default=None, metavar="FILE.py:factory",
                    help="a model of one's own: FILE.py:factory or package.module:factory")
    sw.add_argument("--param", action="append", default=[], metavar="NAME=a:b:n",
                    help="a swept parameter: a:b:n (n values), a,b,c or one value "
                         "(repeatable; an analysis keyword such as max_iters too)")
    sw.add_argument("--degree", type=positive_int, action="append", default=[],
                    help="a degree of V to sweep (repeatable)")
    sw.add_argument("--analysis", default="verify",
                    choices=["verify", "verify-global", "verify-safety", "design"],
                    help="verify-safety: the example's unsafe sets, or unsafe_sets(system) "
                         "beside --model's factory")
    sw.add_argument("--max-iters", type=positive_int, default=None,
                    help="the analysis's max_iters at every point")
    sw.add_argument("--workers", type=positive_int, default=None,
                    help="local Dask workers (default: one per core)")
    sw.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786")
    sw.add_argument("--out", required=True, help="folder for the certificates, CSV, figure")
    sw.set_defaults(fn=cmd_sweep)
    vs = sub.add_parser("validate-sim", help="check a certificate file by simulation")
    vs.add_argument("file")
    vs.add_argument("--n", type=positive_int, default=1000, help="trajectories")
    vs.add_argument("--T", type=positive_float, default=3.0, help="horizon in seconds")
    vs.add_argument("--dt", type=positive_float, default=1e-3)
    vs.add_argument("--tol", type=positive_float, default=1e-3,
                    help="integration tolerance on V")
    vs.add_argument("--level", type=positive_float, default=None,
                    help="sublevel set {V ≤ level} for a global certificate (default 1)")
    vs.add_argument("--seed", type=nonnegative_int, default=0)
    vs.add_argument("--workers", type=positive_int, default=2,
                    help="forked processes simulating batches")
    vs.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="simulate the batches on an existing Dask scheduler's workers")
    vs.add_argument("--json", default=None, help="also write the report as JSON")
    _model_arguments(vs, " (default: the example the file names, else the model it embeds)")
    vs.set_defaults(fn=cmd_validate_sim)
    return p


def main(argv=None) -> int:
    """Run one command; returns its exit status (module docstring). Nothing escapes as a
    traceback: bad input is one line "contactsos: error: ...", an unexpected exception one
    line "contactsos: internal error: ..." (the traceback with CONTACTSOS_DEBUG=1), both
    exit 2; Ctrl-C exits 130. stdout may close early (`| head`): the command goes on."""
    stdout = sys.stdout
    sys.stdout = _PipeSafe(stdout)
    try:
        return _run(argv)
    finally:
        try:
            sys.stdout.flush()
        except (OSError, ValueError):
            pass
        sys.stdout = stdout


def _run(argv) -> int:
    debug = bool(os.environ.get(DEBUG_ENV))
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:            # argparse: --help (0) or a usage error (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None
                                                           else EXIT_ERROR)
    except KeyboardInterrupt:
        _say("contactsos: interrupted (Ctrl-C); nothing was run")
        return EXIT_INTERRUPTED
    try:
        _check_outputs(args)
        return args.fn(args)
    except KeyboardInterrupt:
        _say("contactsos: interrupted (Ctrl-C) before a result was ready; nothing was saved")
        return EXIT_INTERRUPTED
    except (ContactSOSError, ValueError) as exc:
        if debug:
            traceback.print_exc()
        _say(f"contactsos: error: {exc}")
        return EXIT_ERROR
    except Exception as exc:
        if debug:
            traceback.print_exc()
        _say(f"contactsos: internal error: {type(exc).__name__}: {exc} (set {DEBUG_ENV}=1 "
             "for the traceback)")
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
