"""Parameter sweeps on Dask: how a certificate changes with the robot (issue 21).

A grid over a model factory's keyword arguments (friction, mass, geometry, gains) and the
analysis's own (the degree of V, ...) is one program per point. Each point is a Dask task
that builds the model, runs the analysis and writes its certificate file — which embeds
the model, so every file re-checks on its own (`contactsos check`). Points are
independent: a failing one is reported with its error and the others go on; a point whose
file exists and passes the check is not recomputed (resume); Ctrl-C keeps every finished
point. The table (CSV, one row per point) and a figure (ρ, or Trace G_I, against the first
swept parameter) are written beside the files.

The engine is `dask.distributed` (`engine.engine`): by default a `LocalCluster` of one
single-threaded worker per core; `client=` or a scheduler address uses an existing cluster.
A script that calls `sweep` on a local cluster runs it under `if __name__ == "__main__":`.

    from contactsos.sweep import sweep
    if __name__ == "__main__":
        sweep("rimless-wheel", {"mu": [0.1, 0.5, 1.0], "degree": [2, 4]}, out="sweep")"""

from __future__ import annotations

import csv
import itertools
import math
import os
import re
import time
from dataclasses import dataclass, field

from .engine import completed, engine, tune_worker, workers_of
from .errors import ContactSOSError, ModelError
from .factories import factory_parameters, resolve_factory, unsafe_sets_of

__all__ = ["sweep", "Sweep", "grid_points", "parse_range", "ANALYSES"]

ANALYSES = {"verify-global": "verify_global", "verify": "verify_region",
            "verify-safety": "verify_safety", "design": "design_controller"}
KINDS = {"verify-global": "global", "verify": "region", "verify-safety": "safety",
         "design": "control"}                   # the certificate kind each analysis writes
RESUME_SAMPLES = 1000        # the check a reused file passes (per condition)
COLUMNS = ("verified", "rho", "trace_GI", "largest_block", "seconds", "file", "error")


@dataclass(frozen=True)
class Sweep:
    """The finished points (`rows`, one dict each: the point's values, then COLUMNS, and
    `reused` for a file kept from an earlier run), where the table and figure went, and
    whether Ctrl-C stopped it."""
    rows: tuple
    table: str
    figure: str | None
    interrupted: bool = False
    names: tuple = field(default=())

    def summary(self) -> str:
        ok = sum(1 for r in self.rows if r.get("verified"))
        failed = [r for r in self.rows if r.get("error")]
        head = (f"sweep: {len(self.rows)} points, {ok} verified, {len(failed)} failed"
                + (" (interrupted)" if self.interrupted else "") + f"; table {self.table}")
        return "\n".join([head] + [f"  {_label(r, self.names)}: {r['error']}" for r in failed])


# ------------------------------------------------------------------ the grid
def parse_range(text: str) -> list[float]:
    """"a:b:n" (n values from a to b), "a,b,c" or one number → the values."""
    try:
        if text.count(":") == 2:
            a, b, n = text.split(":")
            n = int(n)
            if n < 1:
                raise ValueError
            return [float(a)] if n == 1 else [float(a) + (float(b) - float(a)) * k / (n - 1)
                                              for k in range(n)]
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ModelError(f"{text!r} is not a range: give a:b:n (n ≥ 1 values from a to b), "
                         "a,b,c or one number") from None
    if not values:
        raise ModelError(f"{text!r} is an empty range")
    return values


def grid_points(grid) -> list[dict]:
    """{name: [values]} → every combination (the first name varies slowest), or a list of
    {name: value} points as given."""
    if isinstance(grid, dict):
        for name, values in grid.items():
            if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or \
                    not len(values):
                raise ModelError(f"sweep: {name!r} needs a non-empty list of values, got "
                                 f"{values!r}")
        names = list(grid)
        return [dict(zip(names, combo)) for combo in itertools.product(*grid.values())]
    points = [dict(p) for p in grid]
    if not points:
        raise ModelError("sweep: the grid has no points")
    return points


def _split(point: dict, factory, analysis: str) -> tuple[dict, dict]:
    """(the factory's keyword arguments, the analysis's) of one point; ModelError for a
    name that is neither."""
    import inspect

    from . import analysis as an
    fn = getattr(an, ANALYSES[analysis])
    model_names = set(factory_parameters(factory))
    analysis_names = set(inspect.signature(fn).parameters) - {"system", "unsafe"}
    unknown = sorted(set(point) - model_names - analysis_names)
    if unknown:
        raise ModelError(f"sweep: unknown parameter {unknown}; the model takes "
                         f"{sorted(model_names)}, {analysis} takes {sorted(analysis_names)}")
    return ({k: v for k, v in point.items() if k in model_names},
            {k: v for k, v in point.items() if k not in model_names})


def _setting(name, value) -> str:
    return f"{name}={value:.6g}" if isinstance(value, float) else f"{name}={value}"


def _stem(label: str, analysis: str, point: dict) -> str:
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", os.path.basename(label.split(":")[-1]))
    name = f"{name}_{analysis}"
    parts = [_setting(k, v) for k, v in point.items()]
    return "_".join([name] + [re.sub(r"[^A-Za-z0-9_.=+-]+", "-", p) for p in parts])


def _label(row: dict, names) -> str:
    return ", ".join(_setting(k, row[k]) for k in names if k in row)


# ------------------------------------------------------------------ one point
def run_point(model, point: dict, analysis: str, fixed: dict, path: str) -> dict:
    """Build, analyse, save (never over a stronger file): the row of one point. Runs on a
    worker; an error is the row's, not the sweep's."""
    from . import analysis as an
    from .certificate import save_guarded
    tune_worker()
    t0 = time.perf_counter()
    row = dict(point, verified=False, rho=None, trace_GI=None, largest_block=None,
               seconds=None, file=None, error=None, reused=False)
    try:
        factory, _ = resolve_factory(model)
        params, options = _split(point, factory, analysis)
        system = factory(**params)
        given = (system, unsafe_sets_of(model, system)) if analysis == "verify-safety" \
            else (system,)
        result = getattr(an, ANALYSES[analysis])(*given, **{**fixed, **options})
        saved, _ = save_guarded(result, path)
        row.update(verified=bool(result.verified), rho=result.rho,
                   trace_GI=result.stats.get("trace_GI"),
                   largest_block=result.stats.get("largest_block"), file=saved)
    except Exception as exc:        # a failing point is reported, the others go on
        row["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())[:300]}"
    row["seconds"] = time.perf_counter() - t0
    return row


def _reused(path: str, point: dict, factory, analysis: str) -> dict | None:
    """The row of a file from an earlier run, else None: kept only when it is a certificate
    of this analysis's kind about this point's model (the factory's, rebuilt here) and
    passes the check."""
    from .certificate import load
    from .trust import check_file
    if not os.path.exists(path):
        return None
    try:
        system = factory(**_split(point, factory, analysis)[0])
        cert = load(path, system)
        if cert["kind"] != KINDS[analysis]:
            return None
        validation = check_file(path, n_samples=RESUME_SAMPLES, system=system)
    except ContactSOSError:
        return None
    if not validation.verified:
        return None
    stats = cert.section("stats")
    return dict(point, verified=True, rho=validation.rho, trace_GI=stats.get("trace_GI"),
                largest_block=stats.get("largest_block"), seconds=0.0, file=path,
                error=None, reused=True)


def sweep(model, grid, analysis: str = "verify", *, out: str, client=None,
          scheduler: str | None = None, workers: int | None = None, progress=None,
          **fixed) -> Sweep:
    """Run `analysis` (a key of ANALYSES) at every point of `grid` on
    Dask (module docstring). model: an example name, "FILE.py:factory" or a module-level
    function (workers import it anew). fixed: keyword arguments of the analysis at every
    point (a point's own values win)."""
    if analysis not in ANALYSES:
        raise ModelError(f"sweep: analysis {analysis!r}; choose one of {sorted(ANALYSES)}")
    factory, label = resolve_factory(model)
    points = grid_points(grid)
    for point in points:
        _split(point, factory, analysis)           # every name checked before any work
    if analysis == "verify-safety":                # and the unsafe sets exist
        unsafe_sets_of(model, factory(**_split(points[0], factory, analysis)[0]))
    os.makedirs(out, exist_ok=True)
    say = progress or (lambda *_: None)
    names = tuple(dict.fromkeys(k for p in points for k in p))
    paths = [os.path.join(out, _stem(label, analysis, p) + ".json") for p in points]
    rows, todo = [], []
    for point, path in zip(points, paths):
        kept = _reused(path, point, factory, analysis)
        if kept is not None:
            rows.append(kept)
            say(f"sweep: {os.path.basename(path)} kept (its file passes the check)")
        else:
            todo.append((point, path))
    interrupted = False
    if todo:
        if fixed.get("solver", "clarabel") == "clarabel":
            fixed.setdefault("solver_options", {"max_threads": 1})   # one thread per worker
        interrupted = _run(model, analysis, fixed, todo, rows, client, scheduler, workers,
                           say, names)
    rows.sort(key=lambda r: paths.index(r["file"]) if r.get("file") in paths else len(paths))
    table = _write_table(rows, names, os.path.join(out, "sweep.csv"))
    figure = _write_figure(rows, names, analysis, os.path.join(out, "sweep.png"))
    return Sweep(tuple(rows), table, figure, interrupted, names)


def _run(model, analysis, fixed, todo, rows, client, scheduler, workers, say,
         names) -> bool:
    """Submit every point, collect rows as they finish; True when Ctrl-C stopped it."""
    with engine(client, scheduler, workers) as dask_client:
        workers_of(dask_client)                    # a cluster without workers would wait
        futures = [dask_client.submit(run_point, model, point, analysis, fixed, path,
                                      pure=False) for point, path in todo]
        try:
            for k, row in enumerate(completed(futures), 1):
                rows.append(row)
                what = (f"error: {row['error']}" if row["error"] else
                        f"{'verified' if row['verified'] else 'not verified'}"
                        + (f", rho = {row['rho']:.5g}" if row["rho"] is not None else ""))
                say(f"sweep {k}/{len(todo)}: {_label(row, names)} {what} "
                    f"({row['seconds']:.1f} s)")
        except KeyboardInterrupt:
            say("sweep: interrupted; the finished points are kept")
            return True
    return False


def _write_table(rows, names, path) -> str:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(names) + list(COLUMNS) + ["reused"],
                                extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow(row)
    return path


def _write_figure(rows, names, analysis, path) -> str | None:
    """ρ (Trace G_I for a design) against the first swept name, one line per combination
    of the others; filled markers verified, hollow not."""
    key = "trace_GI" if analysis == "design" else "rho"
    usable = [r for r in rows if isinstance(r.get(names[0]), (int, float))
              and r.get(key) is not None and math.isfinite(r[key])] if names else []
    if not usable:
        return None
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    others = names[1:]
    for combo in sorted({tuple(r.get(k) for k in others) for r in usable}, key=str):
        series = sorted((r for r in usable if tuple(r.get(k) for k in others) == combo),
                        key=lambda r: r[names[0]])
        xs, ys = [r[names[0]] for r in series], [r[key] for r in series]
        line, = ax.plot(xs, ys, "-", label=", ".join(f"{k} = {v}" for k, v in
                                                      zip(others, combo)) or None)
        for r in series:
            ax.plot(r[names[0]], r[key], "o", color=line.get_color(),
                    markerfacecolor=line.get_color() if r["verified"] else "none")
    ax.set_xlabel(names[0])
    ax.set_ylabel("Trace G_I" if key == "trace_GI" else "ρ (verified: filled)")
    if others:
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
