"""The flagship job (`make demo`): bean bag (global, §V-A) and rimless wheel (regional,
§V-B), with JSON certificates, a slice figure and a Markdown report under `out/`."""

from __future__ import annotations

import os
import time

from .analysis import verify_global, verify_region
from .certificate import save
from .examples import bean_bag, rimless_wheel
from .plot import save_slice


def run_demo(out: str = "out", progress=print) -> bool:
    os.makedirs(out, exist_ok=True)
    rows, ok = [], True
    t = time.perf_counter()
    bag = bean_bag()
    for label, kwargs in (("energy", {"V": "energy"}), ("quartic search", {"degree": 4})):
        r = verify_global(bag, **kwargs)
        progress(f"bean bag, {label}: {r.reason}")
        save(r, os.path.join(out, f"bean_bag_{label.split()[0]}.json"))
        rows.append(("bean bag", f"global (30), {label}", r.verified, "—",
                     r.stats.get("largest_block"), r.stats.get("solve_seconds", 0.0)))
        ok &= r.verified
    wheel = rimless_wheel()
    r = verify_region(wheel, degree=2, progress=progress)
    save(r, os.path.join(out, "rimless_wheel.json"))
    save_slice(r, os.path.join(out, "rimless_wheel_slice.png"))
    rows.append(("rimless wheel", "region (33), quadratic V, bisection", r.verified,
                 f"{r.rho:.4g}" if r.rho else "—", r.stats.get("largest_block"),
                 r.stats.get("total_seconds", 0.0)))
    ok &= r.verified
    lines = ["# contactsos demo", "",
             "| system | program | verified | ρ | largest Gram block | seconds |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {a} | {b} | {'yes' if c else 'NO'} | {d} | {e} | {f:.2f} |"
              for a, b, c, d, e, f in rows]
    lines += ["", f"Total {time.perf_counter() - t:.1f} s. Figure: rimless_wheel_slice.png "
              "(velocities zero; blue = verified component of Ω₁ ∩ A, black = G_I, "
              "magenta = G_O)."]
    with open(os.path.join(out, "report.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    progress(f"wrote {out}/report.md")
    return ok
