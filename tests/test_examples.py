"""The example models (issues 6, 7, 8): construction, dimensions, physics, unsafe sets, shapes,
the Taylor form, and the 3D conditions (26)–(29)."""

import math

import numpy as np
import pytest
from pydrake.symbolic import Polynomial, Variable, cos, sin

import contactsos as cs
from contactsos.analysis.safety import proved_polynomials, unsafe_polynomials
from contactsos.conditions import lyapunov_conditions
from contactsos.examples import (
    EXAMPLES,
    balancing_robot,
    bean_bag,
    bean_bag_3d,
    perching_glider,
    stool,
    wall_pendulum,
)
from contactsos.examples.balancing_robot import closed_loop_energy, pd_controller
from contactsos.examples.perching_glider import foot_force, foot_overload, nose_gap, unsafe_sets
from contactsos.examples.wall_pendulum import pd_controller as pendulum_pd
from contactsos.poly import evaluate, substitute
from contactsos.simulation import compile_function, simulate
from contactsos.taylor import taylor_expand, taylor_system

# (polynomial variables, physical states = 2n − ignored)
DIMENSIONS = {
    "bean-bag": (3, 3),
    "rimless-wheel": (6, 5),
    "perching-glider": (6, 4),
    "balancing-robot": (9, 7),
    "wall-pendulum": (3, 2),
    "bean-bag-3d": (4, 4),
    "stool": (10, 8),
    "planar-box": (6, 5),
    "box-3d": (13, 10),
}


@pytest.fixture(scope="module")
def glider():
    return perching_glider()


# ------------------------------------------------------------------ construction
@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_builds_with_documented_dimensions(name):
    system = EXAMPLES[name]()  # the constructor checks the rest is an equilibrium
    n_poly, n_states = DIMENSIONS[name]
    assert len(system.poly.x) == n_poly
    assert 2 * system.n - len(system.ignore) == n_states
    # certificate files rebuild the model from its parameters (validate.check_file)
    assert EXAMPLES[name](**system.parameters).fingerprint == system.fingerprint


def test_taylor_robot_is_the_papers_seven_state_polynomial_model():
    robot = balancing_robot(taylor_order=3)
    assert len(robot.poly.x) == 7 and not robot.angles
    assert robot.name == "balancing_robot"
    assert balancing_robot(**robot.parameters).fingerprint == robot.fingerprint
    assert all(phi.TotalDegree() == 3 for phi in robot.poly.phi)


def test_3d_contacts_have_two_tangent_directions():
    assert [c.dim for c in bean_bag_3d().contacts] == [2]
    assert [c.dim for c in stool().contacts] == [2, 2, 2]


@pytest.mark.parametrize(
    "make, kwargs, match",
    [
        (balancing_robot, {"kp": 1.0}, "must exceed"),
        (wall_pendulum, {"kp": 1.0}, "must exceed"),
        (perching_glider, {"l_tail": 0.3}, "must equal"),
        (perching_glider, {"rest_angle": -0.3}, "no frictionless rest"),
    ],
)
def test_bad_parameters_raise_model_error(make, kwargs, match):
    with pytest.raises(cs.ModelError, match=match):
        make(**kwargs)


def _kinetic_from_geometry(system, q, v, bodies, h=1e-6):
    """Σ ½m‖ṙ‖² + ½ωᵀIω over `bodies` = [(m, I, position(q), rotation(q))] (numpy functions
    of q; rotation a 2D angle or a 3×3 matrix), velocities by central differences."""
    total = 0.0
    for m, I, pos, rot in bodies:
        rdot = (pos(q + h * v) - pos(q - h * v)) / (2 * h)
        total += 0.5 * m * rdot @ rdot
        if np.ndim(rot(q)) == 0:
            total += 0.5 * I * ((rot(q + h * v) - rot(q - h * v)) / (2 * h)) ** 2
        else:
            R = rot(q)
            W = (rot(q + h * v) - rot(q - h * v)) / (2 * h) @ R.T  # [ω]× in the world
            w_body = R.T @ np.array([W[2, 1], W[0, 2], W[1, 0]])
            total += 0.5 * w_body @ I @ w_body
    return total


def _rot(axis, a):
    c, s = math.cos(a), math.sin(a)
    return {
        "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
        "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
    }[axis]


def _bodies(name, p):
    if name == "perching-glider":
        leg = lambda q: np.array([math.sin(q[0]), -math.cos(q[0])])
        boom = lambda q: np.array([math.sin(q[0] + q[1]), -math.cos(q[0] + q[1])])
        return [
            (p["m_leg"], p["I_leg"], lambda q: 0.5 * p["l_leg"] * leg(q), lambda q: q[0]),
            (
                p["m_body"],
                p["I_body"],
                lambda q: p["l_leg"] * leg(q) - p["c_body"] * boom(q),
                lambda q: q[0] + q[1],
            ),
        ]
    if name == "balancing-robot":
        eps = p["m_torso"] * p["l_torso"] / (p["m_base"] + p["m_torso"])
        hub = lambda q: np.array([q[0] + eps * math.sin(q[3]), q[1] - eps * math.cos(q[3])])
        torso = lambda q: hub(q) + p["l_torso"] * np.array([-math.sin(q[3]), math.cos(q[3])])
        return [
            (p["m_base"], p["I_base"], hub, lambda q: q[2]),
            (p["m_torso"], p["I_torso"], torso, lambda q: q[3]),
        ]
    I = np.diag([p["I_h"], p["I_h"], p["I_z"]])  # the stool
    return [(p["m"], I, lambda q: q[:3], lambda q: _rot("y", q[3]) @ _rot("x", q[4]))]


@pytest.mark.parametrize(
    "name, kwargs",
    [("perching-glider", {}), ("balancing-robot", {"I_torso": 0.02}), ("stool", {"I_z": 0.03})],
)
def test_inertia_matches_the_documented_geometry(name, kwargs):
    """½vᵀH(q)v equals the kinetic energy of the bodies placed as the docstring says."""
    system = EXAMPLES[name](**kwargs)
    H = compile_function(system, system.H)
    bodies = _bodies(name, system.parameters)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = system.q0 + rng.uniform(-0.7, 0.7, system.n)
        v = rng.uniform(-2, 2, system.n)
        assert 0.5 * v @ H(q, v) @ v == pytest.approx(
            _kinetic_from_geometry(system, q, v, bodies), rel=1e-7
        )


# ------------------------------------------------------------------ perching glider
def _tail_force_at_rest(glider):
    env = {x: val for x, val in zip(glider.q, glider.q0)} | {x: 0.0 for x in glider.v}
    C = np.array([c.Evaluate(env) for c in glider.C])
    J = np.array([j.Evaluate(env) for j in glider.J[0]])
    return C, J


def test_glider_rest_is_frictionless_at_the_papers_offsets(glider):
    """§V-C: θ₁ = θ̂₁ − 0.2604, θ₂ = θ̂₂ + 0.5207; the rest needs no friction (C = Jᵀλ_N)."""
    assert glider.q0[0] == pytest.approx(0.2604, abs=1e-12)
    assert glider.q0[1] == pytest.approx(-0.5207, abs=2e-4)
    C, J = _tail_force_at_rest(glider)
    lam = C[0] / J[0]
    assert lam > 0 and np.allclose(C, lam * J, atol=1e-12)
    p = glider.parameters
    env = {x: val for x, val in zip(glider.q, glider.q0)}
    assert nose_gap(glider).Evaluate(env) == pytest.approx(
        (p["l_leg"] + p["l_nose"]) * math.sin(p["rest_angle"])
    )


def test_glider_inner_shape_is_the_papers(glider):
    """G_I(ρ) = {2(1 − c₁) + 2(1 − c₂) + 0.1‖v‖² < ρ} in the shifted angles."""
    pm = glider.poly
    s1, w1, s2, w2, v1, v2 = pm.x
    expected = Polynomial(2 * w1 + 2 * w2 + 0.1 * (v1 * v1 + v2 * v2))
    diff = pm.convert(glider.shapes["inner"]) - expected
    assert all(abs(c.Evaluate()) < 1e-12 for c in diff.monomial_to_coefficient_map().values())


def _direct_foot_force(glider, q, v):
    """Σ m_i a_i + M g ẑ from the docstring's geometry, v̇ = H⁻¹(−C) solved numerically and
    J̇ v by central differences: independent of foot_force's symbolic derivation."""
    p = glider.parameters
    H = compile_function(glider, glider.H)
    C = compile_function(glider, glider.C)

    def centres(qq):
        t1, t2 = qq
        leg = np.array([math.sin(t1), -math.cos(t1)])
        boom = np.array([math.sin(t1 + t2), -math.cos(t1 + t2)])
        return [
            (p["m_leg"], 0.5 * p["l_leg"] * leg),
            (p["m_body"], p["l_leg"] * leg - p["c_body"] * boom),
        ]

    def jac(qq, k, h=1e-6):
        cols = [
            (centres(qq + h * e)[k][1] - centres(qq - h * e)[k][1]) / (2 * h) for e in np.eye(2)
        ]
        return np.column_stack(cols)

    vdot = np.linalg.solve(H(q, v), -C(q, v))
    F = np.array([0.0, p["g"] * (p["m_leg"] + p["m_body"])])
    for k, (m, _) in enumerate(centres(q)):
        h = 1e-5
        Jdot_v = (jac(q + h * v, k) - jac(q - h * v, k)) / (2 * h) @ v
        F += m * (jac(q, k) @ vdot + Jdot_v)
    return F


def test_glider_foot_force_matches_direct_evaluation(glider):
    N, D = foot_force(glider)
    f = compile_function(glider, [N[0], N[1], D])
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = glider.q0 + rng.uniform(-0.6, 0.6, 2)
        v = rng.uniform(-3, 3, 2)
        n0, n1, d = f(q, v)
        assert d > 0
        np.testing.assert_allclose(
            [n0 / d, n1 / d], _direct_foot_force(glider, q, v), rtol=1e-6, atol=1e-6
        )


def test_glider_foot_force_at_rest_balances_the_tail(glider):
    """At the rest with the tail force λ_N that holds it: F = (−λ_N, M g)."""
    C, J = _tail_force_at_rest(glider)
    lam = C[0] / J[0]
    N, D = foot_force(glider, lam_N=lam)
    n0, n1, d = compile_function(glider, [N[0], N[1], D])(glider.q0, [0.0, 0.0])
    p = glider.parameters
    np.testing.assert_allclose(
        [n0 / d, n1 / d], [-lam, p["g"] * (p["m_leg"] + p["m_body"])], atol=1e-12
    )


def test_glider_overload_is_exact_in_the_polynomial_state(glider):
    """The cleared force constraint ‖N‖² − (F D)² converts exactly to the analysis state and
    has the sign of ‖F‖ − limit; the denominator D² is positive."""
    num, den = foot_overload(glider, limit=4.0)
    N, D = foot_force(glider)
    f = compile_function(glider, [num, den, N[0], N[1], D])
    pm = glider.poly
    P = pm.convert(num)
    rng = np.random.default_rng(2)
    Q = glider.q0 + rng.uniform(-1, 1, (200, 2))
    V = rng.uniform(-3, 3, (200, 2))
    vals = f(Q, V)
    np.testing.assert_allclose(
        evaluate(P, pm.x, pm.states(Q, V)), vals[:, 0], rtol=1e-9, atol=1e-12
    )
    force = np.hypot(vals[:, 2], vals[:, 3]) / vals[:, 4]
    assert np.all(vals[:, 1] > 0)
    np.testing.assert_allclose(vals[:, 0] / vals[:, 1], force**2 - 16.0, rtol=1e-9, atol=1e-9)
    sets = unsafe_sets(glider)
    assert sorted(sets) == ["foot force", "nose"]
    rest = np.zeros((1, len(pm.x)))
    for polys in (unsafe_polynomials(glider, sets), proved_polynomials(glider, sets)):
        assert all(evaluate(u, pm.x, rest)[0] < 0 for us in polys.values() for u in us)
    with pytest.raises(cs.ModelError, match="positive"):
        foot_overload(glider, limit=0.0)


# ------------------------------------------------------------------ passive physics
def _energy_never_grows(system, traj, E=None, rtol=1e-5):
    e = compile_function(system, system.energy if E is None else E)(traj.q, traj.v)
    scale = max(1.0, float(np.max(np.abs(e))))
    assert np.max(e) <= e[0] + rtol * scale and e[-1] <= e[0] + rtol * scale
    return e


@pytest.mark.parametrize(
    "make, q, v, T",
    [
        (perching_glider, [0.3604, -0.5708], [-0.5, 1.0], 1.0),  # tail off, swings back
        (lambda: balancing_robot(), [0.0, 1.2239, 0.05, 0.1], [0, 0, 0.3, -0.5], 0.3),
        (
            lambda: balancing_robot(taylor_order=3),
            [0.0, 1.2239, 0.05, 0.1],
            [0, 0, 0.3, -0.5],
            0.3,
        ),
        (stool, [0.0, 0.0, 0.4, 0.05, -0.03], [0.2, 0.0, 0.0, 0.5, 0.3], 0.5),
        (bean_bag_3d, [0.0, 0.0, 0.2], [1.0, -0.5, 0.0], 0.5),
    ],
)
def test_passive_simulation_does_not_gain_energy(make, q, v, T):
    system = make()
    traj = simulate(system, q, v, T, 1e-3)
    assert traj.status.value == "horizon", traj.message
    assert traj.active.any()  # the run makes contact
    _energy_never_grows(system, traj)


@pytest.mark.parametrize("order", [None, 3])
def test_robot_pd_loop_dissipates_closed_loop_energy_and_settles(order):
    """With u = −kp sin ψ̃ − kd ψ̇: d/dt[E + kp(1 − cos ψ̃)] = −kd ψ̇² and impacts dissipate."""
    robot = balancing_robot(taylor_order=order)
    u = compile_function(robot, pd_controller(robot))
    traj = simulate(
        robot,
        robot.q0 + [0, 0.05, 0.05, 0.1],
        [0, 0, 0.3, -0.5],
        2.0,
        1e-3,
        controller=lambda q, v: u(q, v),
    )
    e = _energy_never_grows(robot, traj, closed_loop_energy(robot))
    assert e[-1] < e[0]
    assert np.all(np.abs(traj.q[-1, 1:] - robot.q0[1:]) < 1e-3)  # back in double support


def test_fig7_positions_slice_stands_on_the_lowest_foot():
    """Slice (a) of `robot_slices` lowers z so the lowest foot touches (min φ = 0), states
    that would float or penetrate at the rest's height; slice (b) is simulated."""
    from contactsos.examples.balancing_robot import robot_slices
    from contactsos.plot import slice_states

    robot = balancing_robot()
    a, b = robot_slices(robot)
    _, _, Q, V = slice_states(robot, a["axes"], None, 7)
    before = np.array([robot.gaps(q).min() for q in Q])
    Q2, _ = a["through"](Q, V)
    after = np.array([robot.gaps(q).min() for q in Q2])
    assert np.abs(before).max() > 1e-2 and np.abs(after).max() < 1e-9
    assert b["simulate"] and "through" not in b


def test_wall_pendulum_pd_brings_it_back_from_beyond_the_upright():
    """Passively the rest holds only below E* (the upright); the PD loop recovers from θ < 0
    falling away from the wall."""
    pend = wall_pendulum()
    u = compile_function(pend, pendulum_pd(pend))
    traj = simulate(pend, [-0.3], [-1.0], 2.0, 1e-3, controller=lambda q, v: u(q, v))
    assert abs(traj.q[-1, 0] - pend.parameters["lean"]) < 1e-6 and traj.active.any()
    passive = simulate(pend, [-0.3], [-1.0], 0.5, 1e-3)
    assert passive.q[-1, 0] < -0.5  # without the controller it falls


# ------------------------------------------------------------------ shapes
def _energy_gap(system, E, n=3000, seed=0):
    """(max E on sampled G_I ∩ A, min E on sampled ∂G_O ∩ A), E relative to the rest."""
    rng = np.random.default_rng(seed)
    ignored = {x.get_id() for x in system.ignore}
    free = [i for i, x in enumerate(system.q) if x.get_id() not in ignored]
    f = compile_function(
        system,
        [E, system.shapes["inner"], system.shapes["outer"], *(c.phi for c in system.contacts)],
    )
    dq = np.zeros((n, system.n))
    dq[:, free] = rng.normal(size=(n, len(free)))
    dv = rng.normal(size=(n, system.n))

    def at(t):
        return f(system.q0 + t[:, None] * dq, t[:, None] * dv)

    def boundary(col):  # the ray parameter where the shape reaches 1
        lo, hi = np.zeros(n), np.ones(n)
        while np.any(grow := at(hi)[:, col] < 1):
            hi[grow] *= 2
        for _ in range(40):
            mid = (lo + hi) / 2
            inside = at(mid)[:, col] <= 1
            lo[inside], hi[~inside] = mid[inside], mid[~inside]
        return lo

    E0 = f(system.q0[None], np.zeros((1, system.n)))[0, 0]
    outer = at(boundary(2))
    inner = at(boundary(1) * rng.uniform(0, 1, n))
    adm_o, adm_i = (outer[:, 3:] >= 0).all(axis=1), (inner[:, 3:] >= 0).all(axis=1)
    assert adm_o.sum() > n / 10 and adm_i.sum() > n / 10
    return inner[adm_i, 0].max() - E0, outer[adm_o, 0].min() - E0


@pytest.mark.parametrize(
    "make, energy",
    [
        (balancing_robot, closed_loop_energy),
        (lambda: balancing_robot(taylor_order=3), closed_loop_energy),
        (stool, lambda s: s.energy),
        (
            wall_pendulum,
            lambda p: p.energy + p.parameters["kp"] * (1 - cos(p.q[0] - p.parameters["lean"])),
        ),
    ],
)
def test_shapes_are_separated_by_an_energy_level(make, energy):
    """The (closed-loop) energy is below some level c on G_I ∩ A and above it on ∂G_O ∩ A, so
    E/c is a feasible INITIALIZE candidate of Algorithm 1 (§IV-D)."""
    system = make()
    high_inside, low_on_boundary = _energy_gap(system, energy(system))
    assert 0 < high_inside < low_on_boundary


# ------------------------------------------------------------------ Taylor form
def test_taylor_gaps_agree_to_fourth_order():
    exact, taylor = balancing_robot(), balancing_robot(taylor_order=3)
    f_e = compile_function(exact, [c.phi for c in exact.contacts])
    f_t = compile_function(taylor, [c.phi for c in taylor.contacts])
    direction = np.array([0.0, 0.3, -0.8, 0.5])
    errs = [
        np.max(np.abs(f_e(exact.q0 + d * direction) - f_t(exact.q0 + d * direction)))
        for d in (0.1, 0.05)
    ]
    assert 12 < errs[0] / errs[1] < 20  # O(δ⁴): ratio 16


def test_taylor_utilities_reject_bad_input():
    x = Variable("x")
    assert str(taylor_expand(sin(x), {x: 0.0}, 3)) == str(taylor_expand(x - x**3 / 6, {x: 0.0}, 3))
    with pytest.raises(cs.ModelError, match="order"):
        taylor_expand(sin(x), {x: 0.0}, 0)
    xd = Variable("xd")
    explicit = cs.ContactSystem(
        [x], [xd], [[1.0]], [9.81], [cs.Contact(phi=x, J=[1.0], name="floor")]
    )
    with pytest.raises(cs.ModelError, match="explicit J"):
        taylor_system(explicit)


# ------------------------------------------------------------------ 3D
def test_bean_bag_3d_energy_verifies_and_a_wrong_V_is_rejected():
    bag = bean_bag_3d()
    r = cs.verify_global(bag, "energy")
    assert r.verified, r.reason
    (x, y, z), (xd, yd, zd) = bag.q, bag.v
    m, g = bag.parameters["m"], bag.parameters["g"]
    wrong = cs.verify_global(bag, 0.5 * m * (xd**2 + yd**2 + zd**2) + 2 * m * g * z)
    assert not wrong.verified and wrong.failing == ["continuous dynamics"]


def _by_name(p: Polynomial) -> dict:
    """Coefficients keyed by variable names (to compare polynomials of different systems)."""
    out = {}
    for mono, c in p.monomial_to_coefficient_map().items():
        if abs(c.Evaluate()) > 1e-12:
            out[tuple(sorted((v.get_name(), k) for v, k in mono.get_powers().items()))] = (
                c.Evaluate()
            )
    return out


def test_3d_conditions_reduce_to_the_planar_ones():
    """(26)–(29) on the 3D bag with the second tangent direction removed (ẏ = 0, λ_T,2 = 0)
    are (22)–(24) of the planar bag (tangent y there, x here): same p, same inequalities and
    equalities once the ones that vanish identically are dropped; and (19) reads
    −(ż + λ₁ẋ + λ₂ẏ) for the energy."""
    bag3, bag2 = bean_bag_3d(), bean_bag()
    c3 = [
        c
        for c in lyapunov_conditions(bag3, bag3.poly.energy, friction="indeterminate")
        if c.kind == "contact"
    ]
    c2 = [
        c
        for c in lyapunov_conditions(bag2, bag2.poly.energy, friction="indeterminate")
        if c.kind == "contact"
    ]
    assert len(c3) == len(c2) == 1
    c3, c2 = c3[0], c2[0]
    lam1, lam2 = c3.indeterminates[-2:]
    xd, yd, zd = bag3.v
    full = Polynomial(-(zd + lam1 * xd + lam2 * yd))
    assert _by_name(c3.p) == _by_name(full)
    assert len(c3.equalities) == 4  # φ, (28) twice, (29)
    drop = [(yd, Polynomial(0.0)), (lam2, Polynomial(0.0))]

    def reduced(polys):
        return [d for d in (_by_name(substitute(p, drop)) for p in polys) if d]

    rename = {"yd": "xd"}

    def planar(polys):
        return [
            {
                tuple(sorted((rename.get(n, n), k) for n, k in key)): val
                for key, val in _by_name(p).items()
            }
            for p in polys
        ]

    assert reduced([c3.p]) == planar([c2.p])
    assert reduced(c3.inequalities) == planar(c2.inequalities)
    assert reduced(c3.equalities) == planar(c2.equalities)


def test_3d_contact_condition_is_sampled():
    """(28)–(29) hold at the samples: λ_T is solved for at each sampled sliding state."""
    r = cs.verify_global(bean_bag_3d(), "energy")
    row = next(row for row in r.report() if row["condition"] == "impact at ground")
    assert row["samples"] > 1000 and row["sample_passed"]


def test_3d_contact_sampling_rejects_a_wrong_V():
    """Negative control: a V that rises when friction acts fails the sampled (19) check."""
    from contactsos.sampling import sample_condition
    from contactsos.sos import CompileOptions
    from contactsos.sos.program import presolve

    bag = bean_bag_3d()
    pm = bag.poly
    m, g = bag.parameters["m"], bag.parameters["g"]
    vx, vy, vz = [Polynomial(v) for v in pm.velocities]
    z = Polynomial(pm.positions[0])
    wrong = 0.5 * m * (-1 * vx * vx - vy * vy + vz * vz) + m * g * z
    cond = next(
        c for c in lyapunov_conditions(bag, wrong, positivity=None) if c.name == "impact at ground"
    )
    pre, _, _ = presolve(cond, CompileOptions())
    check = sample_condition(
        cond.name,
        pre.p,
        pre.inequalities,
        pre.equalities,
        pre.indeterminates,
        pre.ideal.pairs,
        n=5000,
        auxiliary=pre.auxiliary,
    )
    assert check.samples > 100 and not check.passed


def test_3d_edge_form_is_the_cone_of_26_29():
    """friction="edges" on a 3D contact: λ_T = μu with u on the unit circle, u ∥ J_f v and
    u·J_f v ≤ 0. At sliding states the only admissible u is −J_f v/‖J_f v‖ (the λ_T/μ of
    (26)–(29)) and p is (19)'s; at a sticking state every u is admissible, and p's minimum
    over the circle is its minimum over the disc ‖λ_T‖ ≤ μ."""
    bag = bean_bag_3d()
    mu = bag.contacts[0].mu
    (cond,) = [c for c in lyapunov_conditions(bag, bag.poly.energy) if c.kind == "contact"]
    s, w = bag.poly.slip
    assert cond.auxiliary[:2] == (s, w) and (s, w) in cond.ideal.pairs
    xd, yd, zd = bag.v
    rng = np.random.default_rng(1)
    for _ in range(20):
        v = {xd: rng.normal(), yd: rng.normal(), zd: -abs(rng.normal())}
        slip = np.array([v[xd], v[yd]])
        u = -slip / np.linalg.norm(slip)
        env = {**v, s: u[1], w: 1 - u[0]}
        for x in bag.poly.positions:
            env.setdefault(x, 0.0)
        assert all(abs(h.Evaluate(env)) < 1e-12 for h in cond.equalities[1:])
        assert all(g.Evaluate(env) >= -1e-12 for g in cond.inequalities)
        assert cond.p.Evaluate(env) == pytest.approx(-(v[zd] + mu * u @ slip))
        flipped = {**env, s: -u[1], w: 1 + u[0]}  # u → −u: slip sign fails
        assert min(g.Evaluate(flipped) for g in cond.inequalities) < 0
    stick = {xd: 0.0, yd: 0.0, zd: -0.5, **{x: 0.0 for x in bag.poly.positions}}
    for b in np.linspace(0, 2 * np.pi, 7):
        env = {**stick, s: np.sin(b), w: 1 - np.cos(b)}
        assert all(abs(h.Evaluate(env)) < 1e-12 for h in cond.equalities[1:])
        assert all(g.Evaluate(env) >= 0 for g in cond.inequalities)


@pytest.mark.slow
def test_stool_regional_certificate_passes_validate_and_simulation():
    """A 3D regional certificate (issue 8): the stool on three frictional feet, quadratic V,
    program (33) at one ρ with (26)–(29) at the cone's edge circle. `validate` re-proves it
    (Gram margins, residuals, 10⁵ samples per condition, the 3D contacts' slip solved at
    each sample) and simulated trajectories from G_I ∩ A ∩ Ω₁ never leave Ω₁; inside, the
    energy stays below tipping over an edge between two feet."""
    from contactsos.analysis.metrics import region_metrics
    from contactsos.simcheck import validate_by_simulation
    from contactsos.trust import validate

    s = stool()
    r = cs.verify_region(s, 2, rho_max=1.0, max_iters=1)
    assert r.verified and r.rho == 1.0, r.reason
    v = validate(r)
    assert v.verified, v.reason
    contact = [c for c in v.conditions if c.name.startswith("impact")]
    assert contact and all(c.samples > 1000 for c in contact)
    sim = validate_by_simulation(s, r, n=60, T=1.5, workers=1, penetration=1e-4)  # O(dt²ω²r)
    assert sim.passed and sim.simulated == 60, sim
    p = s.parameters
    E_star = p["m"] * p["g"] * (math.hypot(p["h"], p["r"] / 2) - p["h"])
    assert region_metrics(r, n=50_000)["max_energy"] < E_star
