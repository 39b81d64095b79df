"""The rimless wheel's ρ(μ) for quadratic and quartic V (issue 21): merge the tables of
`contactsos sweep rimless-wheel --param mu=... --degree 2 --degree 4` runs, keep per (μ,
degree) the largest verified ρ (each is a checked certificate; a smaller one at the same
point is a bisection path that ended in a numerical failure, which the table notes), and
draw ρ against μ with tan α marked. Writes docs/data/wheel_rho_mu.csv and
docs/figures/wheel_rho_mu.png.

    python benchmarks/wheel_friction.py SWEEP_DIR [SWEEP_DIR ...]
"""

import csv
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

ALPHA = math.pi / 8  # the example's half angle between spokes


def merged(folders):
    best = {}
    for folder in folders:
        with open(f"{folder}/sweep.csv", newline="") as fh:
            for row in csv.DictReader(fh):
                if row["verified"] != "True":
                    continue
                key = (round(float(row["mu"]), 6), int(row["degree"]))
                rho = float(row["rho"])
                runs = best.setdefault(key, [])
                runs.append((rho, row.get("rho_max") or "default"))
    return {key: sorted(runs, reverse=True) for key, runs in sorted(best.items())}


def main():
    table = merged(sys.argv[1:])
    with open("docs/data/wheel_rho_mu.csv", "w", newline="") as fh:
        out = csv.writer(fh)
        out.writerow(["mu", "degree", "rho", "first_trial", "other_runs"])
        for (mu, degree), runs in table.items():
            others = "; ".join(f"{r:.5g} (first trial {m})" for r, m in runs[1:])
            out.writerow([mu, degree, f"{runs[0][0]:.6g}", runs[0][1], others])
    fig, ax = plt.subplots(figsize=(6.4, 4))
    for degree, style in ((2, "o-"), (4, "s-")):
        pts = [(mu, runs[0][0]) for (mu, d), runs in table.items() if d == degree]
        ax.plot(*zip(*pts), style, label=f"degree {degree} V")
    ax.axvline(math.tan(ALPHA), color="0.5", ls="--", lw=1)
    ax.text(math.tan(ALPHA), ax.get_ylim()[0], " tan α", color="0.4", va="bottom")
    ax.set_xlabel("friction coefficient μ")
    ax.set_ylabel("verified ρ of G_I = {inner ≤ ρ}")
    ax.set_title("rimless wheel: program (33) by bisection")
    ax.legend()
    fig.tight_layout()
    fig.savefig("docs/figures/wheel_rho_mu.png", dpi=120)
    print("wrote docs/data/wheel_rho_mu.csv, docs/figures/wheel_rho_mu.png")


if __name__ == "__main__":
    main()
