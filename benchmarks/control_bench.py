"""Control design (Algorithm 1) and contact scaling: SDP sizes, build vs solve seconds.

    python benchmarks/control_bench.py robot [--taylor] [--iterations K] [--V-degree D]
                                             [--structure general|mechanical]
    python benchmarks/control_bench.py structures
    python benchmarks/control_bench.py contacts [--max-m 6] [--solve-up-to 3]

robot:    K iterations (default 1) of `design_controller` (cubic u, V of degree D, default 4)
          on the balancing robot (§V-D, exact model; --taylor: the cubic Taylor form,
          compiled without the elimination of φ_i = 0, which raises the degree there), one
          row per SOS program; --structure as `design_controller`'s.
structures: the balancing robot's closed-loop program (33) with (35) for the PD loop on
          the example's shapes, a quartic V searched, once per structure (general, then
          mechanical) in the same run: sizes, build and solve seconds, status.
contacts: a planar bench (q = x, z, θ; centre of mass h above m feet spread under it, all
          touching flat ground at the rest) with m = 1…6 feet, program (33) at a fixed inner
          scale with a quadratic V. Theorem 4's formulation — one continuous condition (9) and
          two impact conditions (19) per contact (λ_T at the cone edges) — against a hybrid
          mode enumeration of the same certificate: the continuous condition replaced by one
          condition per contact mode (each foot free / sticking / sliding, 3^m modes; a
          sliding foot's two slip directions are two conditions, 4^m in all), with the
          mode's contact forces as indeterminates bound by the mode's constraints (φ = 0,
          J v = 0, J v̇ + J̇ v = 0, λ_N ≥ 0; sticking: J_f v = 0, J_f v̇ + J̇_f v = 0, |λ_T| ≤ μ
          λ_N; sliding: λ_T = ∓μ λ_N with ±J_f v ≥ 0). Impacts are kept per contact in both
          (an enumeration of impact subsets would only add to the hybrid side). Mirror
          symmetry is off in both. Hybrid sizes for m above --compile-all (default 2) are
          compiled for one mode of each (free, sticking, sliding) count and multiplied by the
          class size (sizes depend on those counts only; checked at m ≤ --compile-all).
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections import Counter

import numpy as np
from pydrake.symbolic import Polynomial, Variable, cos, sin

from contactsos import Contact, ContactSystem
from contactsos.analysis.common import candidate
from contactsos.analysis.control import STRUCTURES
from contactsos.analysis.regional import region_program, region_setup
from contactsos.conditions import Condition
from contactsos.sos import CompileOptions, SOSProblem, compile_problem

TIME_LIMIT = 600.0
NO_SYMMETRY = CompileOptions(symmetry=False)


# ------------------------------------------------------------------- balancing robot
def robot(iterations: int, taylor: bool, degree: int, structure: str):
    from contactsos.analysis.control import design_controller
    from contactsos.examples import balancing_robot
    from contactsos.examples.balancing_robot import pd_controller

    system = balancing_robot(taylor_order=3 if taylor else None)
    t0 = time.perf_counter()
    r = design_controller(
        system,
        V_degree=degree,
        controller=pd_controller(system),
        max_iters=iterations,
        options=CompileOptions(eliminate=not taylor),
        structure=structure,
        progress=lambda s: print("  " + s, flush=True),
    )
    total = time.perf_counter() - t0
    print(
        f"\n## balancing robot ({system.name}, {len(system.poly.x)} polynomial variables), "
        f"{'cubic Taylor form' if taylor else 'exact model'}, structure {structure}\n"
    )
    print("| step | PSD blocks | largest | variables | build s | solve s | status |")
    print("|---|---|---|---|---|---|---|")
    for h in r.history:
        if getattr(h, "build_seconds", None) is not None:
            print(
                f"| {h.step} {h.iteration or ''} | {h.psd_blocks} | "
                f"{h.largest_block} | {h.variables} | {h.build_seconds:.1f} | "
                f"{h.solve_seconds:.1f} | {h.status} |"
            )
    st = r.stats
    if "psd_blocks" in st:  # a final program ran (INITIALIZE succeeded)
        print(
            f"| final | {len(st['psd_blocks'])} | {st['largest_block']} | "
            f"{st['decision_variables']} | {st['build_seconds']:.1f} | "
            f"{st['solve_seconds_total']:.1f} | {st['status']} |"
        )
    print(
        f"\n{r.reason}; iterations {st.get('iterations', 0)}, seconds per iteration "
        f"{[round(s) for s in st.get('iteration_seconds', [])]}, total {total:.0f} s"
    )


def structures():
    from contactsos.analysis.common import solve_certified
    from contactsos.analysis.control import closed_loop_problem, controller_polynomials
    from contactsos.examples import balancing_robot
    from contactsos.examples.balancing_robot import pd_controller

    system = balancing_robot()
    u = controller_polynomials(system, pd_controller(system))
    print("\n| structure | PSD blocks | largest | variables | build s | solve s | status |")
    print("|---|---|---|---|---|---|---|")
    for structure in STRUCTURES:
        problem, options, widths, *_ = closed_loop_problem(
            system, u, None, None, None, structure=structure
        )
        sol, verdict, st = solve_certified(problem, "clarabel", options, None, 10_000, widths)
        print(
            f"| {structure} | {len(st['psd_blocks'])} | {st['largest_block']} | "
            f"{st['decision_variables']} | {st['build_seconds']:.1f} | "
            f"{st['solve_seconds_total']:.1f} | {sol.status.value}"
            f"{', checked' if verdict.verified else ''} |",
            flush=True,
        )


# ------------------------------------------------------------------------ the bench
def bench(m: int, h: float = 0.5, half_width: float = 0.5, mu: float = 0.5) -> ContactSystem:
    """A planar body (mass 1, inertia 0.1) on m feet at (a_k, −h) below its centre of mass,
    a_k evenly spread over [−half_width, half_width]; all feet touch at the rest θ = 0."""
    x, z, th = Variable("x"), Variable("z"), Variable("theta")
    xd, zd, thd = Variable("xd"), Variable("zd"), Variable("thetad")
    a = np.linspace(-half_width, half_width, m) if m > 1 else [0.0]
    feet = [
        Contact(
            phi=z + ak * sin(th) - h * cos(th),
            tangent=x + ak * cos(th) + h * sin(th),
            mu=mu,
            name=f"foot{k}",
        )
        for k, ak in enumerate(a)
    ]
    energy = 0.5 * (xd**2 + zd**2) + 0.05 * thd**2 + 9.81 * z
    barrier = 9.81 * (math.hypot(h, half_width) - h)  # tipping over an outer foot
    Q = (
        0.5 * (xd**2 + zd**2)
        + 0.05 * thd**2
        + barrier * ((z - h) ** 2 / 0.01 + 2 * (1 - cos(th)) / 0.25)
    )
    return ContactSystem(
        [x, z, th],
        [xd, zd, thd],
        np.diag([1.0, 1.0, 0.1]),
        [0.0, 9.81, 0.0],
        feet,
        angles=[th],
        ignore=[x],
        equilibrium={x: 0.0, z: h, th: 0.0},
        energy=energy,
        name=f"bench{m}",
        shapes={"inner": Q / (barrier / 4), "outer": Q / barrier},
    )


def _dot(a, b) -> Polynomial:
    return sum((ai * bi for ai, bi in zip(a, b)), Polynomial(0.0))


def _rate(pm, row) -> Polynomial:
    """d/dt of (row · v) at fixed v: the J̇ v term, Σ_k (∂row_k/∂pos · q̇) v_k."""
    v = [Polynomial(vj) for vj in pm.velocities]
    return sum(
        (
            sum(
                (row[k].Differentiate(p) * pm.qdot[p.get_id()] for p in pm.positions),
                Polynomial(0.0),
            )
            * v[k]
            for k in range(len(v))
        ),
        Polynomial(0.0),
    )


def mode_condition(system, V, g_O, mode, signs) -> Condition:
    """(9) along the constrained dynamics of one contact mode (module docstring)."""
    pm = system.poly
    reduce = pm.ideal.reduce
    v = [Polynomial(vj) for vj in pm.velocities]
    force = [-c for c in pm.C]
    g, gl, h, hl, lams = [1 - g_O], ["g_O ≤ 1"], [], [], []
    slide = iter(signs)
    for i, (kind, c) in enumerate(zip(mode, system.contacts)):
        if kind == "free":
            g.append(pm.phi[i])
            gl.append(f"φ_{i} ≥ 0")
            continue
        lamN = Variable(f"lamN_{i}")
        lams.append(lamN)
        LN = Polynomial(lamN)
        if kind == "stick":
            lamT = Variable(f"lamT_{i}")
            lams.append(lamT)
            LT = Polynomial(lamT)
            g += [c.mu * LN - LT, c.mu * LN + LT]
            gl += [f"λ_T,{i} ≤ μ λ_N,{i}", f"−λ_T,{i} ≤ μ λ_N,{i}"]
        else:
            s = next(slide)
            LT = -s * c.mu * LN
            g.append(s * _dot(pm.J_f[i][0], v))
            gl.append(f"slip {'+' if s > 0 else '−'} at {i}")
        g.append(LN)
        gl.append(f"λ_N,{i} ≥ 0")
        force = [f + pm.J[i][k] * LN + pm.J_f[i][0, k] * LT for k, f in enumerate(force)]
    vdot = pm.Hinv_times(force)
    for i, kind in enumerate(mode):
        if kind == "free":
            continue
        rows = [(pm.J[i], "normal")] + ([(pm.J_f[i][0], "tangent")] if kind == "stick" else [])
        h += [pm.phi[i]] + [_dot(r, v) for r, _ in rows]
        h += [_dot(r, vdot) + pm.detH * _rate(pm, r) for r, _ in rows]
        hl += [f"φ_{i} = 0"] + [f"{w} velocity {i}" for _, w in rows]
        hl += [f"{w} acceleration {i}" for _, w in rows]
    dVdv = [V.Differentiate(vj) for vj in pm.velocities]
    pos = sum((V.Differentiate(p) * pm.qdot[p.get_id()] for p in pm.positions), Polynomial())
    p = reduce(-(pos * pm.detH + _dot(dVdv, vdot)))
    name = "mode " + " ".join({"free": "F", "stick": "S", "slide": "D"}[k] for k in mode)
    if signs:
        name += " " + "".join("+" if s > 0 else "−" for s in signs)
    return Condition(
        name,
        "continuous",
        p,
        tuple(reduce(q) for q in g),
        tuple(reduce(q) for q in h),
        tuple(pm.x) + tuple(lams),
        pm.ideal,
        tuple(gl),
        tuple(hl),
        "(9) in one mode",
    )


def modes(m):
    """(mode, slip signs) pairs: 3^m modes, 4^m conditions."""
    for mode in itertools.product(("free", "stick", "slide"), repeat=m):
        for signs in itertools.product((1, -1), repeat=mode.count("slide")):
            yield mode, signs


def formulations(m, rho=0.5):
    """(system, V's decision variables, options, Theorem-4 problem, hybrid builder)."""
    system = bench(m)
    shape, g_O, options, _, _ = region_setup(system, None, None, NO_SYMMETRY)
    V, dec = candidate(system, 2)
    theorem4 = region_program(system, V, dec, g_O, shape, rho)

    def hybrid(selected):
        conds = [c for c in theorem4.conditions if c.kind != "continuous"]
        conds[1:1] = [mode_condition(system, V, g_O, mode, signs) for mode, signs in selected]
        return SOSProblem(conds, dec)

    return system, dec, options, theorem4, hybrid


def _size(prog, minus=0) -> dict:
    s = prog.size
    return {
        "blocks": list(s.psd_blocks),
        "variables": s.decision_variables - minus,
        "rows": s.equality_rows,
    }


def _row(m, label, n_cond, size, build, solve="", status=""):
    blocks = size["blocks"]
    print(
        f"| {m} | {label} | {n_cond} | {len(blocks)} | {max(blocks, default=0)} | "
        f"{size['variables']} | {size['rows']} | {build} | {solve} | {status} |",
        flush=True,
    )


def _solved(prog, m, solve_up_to):
    if m > solve_up_to:
        return "not run", "—"
    sol = prog.solve("clarabel", {"time_limit": TIME_LIMIT})
    return f"{sol.solve_seconds:.2f}", sol.status.value


def _per_class(system, V_dec, hybrid, options, m):
    """Hybrid sizes from one compiled mode condition per (free, sticking, sliding) count,
    times the number of conditions (slip signs included) with those counts."""
    classes = Counter(tuple(sorted(Counter(mode).items())) for mode, _ in modes(m))
    base = compile_problem(hybrid([]), options)
    total, build = _size(base), 0.0
    for key, n_modes in classes.items():  # n_modes counts each slip-sign choice
        counts = dict(key)
        mode = tuple(k for k in ("free", "stick", "slide") for _ in range(counts.get(k, 0)))
        slides = counts.get("slide", 0)
        cond = hybrid([(mode, (1,) * slides)]).conditions[1]
        t = time.perf_counter()
        prog = compile_problem(SOSProblem([cond], V_dec), options)
        n = n_modes
        build += (time.perf_counter() - t) * n
        one = _size(prog, minus=len(V_dec))
        total["blocks"] += one["blocks"] * n
        total["variables"] += one["variables"] * n
        total["rows"] += one["rows"] * n
    return total, build, len(base.problem.conditions) + 4**m


def contacts(max_m: int, solve_up_to: int, compile_all: int):
    print("\n## contact scaling: planar bench with m feet, quadratic V, program (33)\n")
    print(
        "| m | formulation | conditions | PSD blocks | largest | variables | eq rows | "
        "build s | solve s | status |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for m in range(1, max_m + 1):
        system, V_dec, options, theorem4, hybrid = formulations(m)
        t = time.perf_counter()
        prog = compile_problem(theorem4, options)
        build = time.perf_counter() - t
        _row(
            m,
            "Theorem 4",
            len(theorem4.conditions),
            _size(prog),
            f"{build:.2f}",
            *_solved(prog, m, max_m),
        )
        if m <= compile_all:
            problem = hybrid(list(modes(m)))
            t = time.perf_counter()
            prog = compile_problem(problem, options)
            build = time.perf_counter() - t
            _row(
                m,
                "hybrid modes",
                len(problem.conditions),
                _size(prog),
                f"{build:.2f}",
                *_solved(prog, m, solve_up_to),
            )
        size, build, n_cond = _per_class(system, V_dec, hybrid, options, m)
        _row(m, "hybrid modes, per-class compile", n_cond, size, f"≈{build:.1f}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("robot", "structures", "contacts"))
    ap.add_argument("--taylor", action="store_true")
    ap.add_argument("--iterations", type=int, default=1)
    ap.add_argument("--V-degree", type=int, default=4)
    ap.add_argument("--structure", default="general", choices=sorted(STRUCTURES))
    ap.add_argument("--max-m", type=int, default=6)
    ap.add_argument("--solve-up-to", type=int, default=2)
    ap.add_argument("--compile-all", type=int, default=2)
    args = ap.parse_args()
    if args.what == "robot":
        robot(args.iterations, args.taylor, args.V_degree, args.structure)
    elif args.what == "structures":
        structures()
    else:
        contacts(args.max_m, args.solve_up_to, args.compile_all)


if __name__ == "__main__":
    main()
