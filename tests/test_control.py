"""Issue 7: control design by Algorithm 1 (§IV-D, (35)) on the wall pendulum, with a
closed-loop simulation of the designed controller and the negative cases. Certificates here
rest on SAMPLES sampled points per condition (the library's default is N_SAMPLES), to keep
the file fast."""

import json

import numpy as np
import pytest
from pydrake.symbolic import Polynomial, sin

import contactsos as cs
from contactsos.analysis.common import degree_in
from contactsos.analysis.control import (
    certify_controller,
    closed_loop_problem,
    controller_function,
    controller_polynomials,
    input_parities,
    load_checkpoint,
)
from contactsos.certificate import digest
from contactsos.examples import balancing_robot, bean_bag, wall_pendulum
from contactsos.examples.balancing_robot import pd_controller as robot_pd
from contactsos.examples.wall_pendulum import pd_controller
from contactsos.poly import evaluate
from contactsos.simcheck import validate_by_simulation
from contactsos.simulation import simulate
from contactsos.sos import Status, compile_problem
from contactsos.sos.symmetry import Mirror

SAMPLES = 5_000
FAST = {"n_samples": SAMPLES, "iterate_samples": SAMPLES}


@pytest.fixture(scope="module")
def pendulum():
    return wall_pendulum()


@pytest.fixture(scope="module")
def designed(pendulum):
    lines = []
    result = cs.design_controller(
        pendulum, controller=pd_controller(pendulum), max_iters=3, progress=lines.append, **FAST
    )
    return result, lines


def _traces(result):
    return [
        h.trace_GI
        for h in result.history
        if h.step in ("initialize", "iteration") and getattr(h, "trace_GI", None) is not None
    ]


def test_design_is_verified_by_a_final_program_with_free_multipliers(designed, pendulum):
    r, lines = designed
    assert r.verified and r.kind == "control" and r.status is Status.SOLVED, r.reason
    problem = r.solution.program.problem
    # no fixed multiplier; V is searched afresh with u, G_I, G_O fixed (only its coefficients)
    assert problem.certificates == {} and problem.decision_variables
    assert all(v.get_name().startswith("V") for v in problem.decision_variables)
    assert r.verdict.verified and r.history[-1].step == "final"
    # the certificate is for the closed loop: (35) names u
    assert any(c.equation == "(35)" for c in problem.conditions)
    assert len(r.controller) == 1 and isinstance(r.controller[0], Polynomial)
    ids = {x.get_id() for x in pendulum.poly.x}
    assert {v.get_id() for v in r.controller[0].indeterminates()} <= ids
    assert 1 <= r.controller[0].TotalDegree() <= 3


def test_trace_GI_is_monotone_and_the_region_grows(designed):
    r, lines = designed
    traces = _traces(r)
    assert len(traces) == 4 and r.stats["iterations"] == 3
    assert all(b <= a * (1 + 1e-6) for a, b in zip(traces, traces[1:]))
    assert traces[-1] < 0.2 * traces[0] and r.stats["trace_GI"] == pytest.approx(traces[-1])
    assert [
        ln.split(":")[0]
        for ln in lines
        if ln.startswith("iteration") and "step" not in ln.split(":")[0]
    ] == ["iteration 1", "iteration 2", "iteration 3"]
    assert r.stats["gammas"][0] > 1 and len(r.stats["iteration_seconds"]) == 3


def test_controller_changed_and_keeps_the_rest(designed, pendulum):
    r, _ = designed
    (u,) = r.controller
    (pd,) = controller_polynomials(pendulum, pd_controller(pendulum))
    assert (
        abs(u.EvaluatePartial({x: 0.0 for x in pendulum.poly.x}).ToExpression().Evaluate()) < 1e-12
    )
    assert not (u - pd).CoefficientsAlmostEqual(Polynomial(), 1e-3)


def test_closed_loop_from_inside_G_I_stays_in_omega(designed, pendulum):
    r, _ = designed
    u = controller_function(pendulum, r.controller)
    report = validate_by_simulation(pendulum, r, n=40, T=3.0, controller=u, workers=1)
    assert report.passed, report.summary()
    assert report.converged == 40 and report.worst_V <= 1
    # far beyond the upright (θ = 0), where the passive pendulum falls away from the wall
    th, thd = pendulum.q[0], pendulum.v[0]
    start = {th: -0.5, thd: 0.0}
    assert r.inner_contains(start)
    kept = simulate(pendulum, start, None, 3.0, controller=u)
    passive = simulate(pendulum, start, None, 1.0)
    X = pendulum.poly.states(kept.q, kept.v)
    assert evaluate(r.V, pendulum.poly.x, X).max() < 1 and abs(kept.q[-1, 0] - 0.1) < 1e-3
    assert passive.q[-1, 0] < -1.0


def test_certificate_needs_the_designed_controller(designed, pendulum):
    r, _ = designed
    again = certify_controller(pendulum, r.controller, r.V, r.g_I, r.g_O, n_samples=SAMPLES)
    assert again.verified, again.reason
    for other in (None, [-1 * r.controller[0]]):
        bad = certify_controller(pendulum, other, r.V, r.g_I, r.g_O, n_samples=SAMPLES)
        assert not bad.verified and bad.kind == "control"
    report = validate_by_simulation(
        pendulum, r, n=20, T=3.0, workers=1, controller=lambda q, v: np.zeros(1)
    )
    assert not report.passed and report.escapes


def test_certificate_file_carries_its_controller(designed, pendulum, tmp_path):
    """A control certificate read back from its file simulates its own closed loop (it once
    came back with u = 0, and every trajectory of an unstable plant 'escaped')."""
    r, _ = designed
    r.save(tmp_path / "design.json")
    cert = cs.load(tmp_path / "design.json")
    report = validate_by_simulation(pendulum, cert, n=20, T=3.0, workers=1)
    assert report.passed and report.converged == 20, report.summary()


def test_input_removed_is_not_verified(pendulum):
    p = pendulum
    no_input = cs.ContactSystem(
        p.q,
        p.v,
        p.H,
        p.C,
        p.contacts,
        B=[[0.0]],
        u=p.u,
        angles=p.angles,
        equilibrium=p.q0,
        shapes=p.shapes,
        name="wall_pendulum_no_input",
    )
    r = cs.design_controller(no_input, controller=pd_controller(p), max_iters=2, **FAST)
    assert not r.verified and r.V is None and "INITIALIZE" in r.reason


def test_destabilising_initial_controller_is_not_verified(pendulum):
    push = [-1 * e for e in pd_controller(pendulum)]
    r = cs.design_controller(pendulum, controller=push, max_iters=2, **FAST)
    assert not r.verified and "INITIALIZE" in r.reason
    assert [h.step for h in r.history] == ["initialize"] * 4


def test_checkpoint_resume_continues_where_it_stopped(tmp_path, pendulum, designed):
    path = tmp_path / "design.json"
    pd = pd_controller(pendulum)
    first = cs.design_controller(pendulum, controller=pd, max_iters=1, checkpoint=path, **FAST)
    assert first.verified and json.loads(path.read_text())["iteration"] == 1
    lines = []
    second = cs.design_controller(
        pendulum, controller=pd, max_iters=2, checkpoint=path, progress=lines.append, **FAST
    )
    said = [ln for ln in lines if not ln.startswith("size:")]  # the size comes first
    assert second.verified and second.stats["resumed"] and said[0].startswith("resumed")
    assert not any(ln.startswith("initialize") for ln in lines)
    assert [h.step for h in second.history].count("initialize") == 1
    assert second.stats["iterations"] == 2 and json.loads(path.read_text())["iteration"] == 2
    # the resumed run reproduces the uninterrupted one
    assert _traces(second) == pytest.approx(_traces(designed[0])[:3], rel=1e-4)


def test_checkpoint_of_other_settings_or_model_or_corrupted_is_refused(tmp_path, pendulum):
    path = tmp_path / "design.json"
    pd = pd_controller(pendulum)
    cs.design_controller(pendulum, controller=pd, max_iters=0, checkpoint=path, **FAST)
    with pytest.raises(cs.CertificateError, match="other design settings.*u_degree"):
        cs.design_controller(pendulum, u_degree=2, controller=pd, checkpoint=path)
    with pytest.raises(cs.CertificateError, match="other design settings.*structure"):
        cs.design_controller(pendulum, controller=pd, checkpoint=path, structure="mechanical")
    # a checkpoint from before `structure` existed resumes as the general structure
    old = json.loads(path.read_text())
    del old["settings"]["structure"]
    old["sha256"] = digest(old)
    path.write_text(json.dumps(old))
    assert load_checkpoint(path, pendulum, {**old["settings"], "structure": "general"})
    other = wall_pendulum(mu=0.5)
    with pytest.raises(cs.CertificateError, match="not 'wall_pendulum'|hash"):
        cs.design_controller(other, controller=pd_controller(other), checkpoint=path)
    data = json.loads(path.read_text())
    data["cost"] *= 0.5
    path.write_text(json.dumps(data))
    with pytest.raises(cs.CertificateError, match="checksum"):
        load_checkpoint(path, pendulum, data["settings"])
    path.write_text(path.read_text()[:100])
    with pytest.raises(cs.CertificateError, match="corrupted"):
        cs.design_controller(pendulum, controller=pd, checkpoint=path)


def test_interrupt_certifies_the_best_iterate(pendulum):
    def progress(line):
        if line.startswith("iteration 2 A-step"):
            raise KeyboardInterrupt

    r = cs.design_controller(
        pendulum, controller=pd_controller(pendulum), max_iters=5, progress=progress, **FAST
    )
    assert r.status is Status.INTERRUPTED and r.verified, r.reason
    assert r.stats["iterations"] == 1 and r.stats["stopped"] == "interrupted"


def test_controller_errors(pendulum):
    thd = pendulum.v[0]
    with pytest.raises(cs.ModelError, match="at the rest"):
        cs.design_controller(pendulum, controller=[-thd - 1.0])
    with pytest.raises(cs.ModelError, match="2 entries"):
        cs.design_controller(pendulum, controller=[-thd, -thd])
    with pytest.raises(cs.ModelError, match="raise u_degree"):
        cs.design_controller(pendulum, u_degree=1, controller=[-(thd**3)])
    with pytest.raises(cs.ModelError, match="no inputs"):
        cs.design_controller(bean_bag())
    with pytest.raises(ValueError, match="eps"):
        cs.design_controller(pendulum, eps=-1)
    with pytest.raises(ValueError, match="mechanical"):
        cs.design_controller(pendulum, structure="energy")
    with pytest.raises(cs.ModelError, match="structure='general'"):
        cs.design_controller(
            pendulum, controller=[-(thd**2) * sin(pendulum.q[0]) - thd], structure="mechanical"
        )


def _velocity_degree(m, system):
    return degree_in(m, {v.get_id() for v in system.poly.velocities})


def test_mechanical_structure_designs_with_velocity_degree_one_bases(designed, pendulum):
    """structure="mechanical": V = V₀(q) + r(q)θ̇ + pθ̇², u = u₀(q) + k(q)θ̇ and multiplier
    velocity degrees held to their condition's. H is constant and C free of θ̇, so V̇ has
    velocity degree 2: σ₀ of the continuous condition needs velocity degree ≤ 1 only, where
    the general program's has 2. The design is verified (its final V general) and grows
    G_I; the mechanical certificate of its controller is verified too."""
    r = cs.design_controller(
        pendulum, controller=pd_controller(pendulum), max_iters=2, structure="mechanical", **FAST
    )
    assert r.verified and r.stats["iterate_structure"] == "mechanical", r.reason
    assert all(
        _velocity_degree(m, pendulum) <= 1 for m in r.controller[0].monomial_to_coefficient_map()
    )
    traces = _traces(r)
    assert traces[-1] < 0.5 * traces[0]
    mech = certify_controller(
        pendulum, r.controller, None, r.g_I, r.g_O, structure="mechanical", n_samples=SAMPLES
    )
    assert mech.verified, mech.reason
    for m in mech.V.monomial_to_coefficient_map():
        dv = _velocity_degree(m, pendulum)
        assert dv <= 1 or (dv == 2 and m.total_degree() == 2), m

    def sigma0(result):
        (rec,) = [r for r in result.solution.program.records if r.name == "continuous dynamics"]
        return rec.sigma0.basis

    for general in (designed[0], r):
        assert max(_velocity_degree(m, pendulum) for m in sigma0(general)) >= 2
        assert len(sigma0(mech)) < len(sigma0(general))
    assert max(_velocity_degree(m, pendulum) for m in sigma0(mech)) == 1


@pytest.mark.slow
def test_robot_mechanical_structure_shrinks_the_largest_block():
    """The balancing robot's INITIALIZE program (PD loop, quartic V, exact model): the
    general V needs σ₀ of the continuous condition over 200 monomials (100 + 100 by the
    mirror); the mechanical structure over velocity degree ≤ 1 only (docs/benchmarks.md)."""
    robot = balancing_robot()
    u = controller_polynomials(robot, robot_pd(robot))
    sizes = {}
    for structure in ("general", "mechanical"):
        problem, options, *_ = closed_loop_problem(robot, u, None, None, None, structure=structure)
        sizes[structure] = compile_problem(problem, options).size
    assert sizes["general"].largest_block == 100
    assert sizes["mechanical"].largest_block <= 61
    assert sizes["mechanical"].decision_variables < 0.5 * sizes["general"].decision_variables


def test_controller_function_evaluates_the_polynomials(designed, pendulum):
    r, _ = designed
    u = controller_function(pendulum, r.controller)
    rng = np.random.default_rng(0)
    Q = 0.1 + rng.uniform(-1, 0, (50, 1))
    Vel = rng.uniform(-3, 3, (50, 1))
    ref = evaluate(r.controller[0], pendulum.poly.x, pendulum.poly.states(Q, Vel))
    assert np.allclose([u(q, v)[0] for q, v in zip(Q, Vel)], ref, rtol=1e-12, atol=1e-12)


def test_input_parity_under_the_mirror():
    """The robot's hip torque flips with the reflection (x, θ, β) → −(x, θ, β): the searched
    controller is odd, as the PD one is; the pendulum has no mirror."""
    robot = balancing_robot(taylor_order=3)
    mirror = Mirror.from_signs(robot.poly.mirror)
    assert input_parities(robot, mirror) == [-1]
    (pd,) = controller_polynomials(robot, robot_pd(robot))
    assert (mirror.apply(pd) + pd).CoefficientsAlmostEqual(Polynomial(), 1e-12)
    assert input_parities(wall_pendulum(), None) is None


def test_cli_design(tmp_path, capsys):
    """`contactsos design`: the wall pendulum's PD start, one iteration, a certificate file
    and a slice; an example without inputs is refused with the examples that have them."""
    from contactsos.cli import main

    code = main(
        [
            "design",
            "wall-pendulum",
            "--max-iters",
            "1",
            "--samples",
            str(SAMPLES),
            "--out",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0, out
    assert "VERIFIED" in out and (tmp_path / "wall_pendulum_controller.json").exists()
    assert (tmp_path / "wall_pendulum_controller_slice.png").exists()
    assert (
        main(["check", str(tmp_path / "wall_pendulum_controller.json"), "--samples", "2000"]) == 0
    )
    assert main(["design", "bean-bag"]) == 2
    assert "no inputs" in capsys.readouterr().err


@pytest.mark.slow
def test_robot_mechanical_design_is_verified_and_holds_in_simulation():
    """Issue 7 on the balancing robot: two mechanical iterations (cubic u, quartic V) from
    the PD loop, the final certificate with a general V; the closed loop from the certified
    inner set stays in Ω₁ in simulation (≈ 15 min)."""
    robot = balancing_robot()
    r = cs.design_controller(
        robot, controller=robot_pd(robot), max_iters=2, structure="mechanical"
    )
    assert r.verified and r.status is Status.SOLVED, r.reason
    traces = _traces(r)
    assert traces[-1] < 0.6 * traces[0]
    report = validate_by_simulation(robot, r, n=50, T=5.0, workers=2)
    assert report.passed and report.worst_V <= 1, report.summary()
