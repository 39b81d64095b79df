"""Safety (34): the bean bag thrown from G_I never reaches a height of 1 m; the perching
glider (§V-C) never strikes the wall with its nose."""

import numpy as np
import pytest
from pydrake.symbolic import Expression, Polynomial

import contactsos as cs
from contactsos.analysis.common import candidate
from contactsos.analysis.safety import proved_polynomials, unsafe_polynomials
from contactsos.cli import main
from contactsos.conditions import lifted_variables, lyapunov_conditions
from contactsos.examples import perching_glider
from contactsos.examples.perching_glider import (
    figure5_slices,
    foot_force,
    foot_overload,
    foot_overload_cover,
    nose_gap,
    unsafe_sets,
)
from contactsos.model import Cover
from contactsos.plot import save_safety_slices, slice_grid
from contactsos.poly import evaluate
from contactsos.simcheck import escape_bound
from contactsos.simulation import compile_function, simulate


def _energy(bag):
    m, g = bag.parameters["m"], bag.parameters["g"]
    y, z = bag.q
    yd, zd = bag.v
    return 0.5 * m * (yd**2 + zd**2) + m * g * z, z


@pytest.fixture(scope="module")
def safe(bean_bag_system):
    bag = bean_bag_system
    E, z = _energy(bag)
    return cs.verify_safety(bag, {"high": [z - 1.0]}, inner=E, degree=2, max_iters=8)


def test_energy_degree_V_recovers_the_energy_bound(bean_bag_system, safe):
    """{E < ρ} reaches z = 1 first at ρ = m g · 1: the search gets within a few percent."""
    bag = bean_bag_system
    bound = bag.parameters["m"] * bag.parameters["g"]
    assert safe.verified, safe.reason
    assert safe.stats["first_contact"]["high"] == pytest.approx(bound, rel=1e-6)
    assert 0.95 * bound <= safe.rho <= bound


def test_no_state_below_level_one_is_unsafe(bean_bag_system, safe):
    bag = bean_bag_system
    pm = bag.poly
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(0, 2, 200_000), rng.uniform(-5, 5, (200_000, 2))])
    inside = evaluate(safe.V, pm.x, X) < 1
    z = X[:, 0]
    assert inside.sum() > 1000 and not np.any(inside & (z >= 1.0))


def test_unsafe_set_meeting_G_I_is_not_verified(bean_bag_system):
    """Past the first-contact bound G_I(ρ) meets X_u: V ≤ 1 and V ≥ 1 there — infeasible."""
    bag = bean_bag_system
    E, z = _energy(bag)
    r = cs.verify_safety(
        bag,
        {"high": [z - 1.0]},
        inner=E,
        degree=2,
        max_iters=1,
        rho_max=1.2 * bag.parameters["m"] * bag.parameters["g"],
    )
    assert not r.verified and r.history[0].status in ("infeasible", "numerical error")


def test_unsafe_set_is_proved_on_G_O(bean_bag_system, tmp_path):
    """With a G_O, V ≥ 1 is proved on A ∩ G_O ∩ X_u only (V ≥ 1 on ∂G_O keeps C inside
    G_O): the energy bound m g is still reached with G_O = {E ≤ 2 m g}, and no sampled state
    of G_O with V < 1 is unsafe."""
    bag = bean_bag_system
    E, z = _energy(bag)
    mg = bag.parameters["m"] * bag.parameters["g"]
    r = cs.verify_safety(
        bag, {"high": [z - 1.0]}, inner=E, outer=E / (2 * mg), degree=2, max_iters=8
    )
    assert r.verified, r.reason
    assert 0.95 * mg <= r.rho <= mg
    cond = next(c for c in r.solution.program.records if c.name == "V ≥ 1 on unsafe set high")
    assert "g_O ≤ 1" in cond.original.labels
    rng = np.random.default_rng(1)
    X = np.column_stack([rng.uniform(0, 3, 200_000), rng.uniform(-8, 8, (200_000, 2))])
    pm = bag.poly
    inside = (evaluate(r.V, pm.x, X) < 1) & (evaluate(r.g_O, pm.x, X) <= 1)
    assert inside.sum() > 1000 and not np.any(inside & (X[:, 0] >= 1.0))
    from contactsos.trust import check_file  # the file re-proves it on G_O too

    report = check_file(r.save(tmp_path / "bag_safety_GO.json"), n_samples=2000)
    assert report.verified, report.summary()


def test_rational_unsafe_set_is_cleared_exactly(bean_bag_system):
    bag = bean_bag_system
    E, z = _energy(bag)
    zd = bag.v[1]
    r = cs.verify_safety(
        bag,
        {"high": [(z - 1.0) / (1 + zd**2)]},
        inner=E,
        degree=2,
        max_iters=1,
        rho_max=0.9 * bag.parameters["m"] * bag.parameters["g"],
    )
    assert r.verified
    with pytest.raises(cs.ModelError, match="denominator"):
        cs.verify_safety(bag, {"high": [(z - 1.0) / zd]}, inner=E, degree=2, max_iters=1)


def test_unsafe_set_outgrowing_V_is_weighted(bean_bag_system):
    """{ż⁴ ≥ 16} grows like ‖v‖⁴ and a quadratic V like ‖v‖²: proved as
    (1 + ‖y‖²)(V − 1) ≥ 0 (without the weight no certificate exists)."""
    bag = bean_bag_system
    E, z = _energy(bag)
    zd = bag.v[1]
    bound = 0.5 * bag.parameters["m"] * 4.0  # |ż| = 2 at the rest height
    r = cs.verify_safety(
        bag, {"fast": [zd**4 - 16.0]}, inner=E, degree=2, max_iters=1, rho_max=0.8 * bound
    )
    assert r.stats["first_contact"]["fast"] == pytest.approx(bound, rel=1e-6)
    assert r.verified, r.reason
    cond = next(c for c in r.solution.program.records if c.name == "V ≥ 1 on unsafe set fast")
    assert "weighted" in cond.original.equation


# ---------------------------------------------------------------- perching glider (§V-C)


@pytest.fixture(scope="module")
def glider():
    return perching_glider()


def _glider_states(glider, n, seed, spread=(np.pi, 4.0)):
    rng = np.random.default_rng(seed)
    Q = glider.q0 + rng.uniform(-spread[0], spread[0], (n, 2))
    V = rng.uniform(-spread[1], spread[1], (n, 2))
    return Q, V


def test_rational_foot_force_is_cleared_exactly(glider):
    """The cleared numerator of ‖F‖² − L² (F = N/D, D = det H > 0) divided by D² equals the
    overload computed directly: v̇ = H⁻¹(−C) numerically, the centres of mass' accelerations
    by central differences along q + v t + ½ v̇ t², F = Σ m r̈ + M g ẑ."""
    p = glider.parameters
    num, den = foot_overload(glider)
    ((u,),) = unsafe_polynomials(glider, {"foot": [num / den]}).values()
    Q, V = _glider_states(glider, 400, 3)
    H = compile_function(glider, glider.H.ravel())(Q, V).reshape(-1, 2, 2)
    C = compile_function(glider, glider.C)(Q, V)
    A = np.linalg.solve(H, -C[..., None])[..., 0]

    def com(q):
        t1, t12 = q[:, 0], q[:, 0] + q[:, 1]
        leg = np.column_stack([np.sin(t1), -np.cos(t1)])
        boom = np.column_stack([np.sin(t12), -np.cos(t12)])
        return p["m_leg"] * 0.5 * p["l_leg"] * leg + p["m_body"] * (
            p["l_leg"] * leg - p["c_body"] * boom
        )

    h = 1e-4
    at = lambda t: com(Q + V * t + 0.5 * A * t * t)
    F = (at(h) - 2 * at(0.0) + at(-h)) / h**2 + [0.0, p["g"] * (p["m_leg"] + p["m_body"])]
    direct = np.sum(F**2, axis=1) - p["foot_force_limit"] ** 2
    X = glider.poly.states(Q, V)
    cleared = evaluate(u, glider.poly.x, X) / evaluate(glider.poly.convert(den), glider.poly.x, X)
    assert np.allclose(cleared, direct, rtol=1e-5, atol=1e-5 * np.max(np.abs(direct)))
    assert np.all(np.sign(cleared) == np.sign(direct))


def test_lifted_conditions_are_the_cleared_ones_over_det_H(glider):
    """At sampled states (z = H⁻¹f solved), each lifted condition's p times det H equals the
    cleared condition's p, for a random V."""
    pm = glider.poly
    rng = np.random.default_rng(5)
    V, dec = candidate(glider, 3)
    V = Polynomial({m: Expression(rng.normal()) for m in V.monomial_to_coefficient_map()})
    Q, Vv = _glider_states(glider, 50, 6)
    X = pm.states(Q, Vv)
    D = evaluate(pm.detH, pm.x, X)
    for lifted, cleared in zip(
        lyapunov_conditions(glider, V, positivity=None, lift=lifted_variables(glider)),
        lyapunov_conditions(glider, V, positivity=None),
    ):
        assert lifted.name == cleared.name
        n = len(pm.x)
        z_ids = {z.get_id() for z in lifted.auxiliary}
        z_cols = [i for i, x in enumerate(lifted.indeterminates) if x.get_id() in z_ids]
        H = np.array([[evaluate(pm.H[i, j], pm.x, X) for j in range(2)] for i in range(2)])
        # H z = f: the binding equalities at z = 0 give −f
        W = np.zeros((len(X), len(lifted.indeterminates)))
        W[:, :n] = X
        f = -np.column_stack(
            [evaluate(h, lifted.indeterminates, W) for h in lifted.equalities[:2]]
        )
        W[:, z_cols] = np.linalg.solve(H.transpose(2, 0, 1), f[..., None])[..., 0]
        assert np.allclose(
            evaluate(lifted.p, lifted.indeterminates, W) * D,
            evaluate(cleared.p, pm.x, X),
            rtol=1e-8,
            atol=1e-10,
        )


def _direct_foot_force(glider, Q, V):
    N, D = foot_force(glider)
    n0, n1, d = compile_function(glider, [N[0], N[1], D])(Q, V).T
    return np.hypot(n0, n1) / d


def test_foot_force_cover_holds_the_force_set(glider):
    """Every sampled state whose foot force (evaluated directly, N/D) reaches the limit L lies
    in a piece of the half-plane cover, and a piece holds no state below L cos(π/K)."""
    L = glider.parameters["foot_force_limit"]
    for K in (4, 64):
        cover = foot_overload_cover(glider, pieces=K)
        pieces = proved_polynomials(glider, {"F": cover})
        assert len(pieces) == K and all(len(us) == 1 for us in pieces.values())
        Q, V = _glider_states(glider, 20_000, 11)
        X = glider.poly.states(Q, V)
        u = np.column_stack([evaluate(us[0], glider.poly.x, X) for us in pieces.values()])
        force = _direct_foot_force(glider, Q, V)
        over = force >= L
        assert over.sum() > 1000 and np.all(u[over].max(axis=1) >= 0)
        assert np.all(force[u.max(axis=1) >= 0] >= L * np.cos(np.pi / K) * (1 - 1e-9))
        assert np.any((u.max(axis=1) >= 0) & ~over)  # conservative, not exact
    with pytest.raises(cs.ModelError, match="pieces ≥ 3"):
        foot_overload_cover(glider, pieces=2)
    with pytest.raises(cs.ModelError, match="at least one piece"):
        Cover(exact=(nose_gap(glider),), pieces=())


@pytest.mark.slow
def test_glider_foot_force_set_is_proved_by_its_cover(glider):
    """Both failure modes, the foot-force set through a 16-piece cover: a small G_I verifies
    (every piece proved, the result records the pieces), and G_I past the force set's first
    contact is not verified (an 8-piece cover; `make test-slow` runs the 64-piece default)."""
    sets = {
        "nose": unsafe_sets(glider)["nose"],
        "foot force": foot_overload_cover(glider, pieces=16),
    }
    r = cs.verify_safety(glider, sets, degree=3, quadratic_in_v=True, max_iters=1, rho_max=0.02)
    assert r.verified, r.reason
    assert r.stats["energy_levels"]["foot force"] < r.stats["energy_levels"]["nose"]
    assert sorted(r.stats["unsafe_margins"]) == ["foot force", "nose"]
    assert r.stats["binding"] == "foot force"
    assert sorted(n for n, _ in r.claim.unsafe) == sorted(
        ["nose"] + [f"foot force [{k}/16]" for k in range(16)]
    )
    # 0.246: where G_I(ρ) first meets the foot-force set (`first_contact`: sampled starts
    # and SLSQP; docs/benchmarks.md, "Perching glider, safety (34)"); the trial is 20 % past it
    bad = cs.verify_safety(
        glider,
        {"foot force": foot_overload_cover(glider, pieces=8)},
        degree=3,
        quadratic_in_v=True,
        max_iters=1,
        rho_max=1.2 * 0.246,
    )
    assert bad.stats["first_contact"]["foot force"] == pytest.approx(0.246, abs=0.003)
    assert not bad.verified


def test_glider_escape_bound_is_a_start_that_reaches_an_unsafe_set(glider):
    """The simulated bound is the g_I of a start in G_I(ρ) ∩ A whose trajectory, simulated
    again, reaches the nose or the force limit (evaluated directly, N/D) — below the
    first-contact bound 0.246 and above the energy's 0.040; no start in G_I(0.03), which the
    energy-degree V certifies, escapes."""
    sets = unsafe_sets(glider, pieces=4)
    r = escape_bound(glider, sets, 0.25, n=300, rounds=2, T=1.0, workers=1)
    assert 0.04 < r.rho < 0.25 and r.unsafe in sets and len(r.rounds) == 2
    q0, v0 = np.array(r.q0), np.array(r.v0)
    g_I = compile_function(glider, [glider.shapes["inner"], glider.contacts[0].phi])
    level, phi = g_I(q0[None], v0[None])[0]
    assert level == pytest.approx(r.rho) and phi >= 0
    tr = simulate(glider, q0, v0, T=1.0)
    gap = compile_function(glider, [nose_gap(glider)])(tr.q, tr.v)[:, 0]
    force = _direct_foot_force(glider, tr.q, tr.v)
    assert np.any((gap <= 0) | (force >= glider.parameters["foot_force_limit"]))
    safe = escape_bound(glider, sets, 0.03, n=300, rounds=1, T=1.0, workers=1)
    assert safe.rho == np.inf and safe.q0 is None and safe.rounds == ((0.03, 300, 0),)
    with pytest.raises(cs.ContactSOSError, match="n, rounds"):
        escape_bound(glider, sets, 0.03, n=0)


def test_escape_bound_interrupted_keeps_its_rounds(glider):
    said = []

    def stop(message):  # Ctrl-C after the first round's report
        said.append(message)
        if len(said) == 1:
            raise KeyboardInterrupt

    r = escape_bound(
        glider, unsafe_sets(glider, pieces=4), 0.25, n=100, T=0.5, workers=1, progress=stop
    )
    assert r.interrupted and len(r.rounds) == 1 and "interrupted" in r.summary()


SAFETY_ARGS = [
    "verify-safety",
    "perching-glider",
    "--unsafe",
    "nose",
    "--max-iters",
    "1",
    "--rho-max",
    "0.02",
]


@pytest.mark.slow
def test_cli_verify_safety_with_an_energy_G_O(capsys):
    """≈ 2 min: one glider trial on G_O = {E ≤ 0.1 J}; G_O itself is covered fast on the
    bean bag (`test_unsafe_set_is_proved_on_G_O`)."""
    assert main(SAFETY_ARGS + ["--outer-energy", "0.1"]) == 0
    assert "verified" in capsys.readouterr().out


def test_cli_verify_safety_refuses_bad_outer_energy_and_rho_max(capsys):
    assert main(SAFETY_ARGS + ["--outer-energy", "-1"]) == 2
    assert "--outer-energy -1" in capsys.readouterr().err
    assert main(SAFETY_ARGS[:-1] + ["-0.5"]) == 2
    assert "rho_max = -0.5" in capsys.readouterr().err


@pytest.fixture(scope="module")
def glider_both(glider):
    """Program (34) with both failure modes, the foot-force set by its 64-piece cover."""
    return cs.verify_safety(
        glider, unsafe_sets(glider), degree=3, quadratic_in_v=True, max_iters=8
    )


@pytest.mark.slow
def test_glider_energy_degree_V_recovers_the_foot_force_energy_bound(glider, glider_both):
    """With the foot force binding (its energy level 0.0756 J < the nose's 0.142 J), the
    energy-degree V verifies within a few percent of the largest G_I inside it, and no
    sampled state with V < 1 is in either set (the force evaluated directly, N/D)."""
    st = glider_both.stats
    assert glider_both.verified, glider_both.reason
    # 0.0756 J: the least energy above the rest on the foot-force set, against the nose
    # set's 0.142 J (docs/benchmarks.md, "Perching glider, safety (34)"; docs/results.md)
    assert st["energy_levels"]["foot force"] == pytest.approx(0.0756, abs=0.001)
    assert 0.95 * st["energy_rho"] <= glider_both.rho <= 1.05 * st["energy_rho"]
    Q, V = _glider_states(glider, 200_000, 8, spread=(1.0, 3.0))
    X = glider.poly.states(Q, V)
    inside = (evaluate(glider_both.V, glider.poly.x, X) < 1) & glider_both.admissible(Q, V)
    gap = compile_function(glider, [nose_gap(glider)])(Q, V)[:, 0]
    force = _direct_foot_force(glider, Q, V)
    L = glider.parameters["foot_force_limit"]
    assert inside.sum() > 1000
    assert not np.any(inside & ((gap <= 0) | (force >= L)))


@pytest.mark.slow
def test_glider_general_quartic_with_an_energy_G_O_beats_the_energy(glider):
    """§V-C's quartic: with G_O = {E ≤ 0.1 J} a general quartic V verifies ρ = 0.041, past
    the exact energy bound 0.0404 (no energy level certifies it); its certified set holds
    states above the largest safe energy level and none in either set (the force evaluated
    directly, N/D). ≈ 18 min."""
    r = cs.verify_safety(
        glider,
        unsafe_sets(glider),
        outer=(1 / 0.1) * glider.poly.energy,
        degree=4,
        rho_max=0.041,
        max_iters=1,
    )
    assert r.verified, r.reason
    # 0.041: the measured bracket [0.041, 0.042]; 0.0404: the largest ρ with G_I(ρ) ∩ A
    # inside {E < 0.0756 J} (docs/benchmarks.md, "Perching glider, safety (34)")
    assert r.rho > r.stats["energy_rho"] == pytest.approx(0.0404, abs=0.0005)
    Q, V = _glider_states(glider, 400_000, 9, spread=(0.8, 4.0))
    X, pm = glider.poly.states(Q, V), glider.poly
    inside = (evaluate(r.V, pm.x, X) < 1) & (evaluate(r.g_O, pm.x, X) <= 1) & r.admissible(Q, V)
    E = evaluate(pm.energy, pm.x, X)
    assert np.any(inside & (E > r.stats["energy_level"]))
    gap = compile_function(glider, [nose_gap(glider)])(Q, V)[:, 0]
    force = _direct_foot_force(glider, Q, V)
    assert not np.any(inside & ((gap <= 0) | (force >= glider.parameters["foot_force_limit"])))


def test_glider_nose_set_meeting_G_I_is_infeasible(glider):
    """Past the nose's first-contact bound G_I(ρ) ∩ A meets the nose set: not verified."""
    sets = {"nose": unsafe_sets(glider)["nose"]}
    # 0.179: where G_I(ρ) first meets the nose set (`first_contact`; docs/benchmarks.md,
    # "Perching glider, safety (34)"); the trial is 20 % past it
    r = cs.verify_safety(
        glider, sets, degree=3, quadratic_in_v=True, max_iters=1, rho_max=1.2 * 0.179
    )
    assert r.stats["first_contact"]["nose"] == pytest.approx(0.179, abs=0.002)
    assert not r.verified and r.history[0].status in ("infeasible", "numerical error")


@pytest.fixture(scope="module")
def glider_safe(glider):
    return cs.verify_safety(
        glider, {"nose": unsafe_sets(glider)["nose"]}, degree=3, quadratic_in_v=True, max_iters=8
    )


@pytest.mark.slow
def test_glider_energy_degree_V_recovers_the_energy_bound(glider_safe):
    """§V-C: a V of the energy's degree verifies the largest G_I(ρ) inside the largest energy
    level that meets no unsafe set — within a few percent."""
    st = glider_safe.stats
    assert glider_safe.verified, glider_safe.reason
    assert st["lift"] and st["tightest"] == "nose"
    assert 0.95 * st["energy_rho"] <= glider_safe.rho <= st["first_contact"]["nose"]
    assert glider_safe.rho <= 1.05 * st["energy_rho"]


@pytest.mark.slow
def test_glider_no_state_below_level_one_hits_the_nose(glider, glider_safe):
    Q, V = _glider_states(glider, 200_000, 7, spread=(1.0, 3.0))
    X = glider.poly.states(Q, V)
    inside = (evaluate(glider_safe.V, glider.poly.x, X) < 1) & glider_safe.admissible(Q, V)
    gap = compile_function(glider, [nose_gap(glider)])(Q, V)[:, 0]
    assert inside.sum() > 1000 and not np.any(inside & (gap <= 0))


@pytest.mark.slow
def test_glider_figure5_slices(glider, glider_safe, tmp_path):
    """Fig. 5: both slices are written; on them the verified component misses the nose set
    and the tail-on-wall slice lies on φ = 0."""
    nose = {"nose": unsafe_sets(glider)["nose"]}
    slices = figure5_slices(glider)
    path = save_safety_slices(
        glider_safe, str(tmp_path / "fig5.png"), slices, nose, glider_safe.stats["energy_level"]
    )
    assert (tmp_path / "fig5.png").stat().st_size > 10_000 and path.endswith("fig5.png")
    ((u,),) = unsafe_polynomials(glider, nose).values()
    for spec in slices:
        d = slice_grid(glider_safe, spec["axes"], through=spec.get("through"), n=101)
        assert d["verified"].sum() > 100
        assert not np.any(d["verified"].ravel() & (evaluate(u, glider.poly.x, d["x"]) >= 0))
    on_wall = slice_grid(glider_safe, slices[0]["axes"], through=slices[0]["through"], n=21)
    assert np.allclose(evaluate(glider.poly.phi[0], glider.poly.x, on_wall["x"]), 0, atol=1e-12)


def test_safety_certificate_file_is_rechecked_from_the_file(safe, tmp_path):
    """`contactsos check` on a (34) certificate: the unsafe sets are recorded in the file,
    so every condition is re-expanded from the model and re-proved without a solver."""
    from contactsos.trust import check_file

    path = safe.save(tmp_path / "bag_safety.json")
    report = check_file(path, n_samples=2000)
    assert report.verified, report.summary()
    assert any(c.name.startswith("V ≥ 1 on unsafe set high") for c in report.conditions)


@pytest.mark.slow
def test_glider_safety_file_is_rechecked_with_lifted_conditions(glider_safe, tmp_path):
    """The glider's (34) certificate (H⁻¹ lifted, growth-weighted unsafe set) re-proved from
    its file alone."""
    from contactsos.trust import check_file

    report = check_file(glider_safe.save(tmp_path / "glider.json"), n_samples=5000)
    assert report.verified, report.summary()
