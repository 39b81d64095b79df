"""One-page reports of certificate files: `contactsos report FILE --out DIR`.

The file is re-validated from itself alone (`trust.check_file`: conditions re-expanded from
the model, identities re-proved from the Gram matrices, fresh samples), then written out as
slice figures (`plot.save_slice`, Figs. 3 and 5 of the paper: the verified component of
Ω₁ ∩ A, G_I, G_O) and a Markdown summary with the SDP sizes, timings, ρ and the per-condition
validation margins."""

from __future__ import annotations

import dataclasses
import os

from .certificate import load
from .defaults import N_SAMPLES
from .trust import check_file

__all__ = ["write_report"]


def _slices(system, g_O):
    """Slice axes: the default position slice when two positions are kept, and a phase
    slice (a kept translation, else angle, against its velocity; the rest elsewhere)."""
    from .analysis.shapes import sampling_widths
    ignored = {y.get_id() for y in system.ignore}
    angles = {a.get_id() for a in system.angles}
    kept = [(j, x) for j, x in enumerate(system.q) if x.get_id() not in ignored]
    out = [("positions", None)] if len(kept) >= 2 else []
    j, q = min(kept, key=lambda item: item[1].get_id() in angles)
    v = system.v[j]
    reach = sampling_widths(system, g_O).get(v.get_id(), 2.0)
    lo, hi = (-1.0, 1.0) if q.get_id() in angles else (-0.1, 0.3)
    out.append((f"{q.get_name()}_{v.get_name()}",
                [(q, (system.q0[j] + lo, system.q0[j] + hi)), (v, (-reach, reach))]))
    return out


def _level(validation) -> str:
    return ("proved" if validation.proved else "verified" if validation.verified
            else "NOT verified")


def _claim_line(claim) -> str:
    """The settings that define what was proved (`conditions.Claim`)."""
    if claim is None:
        return "—"
    parts = [f"kind {claim.kind}", f"friction {claim.friction}"]
    if claim.eps is not None:
        parts.append(f"positivity margin eps = {claim.eps:.3g}")
    if claim.decay is not None:
        parts.append(f"decay rate α = {claim.decay!r} /s (V ≤ e^(−αt) V(0): the state "
                     "converges to the rest)")
    if claim.inner:
        parts.append(f"inner form {claim.inner}")
    if claim.lift:
        parts.append("H⁻¹ lifted")
    if claim.controller is not None:
        parts.append(f"closed loop with {len(claim.controller)} input(s)")
    if claim.unsafe:
        names = ", ".join(n for n, _ in claim.unsafe[:4])
        parts.append(f"{len(claim.unsafe)} unsafe set(s) ({names}"
                     + ("…" if len(claim.unsafe) > 4 else "") + ")")
    return "; ".join(parts)


def _fmt(x, spec=".3g") -> str:
    """A recorded number, or "—" for anything else (telemetry is the file's word)."""
    ok = isinstance(x, (int, float)) and not isinstance(x, bool)
    return format(x, spec) if ok else "—"


def write_report(path, out_dir, n_samples: int = N_SAMPLES) -> list[str]:
    """Re-validate the certificate file at `path` and write `<stem>_report.md` and its
    slice figures into out_dir; returns the written paths."""
    from .simcheck import certificate_result
    cert = load(path)
    system = cert.system()
    validation = check_file(path, n_samples=n_samples)
    result = certificate_result(system, cert)
    os.makedirs(out_dir, exist_ok=True)
    stem = os.path.splitext(os.path.basename(os.fspath(path)))[0]
    figures = _write_slices(result, system, out_dir, stem)
    lines = (_summary_lines(path, cert, system, validation) + _validation_lines(validation)
             + _set_lines(result, validation) + _slice_lines(figures))
    md = os.path.join(out_dir, f"{stem}_report.md")
    with open(md, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return [md] + figures


def _write_slices(result, system, out_dir, stem) -> list[str]:
    """One PNG per slice of `_slices` (the certificate's own V, G_I and G_O); their paths."""
    from .plot import save_slice
    written = []
    for label, axes in _slices(system, result.g_O):
        fig = os.path.join(out_dir, f"{stem}_slice_{label}.png")
        save_slice(result, fig, axes=axes)
        written.append(fig)
    return written


def _summary_lines(path, cert, system, validation) -> list[str]:
    """The head of the report: the file and model, the re-check's verdict beside the file's
    own (untrusted) word, ρ, the claim, and the program's size and timings as recorded."""
    st = cert.section("stats")
    blocks = st.get("psd_blocks") if isinstance(st.get("psd_blocks"), list) else []
    return [f"# {system.name}: {cert['kind']} certificate", "",
            f"- file: `{os.fspath(path)}` (schema {cert['schema']}, model hash "
            f"`{system.fingerprint}`), parameters "
            + ", ".join(f"{k} = {v:.6g}" for k, v in system.parameters.items()),
            f"- model: {validation.model}",
            f"- re-checked from the file alone: **{_level(validation)}** — "
            f"{validation.reason} ({validation.seconds:.1f} s)",
            f"- the file's own word (not trusted): "
            f"{'verified' if cert['verified'] else 'not verified'} — "
            f"{cert.get('reason', '')}",
            f"- ρ = {_fmt(validation.rho, '.6g')}"
            + (" (re-derived: g_I = inner shape / ρ)" if validation.rho is not None else "")
            + (f"; the analysis's bracket [{cert['bracket'][0]:.6g}, "
               f"{cert['bracket'][1]:.6g}] (its upper end is the solver's failure, not "
               "checked)" if validation.rho is not None and cert.get("bracket") else ""),
            f"- claim: {_claim_line(validation.claim)}",
            f"- SDP: {len(blocks)} PSD blocks (largest {st.get('largest_block', '—')}), "
            f"{st.get('decision_variables', '—')} variables, "
            f"{st.get('equality_rows', '—')} equality rows; solver {st.get('solver', '—')} "
            f"({st.get('raw', '—')})",
            f"- time: build {_fmt(st.get('build_seconds'), '.2f')} s, solve "
            f"{_fmt(st.get('solve_seconds'), '.2f')} s"
            + (f", all attempts {_fmt(st['solve_seconds_total'], '.2f')} s"
               if "solve_seconds_total" in st else "")
            + (f", whole analysis {_fmt(st['total_seconds'], '.1f')} s"
               if "total_seconds" in st else "")]


def _set_lines(result, validation) -> list[str]:
    """The sampled sizes of G_I and of what is certified, C (`analysis.metrics`), for a
    re-checked certificate with an inner set."""
    if not validation.verified or result.g_I is None:
        return []
    from .analysis.metrics import region_metrics
    m = region_metrics(dataclasses.replace(result, verified=True))
    rows = [("G_I ∩ G_O ∩ A ∩ Ω₁ (the inner ellipsoid)", "")]
    if "volume_C" in m:
        rows.append(("C, the component of Ω₁ ∩ A ∩ G_O at the rest (Theorem 2)", "_C"))
    lines = ["", "## The certified set", "",
             "| set | sampled volume | largest energy | largest energy / E* |",
             "|---|---|---|---|"]
    for label, tag in rows:
        lines.append(f"| {label} | {_fmt(m.get('volume' + tag))} | "
                     f"{_fmt(m.get('max_energy' + tag), '.4g')} | "
                     f"{_fmt(m.get('max_energy_ratio' + tag), '.3f')} |")
    lines += ["", f"{m['samples']:,} uniform samples per box; E* = "
              f"{_fmt(m.get('E_star'), '.6g')} (`landscape.critical_level`); C by "
              "`Result.certified` (a path to the rest inside Ω₁ ∩ A ∩ G_O, found at grid "
              "resolution: a numerical statement)."]
    return lines


def _yes(b) -> str:
    return "—" if b is None else "yes" if b else "**no**"


def _validation_lines(validation) -> list[str]:
    """The validation section: the legend, one table row per condition, the exact
    certificate's outcome and the conditions' notes."""
    lines = ["", "## Validation", "",
             "Margin: λ_min of σ₀'s Gram matrix; N₀ε+δ: what it must cover for Löfberg's "
             "sufficient test (IEEE TAC 2009); residual ε: largest coefficient of the "
             "recomputed identity; exact: rational certificate (Peyrl & Parrilo 2008); "
             "samples: admissible points, worst: smallest p there. Passes: tolerance test "
             "and samples; proved: Löfberg's test or exact.", "",
             "| condition | margin | N₀ε+δ | residual | Löfberg | exact | samples | worst "
             "| passes | proved |", "|---|---|---|---|---|---|---|---|---|---|"]
    for c in validation.conditions:
        lines.append(f"| {c.name} | {c.margin:.3g} | {c.bound:.2g} | {c.residual:.2g} | "
                     f"{_yes(c.lofberg)} | {_yes(c.exact)} | {c.samples} | "
                     f"{c.worst_sample:.3g} | {_yes(c.passed)} | {_yes(c.proved)} |")
    if validation.exact is not None:
        ex = validation.exact
        lines += ["", f"Exact certificate: {'passed' if ex.passed else 'failed'} in "
                  f"{ex.seconds:.2f} s ({ex.rows} coefficient equations, {ex.unknowns} "
                  "unknowns; largest denominator "
                  f"{max([r.denominator_bits for r in ex.records] + [0])} bits; V's "
                  f"coefficients moved by ≤ {ex.shared_change:.2g} from the file's)"
                  + ("" if ex.passed else f": {ex.note}")]
    notes = [f"- {c.name}: {c.note}" for c in validation.conditions if c.note]
    if notes:
        lines += ["", "Notes:", ""] + notes
    return lines


def _slice_lines(figures) -> list[str]:
    """The slices section: the figures (by file name, beside the report) and their legend."""
    lines = ["", "## Slices", ""]
    lines += [f"![{f}]({f})" for f in map(os.path.basename, figures)]
    return lines + ["", "Velocities zero unless on an axis; blue: the verified component of "
                    "Ω₁ ∩ A containing the rest; red: inadmissible; black: ∂G_I; magenta: ∂G_O."]
