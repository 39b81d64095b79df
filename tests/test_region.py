"""Issue 3 (fast part): regional verification (33) by bisection on the rimless wheel."""

import dataclasses
import math

import numpy as np
import pytest

import contactsos as cs
import contactsos.poly
from contactsos.certificate import load as load_certificate
from contactsos.examples import rimless_wheel
from contactsos.simcheck import certificate_result

FEW = 5000  # sampled points per condition: the identities are checked in full either way


@pytest.fixture(scope="module")
def wheel_quadratic():
    w = rimless_wheel()
    return w, cs.verify_region(w, degree=2, max_iters=6, n_samples=FEW)


def _energy(w, Q, V):
    p = w.parameters
    return (
        0.5 * p["m"] * (V[:, 0] ** 2 + V[:, 1] ** 2)
        + 0.5 * p["I"] * V[:, 2] ** 2
        + p["m"] * p["g"] * (Q[:, 1] - p["l"] * math.cos(p["alpha"]))
    )


def test_quadratic_region_verified_with_bracket(wheel_quadratic):
    w, r = wheel_quadratic
    # A floor well below the expected ρ ≈ 3/4: the inner shape's axes are energy-matched
    # (E* = m g (l − h) at each axis end), so on {inner ≤ ρ} ∩ A the energy above the rest is
    # at most E*·max_u (u + ρ − u²) = E*(ρ + 1/4), u = z̃/(l − h), and {inner ≤ ρ} stays below
    # single support up to ρ = 3/4 (the full bisection: 0.747, docs/results.md; these six
    # steps from the containment limit 1.13 end at 0.743).
    assert r.verified and r.rho > 0.4
    lo, hi = r.bracket
    assert lo == r.rho and hi > lo
    failed = [h for h in r.history if not h.verified]
    assert failed and min(h.rho for h in failed) == pytest.approx(hi)


def test_quadratic_region_is_the_energy_level_below_single_support(wheel_quadratic):
    """§V-B: a quadratic V recovers the energy sublevel set that holds no other equilibrium."""
    w, r = wheel_quadratic
    p = w.parameters
    E_star = p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"]))
    rng = np.random.default_rng(1)
    n = 200_000
    Q = np.column_stack(
        [np.zeros(n), w.q0[1] + rng.uniform(-0.05, 0.15, n), rng.uniform(-0.6, 0.6, n)]
    )
    V = rng.normal(size=(n, 3)) * np.array([0.8, 0.8, 2.5])
    inside = r.inner_contains(Q, V)
    assert inside.sum() > 100
    assert np.max(_energy(w, Q[inside], V[inside])) <= E_star * 1.001
    # on the boundary of Ω₁ (V = 1) in A ∩ G_O, near the rest, the energy is ≥ 90 % of E*
    Vx = r.value(Q, V)
    gO = cs.poly.evaluate(r.g_O, w.poly.x, w.poly.states(Q, V))
    edge = (np.abs(Vx - 1) < 0.01) & r.admissible(Q, V) & (gO <= 1)
    assert edge.sum() > 20
    assert np.min(_energy(w, Q[edge], V[edge])) >= 0.9 * E_star


def test_quadratic_region_is_proved_in_exact_arithmetic(wheel_quadratic):
    """Issue 4: the energy-like V makes the flight and impact conditions tight, so the proof
    needs the compiled conditions to be the wheel's own (feet on the 2⁻¹⁰ grid, power-of-two
    scaling): then every condition has rational Gram matrices with exact LDLᵀ pivots ≥ 0,
    for an exact V within 1 % of the numeric one."""
    from contactsos.sos.exact import exact_certificate, ldl_pivots

    w, r = wheel_quadratic
    rep = exact_certificate(r)
    assert rep.passed, rep.note
    assert rep.shared and rep.shared_change < 0.01 * max(abs(float(v)) for _, v in rep.shared)
    proved = [rec for rec in rep.records if rec.blocks]
    assert {rec.name for rec in proved} >= {"continuous dynamics", "V ≥ 1 on ∂G_O"}
    for rec in proved:
        assert rec.passed and all(
            ldl_pivots(b.value) is not None for b in rec.blocks if b.kind == "sos"
        ), rec.name


def test_quadratic_region_file_is_proved_by_check(wheel_quadratic, tmp_path):
    """`contactsos check FILE` proves the same from the file alone once the file records the
    exact V: the tight conditions hold for V's printed floats only up to rounding, so the
    exact V differs from them, and a proof is about the V the file carries."""
    from contactsos.certificate import record_exact
    from contactsos.trust import check_file

    _, r = wheel_quadratic
    path = tmp_path / "wheel.json"
    r.save(path)
    v = check_file(path, n_samples=2000)
    assert v.verified and not v.proved and "--record-exact" in v.reason, v.reason
    scale = max(abs(c.Evaluate()) for c in r.V.monomial_to_coefficient_map().values())
    assert v.V_exact and v.exact.shared_change < 1e-2 * scale
    record_exact(path, v)
    again = check_file(path, n_samples=2000)
    assert again.verified and again.proved, again.reason
    named = lambda terms: [(str(m), c) for m, c in terms]
    assert named(again.V_exact) == named(v.V_exact) and "exact V" in again.reason


def test_result_speaks_system_coordinates(wheel_quadratic):
    w, r = wheel_quadratic
    x, z, th = w.q
    xd, zd, thd = w.v
    rest = {x: 3.0, z: w.q0[1], th: 0.0}
    assert abs(r.value(rest, {xd: 0, zd: 0, thd: 0})) < 1e-6
    assert r.inner_contains(rest, {xd: 0.0, zd: 0.0, thd: 0.0})
    far = {x: 0.0, z: w.q0[1] + 0.5, th: 0.0}
    assert not r.inner_contains(far, {xd: 0.0, zd: 0.0, thd: 0.0})


def test_unstable_single_support_not_verified():
    """The wheel balanced upright on one spoke is an equilibrium, but not a stable one: no
    trial ρ verifies."""
    w = rimless_wheel()
    a, l = w.parameters["alpha"], w.parameters["l"]
    upright = cs.ContactSystem(
        w.q,
        w.v,
        w.H,
        w.C,
        w.contacts,
        angles=w.angles,
        ignore=w.ignore,
        equilibrium=np.array([0.0, l, a]),
        name="wheel_on_one_spoke",
    )
    r = cs.verify_region(upright, degree=2, max_iters=1, rho_max=0.05, n_samples=FEW)
    assert not r.verified
    assert r.history and not any(h.verified for h in r.history)


@pytest.fixture(scope="module")
def wheel_alternation():
    return cs.verify_region(
        rimless_wheel(), degree=2, method="alternation", max_iters=2, n_samples=FEW
    )


def test_alternation_cost_history_is_monotone_and_improves(wheel_alternation):
    r = wheel_alternation
    assert r.verified, r.reason
    steps = [
        h
        for h in r.history
        if not h.step.startswith("final") and h.trace_GI is not None and h.accepted is not False
    ]
    traces = [h.trace_GI for h in steps]
    assert steps[0].step == "initialize" and len(steps) >= 3
    assert all(b <= a * (1 + 1e-6) for a, b in zip(traces, traces[1:]))
    # the certificate is the best iterate whose final program verified (the last, or one
    # before it when the last ends "almost solved")
    assert any(r.stats["trace_GI"] == pytest.approx(t) for t in traces[-2:])
    assert r.stats["trace_GI"] < 0.5 * traces[0]


def test_alternation_region_stays_below_single_support(wheel_alternation):
    """A quadratic V cannot certify past the single-support saddle, searched shapes or not."""
    from contactsos.analysis.metrics import region_metrics

    r = wheel_alternation
    p = r.system.parameters
    E_star = p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"]))
    m = region_metrics(r, n=200_000)
    assert m["inside"] > 1000 and m["max_energy"] <= E_star
    assert r.inner_contains(dict(zip(r.system.q, r.system.q0)))
    assert not r.inner_contains(
        {**dict(zip(r.system.q, r.system.q0)), r.system.q[2]: r.system.parameters["alpha"]}
    )


def test_alternation_improves_on_a_given_result(wheel_quadratic):
    """initial=: the alternation starts at a verified result (here the bisection's, whose
    certificate has no containment multiplier, so the first G-step keeps G_O) and can only
    improve on it; a result that is not verified is refused."""
    from contactsos.analysis.metrics import region_metrics

    w, start = wheel_quadratic
    r = cs.verify_region(w, 2, method="alternation", initial=start, max_iters=1, n_samples=FEW)
    assert r.verified, r.reason
    assert r.history[0].step == "G 1"
    assert r.stats["trace_GI"] <= region_metrics(start, n=1000)["trace_GI"] * (1 + 1e-6)
    with pytest.raises(cs.ModelError, match="verified region result"):
        cs.verify_region(
            w,
            2,
            method="alternation",
            initial=dataclasses.replace(start, verified=False),
            n_samples=FEW,
        )
    with pytest.raises(ValueError, match="method='alternation'"):
        cs.verify_region(w, 2, initial=start, n_samples=FEW)


def test_alternation_never_ends_worse_than_its_initial(wheel_quadratic, monkeypatch, tmp_path):
    """initial=: when no iterate is strictly certifiable and the rescaled best iterate does
    not beat it (here: no final tries, no bisection steps), the given certificate is
    returned, never a worse one (measured 2026-12-16: a quartic run from Trace 8.89 had
    ended at a rescaled 39.6)."""
    from contactsos.analysis import alternation
    from contactsos.analysis.metrics import region_metrics

    w, start = wheel_quadratic
    monkeypatch.setattr(alternation, "FINAL_TRIES", 0)
    monkeypatch.setattr(alternation, "POLISH_STEPS", 0)
    r = cs.verify_region(w, 2, method="alternation", initial=start, max_iters=1, n_samples=FEW)
    assert r.verified and "the initial certificate" in r.reason, r.reason
    assert r.V is start.V and r.g_I is start.g_I and r.solution is start.solution
    assert r.stats["trace_GI"] == pytest.approx(region_metrics(start, n=1000)["trace_GI"])
    assert any(str(h.step).startswith("G ") for h in r.history)
    # the same start read from its certificate file has no solved program: certified anew
    path = start.save(str(tmp_path / "start.json"))
    from_file = certificate_result(w, load_certificate(path, w))
    r = cs.verify_region(w, 2, method="alternation", initial=from_file, max_iters=1, n_samples=FEW)
    assert r.verified and r.stats["certified_iterate"] == "initial", r.reason
    assert r.solution is not None and r.solution.has_values


def test_alternation_rescales_its_best_iterate_when_none_certifies(monkeypatch):
    """With no iterate tried for the strict final certificate, the alternation falls back to
    bisection on the best iterate's G_I: a certificate for {g_I ≤ ρ} ∩ A with ρ ≤ 1."""
    from contactsos.analysis import alternation

    monkeypatch.setattr(alternation, "FINAL_TRIES", 0)
    r = cs.verify_region(
        rimless_wheel(), degree=2, method="alternation", max_iters=1, n_samples=FEW
    )
    assert r.verified and "bisection on its G_I" in r.reason
    assert 0 < r.rho <= 1 and r.bracket[0] == r.rho
    best = [h for h in r.history if getattr(h, "accepted", None)][-1].trace_GI
    assert r.stats["trace_GI"] == pytest.approx(best / r.rho)


@pytest.mark.slow
def test_quartic_beats_quadratic_from_its_certificate():
    """The quartic alternation started at the converged quadratic certificate verifies a
    strictly smaller Trace G_I (measured: 8.831 → 8.816, −0.17 %; the energy level below
    single support caps both, see docs/benchmarks.md)."""
    w = rimless_wheel()
    r2 = cs.verify_region(w, 2, method="alternation", max_iters=6, n_samples=FEW)
    r4 = cs.verify_region(
        w, 4, method="alternation", initial=r2, max_iters=2, tol=1e-4, n_samples=FEW
    )
    assert r2.verified and r4.verified, (r2.reason, r4.reason)
    assert r4.stats["trace_GI"] < r2.stats["trace_GI"] * (1 - 1e-3)
    quartic = [m for m in r4.V.monomial_to_coefficient_map() if m.total_degree() == 4]
    assert quartic


def test_quartic_certifies_past_single_support_on_a_slippery_wheel():
    """With μ = 0.1 < tan α a pivoting foot slips, so pivots lose energy and a quartic V is
    no longer held to the energy (docs/benchmarks.md): at ρ = 0.7875 (the quadratic's
    bracket is [0.75, 0.7875]) it verifies, and its certified inner set holds states above
    the single-support energy E*, which no V ∝ E can certify (measured: max E/E* 1.034)."""
    from contactsos.analysis.metrics import region_metrics

    w = rimless_wheel(mu=0.1)
    p = w.parameters
    E_star = p["m"] * p["g"] * p["l"] * (1 - math.cos(p["alpha"]))
    r = cs.verify_region(w, 4, rho_max=0.7875, max_iters=1, n_samples=FEW)
    assert r.verified and r.rho == pytest.approx(0.7875), r.reason
    assert region_metrics(r, n=200_000)["max_energy"] > 1.01 * E_star
