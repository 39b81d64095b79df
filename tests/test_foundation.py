"""Issue 2: model, conditions, SOS layer, global verification on the bean bag."""

import dataclasses

import numpy as np
import pytest
from pydrake.symbolic import Polynomial, Variable, cos, sqrt

import contactsos as cs
from contactsos.analysis.certify import certify
from contactsos.conditions import Condition, lyapunov_conditions
from contactsos.examples import rimless_wheel
from contactsos.sos import SOSProblem, Status, compile_problem
from contactsos.sos.check import check_solution


def test_bean_bag_energy_verifies(bean_bag_energy):
    r = bean_bag_energy
    assert r.verified and r.status is Status.SOLVED
    assert all(row["sos_passed"] and row.get("sample_passed", True) for row in r.report())


def test_bean_bag_quartic_search_verifies(bean_bag_system):
    r = cs.verify_global(bean_bag_system, degree=4)
    assert r.verified
    assert r.V.TotalDegree() <= 4
    # V vanishes at the rest and is positive away from it on A
    assert abs(r.value([0, 0], [0, 0])) < 1e-9
    assert r.value([0, 0.5], [0.3, -0.2]) > 0


@pytest.mark.parametrize("which", ["double potential", "kinetic only"])
def test_wrong_V_is_rejected_and_named(bean_bag_system, which):
    bag = bean_bag_system
    (y, z), (yd, zd) = bag.q, bag.v
    m, g = bag.parameters["m"], bag.parameters["g"]
    V = 0.5 * m * (yd**2 + zd**2) + (2 * m * g * z if which == "double potential" else 0)
    r = cs.verify_global(bag, V)
    assert not r.verified
    assert "continuous dynamics" in r.failing
    if which == "kinetic only":
        assert "V positive" in r.failing


def test_bean_bag_conditions_match_paper(bean_bag_system):
    """(36): −∇Vᵀ[v; v̇] = −mgż + mgż = 0; (37) at λ_T = ∓μ: −ż ± μ ẏ."""
    bag = bean_bag_system
    pm = bag.poly
    conds = {c.name: c for c in lyapunov_conditions(bag, pm.energy)}
    assert all(
        abs(c.Evaluate()) < 1e-12
        for c in conds["continuous dynamics"].p.monomial_to_coefficient_map().values()
    )
    mu = bag.parameters["mu"]
    yd, zd = pm.velocities
    for name, lam in (("impact at ground, slip +", -mu), ("impact at ground, slip −", mu)):
        expected = Polynomial(-zd - lam * yd)
        diff = conds[name].p - expected
        assert all(abs(c.Evaluate()) < 1e-12 for c in diff.monomial_to_coefficient_map().values())
    # the paper's literal form keeps λ_T as an indeterminate with (22)–(24)
    lit = [
        c
        for c in lyapunov_conditions(bag, pm.energy, friction="indeterminate")
        if c.kind == "contact"
    ]
    assert len(lit) == 1 and len(lit[0].indeterminates) == 4 and len(lit[0].equalities) == 2


def test_literal_friction_form_also_verifies(bean_bag_system):
    r = cs.verify_global(bean_bag_system, "energy", friction="indeterminate")
    assert r.verified


def test_unstable_equilibrium_not_verified():
    th, thd = Variable("th"), Variable("thd")
    m, l, g = 1.0, 1.0, 9.81  # inverted pendulum, no contact: U = m g l cos θ
    sys = cs.from_lagrangian(
        [th], [thd], 0.5 * m * l**2 * thd**2, m * g * l * cos(th), [], angles=[th], name="inverted"
    )
    for degree in (2, 4):
        assert not cs.verify_global(sys, degree=degree).verified
    assert not cs.verify_global(sys, "energy").verified


def test_equilibrium_checks():
    y, z, yd, zd = (Variable(n) for n in ("y", "z", "yd", "zd"))
    base = dict(q=[y, z], v=[yd, zd], H=[[1, 0], [0, 1]], ignore=[y])
    ground = [cs.Contact(phi=z, tangent=y, mu=0.5, name="ground")]
    with pytest.raises(cs.ModelError, match="not an equilibrium"):  # hovering mass
        cs.ContactSystem(C=[0, 9.81], contacts=ground, equilibrium={y: 0, z: 1.0}, **base)
    with pytest.raises(cs.ModelError, match="tensile"):  # gravity pulls away from the floor
        cs.ContactSystem(C=[0, -9.81], contacts=ground, equilibrium={y: 0, z: 0.0}, **base)
    with pytest.raises(cs.ModelError, match="friction"):  # a slope steeper than μ allows
        cs.ContactSystem(C=[5.0, 9.81], contacts=ground, equilibrium={y: 0, z: 0.0}, **base)
    with pytest.raises(cs.ModelError, match="penetrates"):
        cs.ContactSystem(C=[0, 9.81], contacts=ground, equilibrium={y: 0, z: -0.1}, **base)


def test_bad_inputs_raise_typed_errors(bean_bag_system):
    y, z, yd, zd = (Variable(n) for n in ("y", "z", "yd", "zd"))
    with pytest.raises(cs.ModelError, match="μ"):
        cs.Contact(phi=z, tangent=y, mu=-0.1)
    with pytest.raises(cs.ModelError, match="2×2"):
        cs.ContactSystem(
            [y, z], [yd, zd], [[1, 0, 0]], [0, 9.81], [cs.Contact(phi=z, tangent=y, mu=0.5)]
        )
    with pytest.raises(cs.ModelError, match="sqrt"):
        cs.ContactSystem(
            [y, z],
            [yd, zd],
            [[1, 0], [0, 1]],
            [0, 9.81 + 0.01 * sqrt(z + 1) - 0.01],
            [cs.Contact(phi=z, tangent=y, mu=0.5)],
            ignore=[y],
        ).poly
    with pytest.raises(cs.SolverError, match="available"):
        cs.verify_global(bean_bag_system, "energy", solver="gurobi-magic")


def _sos_problem(p, xs):
    return SOSProblem([Condition("p SOS", "test", p, (), (), tuple(xs))])


def test_motzkin_negative_control():
    """Motzkin is nonnegative but not SOS; times (x² + y² + 1) it is SOS."""
    x, y = Variable("x"), Variable("y")
    M = Polynomial(x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1)
    sol = compile_problem(_sos_problem(M, [x, y])).solve("clarabel")
    assert not certify(sol, n_samples=1000).verified
    sol2 = compile_problem(_sos_problem(M * Polynomial(x**2 + y**2 + 1), [x, y])).solve()
    assert certify(sol2, n_samples=1000).verified


def test_perturbed_certificate_fails_check(bean_bag_system, bean_bag_energy):
    """A Gram entry pushed negative fails without projection; a perturbed coefficient of the
    certified polynomial fails even after projection (the identity is recomputed)."""
    import dataclasses

    from contactsos.sos.check import check_record

    bag, r = bean_bag_system, bean_bag_energy
    sol = r.solution
    assert check_solution(sol).passed
    bad_x = sol.x.copy()
    rec = next(rr for rr in sol.program.records if rr.sigma0 is not None)
    bad_x[sol.program.prog.FindDecisionVariableIndex(rec.sigma0.gram[0, 0])] -= 5.0
    bad = dataclasses.replace(sol, x=bad_x)
    assert not check_solution(bad, do_project=False).passed
    env = {v.get_id(): val for v, val in zip(sol.program.prog.decision_variables(), sol.x)}
    z = bag.poly.x[0]
    wrong = dataclasses.replace(
        rec,
        condition=dataclasses.replace(
            rec.condition, p=rec.condition.p + Polynomial(-1e-3 * z * z)
        ),
    )
    assert check_record(rec, env).passed
    assert not check_record(wrong, env).passed


def test_solver_success_is_read_from_its_status(bean_bag_energy):
    r = bean_bag_energy
    sol = r.solution
    import dataclasses

    inaccurate = dataclasses.replace(sol, status=Status.INACCURATE, raw_status="AlmostSolved")
    v = certify(inaccurate)
    assert not v.verified and "inaccurate" in v.reason


@pytest.mark.parametrize("solver", ["csdp", "scs"])
def test_other_solvers_do_not_crash(bean_bag_system, solver):
    r = cs.verify_global(bean_bag_system, "energy", solver=solver)
    assert r.status in set(Status)  # a status, never a crashed caller
    if r.verified:
        assert r.status is Status.SOLVED


def test_drake_clarabel_agrees_with_the_package_backend(bean_bag_system):
    """`sos.conic` hands Clarabel the standard form Drake builds: same verdict, same V."""
    bag = bean_bag_system
    a = cs.verify_global(bag, degree=4)
    b = cs.verify_global(bag, degree=4, solver="clarabel-drake")
    assert a.verified and b.verified
    x = dict(zip(bag.q, bag.q0)) | {bag.q[1]: 0.3}
    assert a.value(x, [0.2, -0.1]) == pytest.approx(b.value(x, [0.2, -0.1]), rel=1e-4, abs=1e-6)


def test_package_backend_reads_infeasibility_and_refuses_other_cones():
    from pydrake.solvers import MathematicalProgram

    from contactsos.sos.solvers import run_solver

    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(2)
    prog.AddLinearConstraint(x[0] + x[1] >= 2)
    prog.AddBoundingBoxConstraint(-np.inf, 0.5, x)
    assert run_solver(prog, "clarabel")[0] is Status.INFEASIBLE
    prog.AddLorentzConeConstraint(np.array([x[0] + 3.0, x[1]], dtype=object))
    with pytest.raises(cs.SolverError, match="clarabel-drake"):
        run_solver(prog, "clarabel", isolate=False)
    assert run_solver(prog, "clarabel-drake")[0] is Status.INFEASIBLE


def test_rimless_wheel_model():
    w = rimless_wheel()
    pm = w.poly
    assert [x.get_name() for x in pm.x] == ["z~", "s_theta", "w_theta", "xd", "zd", "thetad"]
    # φ at the rest is zero for both feet, positive when lifted
    x0 = pm.state(w.q0, np.zeros(3))
    assert all(
        abs(float(p.Evaluate({v: val for v, val in zip(pm.x, x0)}))) < 1e-12 for p in pm.phi
    )
    assert not cs.verify_global(w, "energy").verified  # energy is not positive on all of A


def test_multiplier_degree_override_raises_the_identity_degree(bean_bag_system, bean_bag_energy):
    from contactsos.sos import Putinar

    bag, auto = bean_bag_system, bean_bag_energy
    bumped = cs.verify_global(
        bag, "energy", certificates={"impact at ground, slip +": Putinar(degree=6)}
    )
    assert auto.verified and bumped.verified
    size = {
        r.name: len(r.sigma0.basis)
        for r in bumped.solution.program.records
        if r.sigma0 is not None
    }
    size0 = {
        r.name: len(r.sigma0.basis) for r in auto.solution.program.records if r.sigma0 is not None
    }
    assert size["impact at ground, slip +"] > size0["impact at ground, slip +"]
    with pytest.raises(ValueError, match="no condition"):
        cs.verify_global(bag, "energy", certificates={"continuous": Putinar(degree=6)})


def test_graded_cap_holds_multipliers_to_the_condition_degree():
    """p = 2 − v² ≥ 0 on {1 − v⁴ ≥ 0}: p is not SOS, but p = σ₀ + ½(1 − v⁴) is (σ₀'s v⁴
    cancels the multiplier's). Capping the v-degree at p's (CompileOptions.graded) removes
    that multiplier and σ₀'s v²: a restriction, and this program is no longer verified."""
    from contactsos.sos import CompileOptions

    v = Variable("v")
    cond = Condition(
        "toy",
        "test",
        Polynomial(2 - v**2),
        (Polynomial(1 - v**4),),
        (),
        (v,),
        labels=("1 − v⁴ ≥ 0",),
    )
    free = compile_problem(SOSProblem([cond]))
    capped = compile_problem(SOSProblem([cond]), CompileOptions(graded=((v.get_id(),),)))
    assert capped.size.decision_variables < free.size.decision_variables
    assert max(m.total_degree() for m in capped.records[0].sigma0.basis) == 1
    assert certify(free.solve(), n_samples=1000).verified
    assert not certify(capped.solve(), n_samples=1000).verified


def test_presolve_eliminates_an_equality_only_when_the_degree_does_not_grow():
    """z = s³ (a Taylor-expanded gap φ = 0) is kept as an equality; z = 2s is substituted."""
    from contactsos.conditions import Condition
    from contactsos.sos import CompileOptions
    from contactsos.sos.program import presolve

    z, s = Variable("z"), Variable("s")
    p = Polynomial(z * z + s * s)
    for rest, kept in ((s**3, True), (2 * s, False)):
        cond = Condition(
            "toy", "test", p, (), (Polynomial(z - rest),), (z, s), eq_labels=("φ = 0",)
        )
        pre, eliminated, _ = presolve(cond, CompileOptions())
        assert (len(pre.equalities) == 1) is kept and bool(eliminated) is not kept
        assert pre.p.TotalDegree() == 2


def test_facial_reduction_and_centring():
    """p = x⁴ + x²y² over the basis (x, y, x², xy, y²) (no Newton pruning): the diagonals
    of x, y, y² are forced to 0 (p has no x², y², y⁴), so the program has no interior.
    face_of finds them; on the face (x², xy) the centred program has a margin (Q = I) and
    is SOLVED with a strict check."""
    from contactsos.sos import CompileOptions
    from contactsos.sos.program import face_of

    x, y = Variable("x"), Variable("y")
    problem = _sos_problem(Polynomial(x**4 + x**2 * y**2), [x, y])
    plain = CompileOptions(newton=False)
    sol = compile_problem(problem, plain).solve()
    zeros = {m for name, label, m in face_of(sol)}
    assert zeros == {"x", "y", "y^2"}
    face = dataclasses.replace(plain, face=face_of(sol), center=1e-3)
    prog = compile_problem(problem, face)
    assert prog.size.psd_blocks == (2,)
    centred = prog.solve()
    check = check_solution(centred)
    assert centred.status is Status.SOLVED and check.passed
    assert check.conditions[0].margin >= 1e-3 * (1 - 1e-6)


def test_sampling_moves_angles_onto_an_angle_only_equality():
    """A gap φ(θ) = 0 in the angle alone (a pendulum against a wall): samples are moved
    along the circle onto it, so the condition is really sampled; a false p is caught."""
    from contactsos.sampling import sample_condition

    s, w, v = Variable("s"), Variable("w"), Variable("v")
    on_wall = Polynomial(s - 0.5)  # sin θ = 1/2
    ok = sample_condition("toy", Polynomial(v * v), [], [on_wall], [s, w, v], [(s, w)], n=2000)
    assert ok.samples >= 2000 and ok.passed
    assert abs(ok.worst_point[0] - 0.5) < 1e-9
    bad = sample_condition(
        "toy", Polynomial(1 - 2 * w), [Polynomial(w - 0.5)], [on_wall], [s, w, v], [(s, w)], n=2000
    )  # θ = 5π/6: w = 1 + √3/2
    assert bad.samples > 0 and not bad.passed


def test_a_small_inner_set_is_sampled_in_its_own_box():
    """{100x² + 100y² + 100w ≤ 1} (w = 1 − cos θ) fills < 0.1 % of the unit box; inside its
    own box (`inner_box`: x, y to ±0.1, θ to its bound) the full sample count is reached at
    once."""
    from contactsos.sampling import inner_box, sample_condition

    x, y, s, w = Variable("x"), Variable("y"), Variable("s"), Variable("w")
    g = Polynomial(1 - 100 * x * x - 100 * y * y - 100 * w)
    box = inner_box(g, [x, y, s, w], [(s, w)], {})
    assert box[x.get_id()] == pytest.approx(0.1)
    assert np.arccos(0.99) <= box[s.get_id()] <= 1.01 * np.arccos(0.99)  # w ≤ 0.01 inside
    check = sample_condition(
        "toy",
        Polynomial(1.0 + 0 * x),
        [g],
        [],
        [x, y, s, w],
        [(s, w)],
        n=5000,
        half_widths=box,
        batches=1,
    )
    assert check.samples >= 5000 * 0.3
    wrong = sample_condition(
        "toy",
        Polynomial(0.5 - 100 * x * x),
        [g],
        [],
        [x, y, s, w],
        [(s, w)],
        n=5000,
        half_widths=box,
        batches=1,
    )
    assert wrong.samples > 0 and not wrong.passed  # p < 0 near x = ±0.1 is caught


def test_a_set_thin_in_its_box_is_sampled_inside_its_ellipsoid_and_cuts():
    """{Σx_i² + 4w ≤ 1} ∩ {x₀ ≥ 0.8 ± 0.5 s} (a body lifted above two feet, w = 1 − cos θ)
    fills < 10⁻³ of its box, where rejection keeps next to nothing; drawn inside the ellipsoid's
    slice and on x₀'s cut chord, every kept point is in the set, they span the cut, and a
    p negative on a thin part of it is caught."""
    from contactsos.poly import compile_polynomial
    from contactsos.sampling import _admissible_draws, _draw, sample_condition

    xs = [Variable(f"x{i}") for i in range(6)]
    s, w = Variable("s"), Variable("w")
    variables = [*xs, s, w]
    ellipsoid = Polynomial(1 - sum(x * x for x in xs) - 4 * w)
    feet = [Polynomial(xs[0] - 0.8 + 0.5 * s), Polynomial(xs[0] - 0.8 - 0.5 * s)]
    box = {x.get_id(): 1.0 for x in xs} | {s.get_id(): np.arccos(0.75)}
    rng = np.random.default_rng(0)
    X = _admissible_draws(variables, [(s, w)], [ellipsoid, *feet], [], (), box, 20_000, rng)()
    inside = lambda P: np.all(
        [compile_polynomial(g, variables)(P) >= 0 for g in (ellipsoid, *feet)], axis=0
    )
    in_box = np.sum(inside(_draw(variables, [(s, w)], box, 20_000, rng)))
    assert len(X) >= 200 and in_box <= len(X) / 20
    for g in (ellipsoid, *feet):
        assert np.min(compile_polynomial(g, variables)(X)) >= -1e-12
    assert np.min(X[:, 0]) < 0.81 and np.max(X[:, 0]) > 0.95
    args = ([ellipsoid, *feet], [], variables, [(s, w)])
    wrong = sample_condition("toy", Polynomial(1 - 1.2 * xs[0]), *args, n=2000, half_widths=box)
    assert wrong.samples > 0 and not wrong.passed  # p < 0 where x₀ > 0.83
    right = sample_condition("toy", Polynomial(xs[0] - 0.8), *args, n=2000, half_widths=box)
    assert right.passed


def test_slices_and_cuts_come_only_from_inequalities_the_move_leaves_alone():
    """An ellipsoid or a cut in a column (or angle) that is then moved onto an equality
    would be judged before the move: {y² ≤ 1, y + z ≥ 2.5, z = 3} (y ∈ [−0.5, 1]) was
    "not sampled", and {y² ≤ s, s = sin 0.5} only drawn where |y| ≤ 0.32 (a helper's
    attack). Both must catch their p < 0."""
    import math

    from contactsos.sampling import sample_condition

    y, z, s, w = Variable("y"), Variable("z"), Variable("s"), Variable("w")
    cut = sample_condition(
        "cut",
        Polynomial(y),
        [Polynomial(1 - y * y), Polynomial(y + z - 2.5)],
        [Polynomial(z - 3)],
        [y, z],
        [],
        n=5000,
    )
    assert cut.samples > 0 and not cut.passed  # p = y < 0 on [−0.5, 0)
    turned = sample_condition(
        "slice",
        Polynomial(0.3 - y * y),
        [Polynomial(s - y * y)],
        [Polynomial(s - math.sin(0.5))],
        [y, s, w],
        [(s, w)],
        n=5000,
        half_widths={s.get_id(): 0.1},
    )
    assert turned.samples > 0 and not turned.passed  # p < 0 where y² > 0.3


def test_least_norm_correction_is_the_pseudo_inverse_on_rank_deficient_systems():
    """The factorised correction (pivoted Cholesky of AAᵀ on unit rows) equals the
    least-norm solution A⁺r when rows repeat, a badly scaled row still meets r, and a row
    nearly parallel to another (a near-null direction of AAᵀ) with an inconsistent r is
    left unmet rather than amplified into a large correction, as A⁺ would."""
    import numpy as np
    import scipy.sparse as sp

    from contactsos.sos.check import least_norm_correction

    rng = np.random.default_rng(3)
    B = sp.random(40, 120, density=0.05, random_state=4, format="csr")
    A = sp.vstack([B, B[:5] * 2.0, B[7:8] * 1e6]).tocsr()
    r = A @ rng.normal(size=120)
    d = least_norm_correction(A, r)
    assert np.allclose(d, np.linalg.pinv(A.toarray()) @ r, atol=1e-9)
    assert np.max(np.abs(A @ d - r)) <= 1e-9 * np.max(np.abs(r))
    near = sp.csr_matrix(np.array([[1.0, 0.0, 0.0], [1.0, 1e-9, 0.0], [0.0, 0.0, 1.0]]))
    r = np.array([1.0, 1.0 + 1e-6, 2.0])
    d = least_norm_correction(near, r)
    assert np.linalg.norm(np.linalg.pinv(near.toarray()) @ r) > 500  # A⁺ amplifies
    assert np.allclose(d, [1.0, 0.0, 2.0]) and abs((near @ d - r)[1]) < 2e-6
