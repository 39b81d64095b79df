"""The flagship job (`make demo`): bean bag (global, §V-A), rimless wheel (regional, §V-B:
bisection and alternation) and perching glider (safety (34) from the nose strike and the
foot-force overload, §V-C, an energy-degree V, and a simulated upper bound on its ρ), with
JSON certificates, slice figures and a Markdown report under `out/`. `quartic=True` adds the
quartic-V alternation started from the quadratic one's certificate."""

from __future__ import annotations

import math
import os
import time

from .analysis import verify_global, verify_region, verify_safety
from .analysis.metrics import region_metrics
from .certificate import save_guarded
from .examples import bean_bag, perching_glider, rimless_wheel
from .examples.perching_glider import figure5_slices, unsafe_sets
from .plot import save_safety_slices, save_slice
from .simcheck import escape_bound
from .trust import validate


def _region_row(label, r, E_star):
    m = region_metrics(r) if r.verified else {}
    return ("rimless wheel", label, r.verified, f"{r.rho:.4g}" if r.rho else "—",
            f"{m['trace_GI']:.3g}" if "trace_GI" in m else "—",
            f"{m['volume']:.3g}" if "volume" in m else "—",
            f"{m['max_energy'] / E_star:.3f}" if "max_energy" in m else "—",
            f"{m['volume_C']:.3g}" if "volume_C" in m else "—",
            f"{m['max_energy_C'] / E_star:.3f}" if "max_energy_C" in m else "—",
            r.stats.get("largest_block"), r.stats.get("total_seconds", 0.0))


def _save(r, path, progress, validation=None):
    """Save unless a stronger certificate is at `path` (`certificate.save_guarded`)."""
    target, kept = save_guarded(r, path, validation)
    if kept:
        progress(f"  kept {path}: {kept}; wrote this run's result to {target}")


def _save_proved(r, path, progress):
    """Save a verified result with its validation: when the exact step proves it, the file
    carries the exact certificate, and `contactsos check` re-proves it in ℚ alone."""
    validation = validate(r) if r.verified else None
    if validation is not None:
        progress(f"  validated: {'proved' if validation.proved else 'verified'} — "
                 f"{validation.reason}")
    _save(r, path, progress, validation)


def run_demo(out: str = "out", progress=print, quartic: bool = False) -> bool:
    """Run the three analyses of the module docstring in turn, writing their certificates and
    figures and then `out/report.md` (one table row per program, the glider's bounds below
    it); True when every program verified."""
    os.makedirs(out, exist_ok=True)
    t = time.perf_counter()
    rows = _bean_bag_rows(out, progress) + _rimless_wheel_rows(out, progress, quartic)
    glider_row, glider_note = _perching_glider(out, progress)
    rows.append(glider_row)
    _write_summary(os.path.join(out, "report.md"), rows, time.perf_counter() - t, glider_note)
    progress(f"wrote {out}/report.md")
    ok = True
    for row in rows:    # the third column of a row is its program's `verified`
        ok &= row[2]
    return ok


def _bean_bag_rows(out, progress) -> list[tuple]:
    """Global stability (30) of the bean bag with V = energy and with a quartic search, each
    saved with its validation."""
    rows = []
    bag = bean_bag()
    for label, kwargs in (("energy", {"V": "energy"}), ("quartic search", {"degree": 4})):
        r = verify_global(bag, **kwargs)
        progress(f"bean bag, {label}: {r.reason}")
        _save_proved(r, os.path.join(out, f"bean_bag_{label.split()[0]}.json"), progress)
        rows.append(("bean bag", f"global (30), {label}", r.verified, "—", "—", "—", "—",
                     "—", "—", r.stats.get("largest_block"),
                     r.stats.get("solve_seconds", 0.0)))
    return rows


def _rimless_wheel_rows(out, progress, quartic) -> list[tuple]:
    """The rimless wheel's region (33) by bisection and by alternation (and, with `quartic`,
    a quartic V started from the quadratic alternation's certificate), each saved, with a
    slice figure when verified; the bisection's file also carries its validation
    (`_save_proved`), the alternations' files do not."""
    wheel = rimless_wheel()
    p = wheel.parameters
    E_star = p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"]))
    runs = [("rimless_wheel", "region (33), quadratic V, bisection",
             dict(degree=2)),
            ("rimless_wheel_alternation", "region (33), quadratic V, alternation",
             dict(degree=2, method="alternation", max_iters=4))]
    if quartic:
        runs.append(("rimless_wheel_quartic",
                     "region (33), quartic V, alternation from the quadratic's",
                     dict(degree=4, method="alternation", max_iters=4, tol=1e-3)))
    rows, previous = [], None
    for stem, label, kwargs in runs:
        progress(f"rimless wheel, {label}")
        if kwargs.get("degree") == 4 and previous is not None and previous.verified:
            kwargs = dict(kwargs, initial=previous)
        r = verify_region(wheel, progress=progress, **kwargs)
        previous = r
        progress(f"  {r.reason}")
        if kwargs.get("method") == "alternation":
            _save(r, os.path.join(out, f"{stem}.json"), progress)
        else:
            _save_proved(r, os.path.join(out, f"{stem}.json"), progress)
        if r.verified:
            save_slice(r, os.path.join(out, f"{stem}_slice.png"))
        rows.append(_region_row(label, r, E_star))
    return rows


def _perching_glider(out, progress) -> tuple[tuple, str]:
    """Safety (34) of the perching glider from both failure modes with an energy-degree V,
    saved with its Fig. 5 slices when verified; its table row and the note on its bounds
    (`_glider_note`)."""
    glider = perching_glider()
    sets = unsafe_sets(glider)
    progress("perching glider, safety (34): nose strike and foot force, energy-degree V")
    r = verify_safety(glider, sets, degree=3, quadratic_in_v=True, max_iters=8,
                      progress=progress)
    progress(f"  {r.reason}")
    _save(r, os.path.join(out, "perching_glider_safety.json"), progress)
    if r.verified:
        save_safety_slices(r, os.path.join(out, "perching_glider_safety_fig5.png"),
                           figure5_slices(glider), sets, r.stats.get("energy_level"))
    row = ("perching glider", "safety (34), nose and foot force, energy-degree V",
           r.verified, f"{r.rho:.4g}" if r.rho else "—", "—", "—", "—", "—", "—",
           r.stats.get("largest_block"), r.stats.get("total_seconds", 0.0))
    return row, _glider_note(glider, sets, r, progress)


def _glider_note(glider, sets, r, progress) -> str:
    """The glider's bounds on ρ: where G_I(ρ) and the energy first meet each unsafe set (from
    the safety result `r`), and the simulated upper bound (`simcheck.escape_bound`, started
    at the tightest first contact) that no certificate of (34) can pass."""
    fc, levels = r.stats["first_contact"], r.stats.get("energy_levels", {})
    progress("perching glider: simulated upper bound on ρ (starts that reach an unsafe set)")
    escape = escape_bound(glider, sets, fc[r.stats["tightest"]], progress=progress)
    return (f"Glider: G_I(ρ) first meets the nose set at ρ = {fc['nose']:.3g} and the "
            f"foot-force set at {fc['foot force']:.3g}; the energy reaches them at "
            f"{levels.get('nose', float('nan')):.3g} J and "
            f"{levels.get('foot force', float('nan')):.3g} J above the rest, so V = "
            f"E/E_s (E_s = {r.stats.get('energy_level', float('nan')):.3g} J) would "
            f"verify ρ = {r.stats.get('energy_rho', float('nan')):.4g}. The foot-force "
            "set is proved through a cover by 64 half-planes in the force "
            "(docs/benchmarks.md). By simulation (simcheck.escape_bound), a start at "
            f"g_I = {escape.rho:.4g} reaches {escape.unsafe!r}: no certificate of (34) "
            f"verifies ρ beyond it. Figure: perching_glider_safety_fig5.png (Fig. 5: "
            "gray = unsafe sets, green = E = E_s).")


def _write_summary(path, rows, seconds, glider_note) -> None:
    """The Markdown report: the table of `rows`, the legend of its columns and figures, and
    the glider's note."""
    lines = ["# contactsos demo", "",
             "| system | program | verified | ρ | Trace G_I | G_I volume | G_I max E / E* | "
             "C volume | C max E / E* | largest Gram block | seconds |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    lines += ["| " + " | ".join([a, b, "yes" if c else "NO", *map(str, rest)]) + f" | {s:.2f} |"
              for a, b, c, *rest, s in rows]
    lines += ["", f"Total {seconds:.1f} s. E* = m g l (1 − cos α), the "
              "single-support equilibrium's energy above the rest. Trace G_I in the frame "
              "where the default G_O is the unit ball (smaller = larger G_I); volumes: "
              "Monte Carlo volumes in (z, θ, ẋ, ż, θ̇) of the inner set G_I ∩ G_O ∩ A ∩ Ω₁ "
              "and of what Theorem 2 certifies, the component C of Ω₁ ∩ A ∩ G_O at the rest "
              "(`Result.certified`). Figures: "
              "*_slice.png (velocities zero; blue = verified component of Ω₁ ∩ A, black = "
              "G_I, magenta = G_O).", "", glider_note]
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
