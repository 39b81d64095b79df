"""Physical checks of the time stepper and of Routh's impact law (paper §II)."""

import math

import numpy as np
import pytest
from pydrake.symbolic import Variable, atan2, cos, exp, sin, sqrt, tanh
from pydrake.symbolic import abs as sym_abs
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min

from contactsos import Contact, ContactSystem, from_lagrangian
from contactsos.errors import ModelError
from contactsos.examples import bean_bag, rimless_wheel
from contactsos.simulation import (
    StopReason,
    compile_function,
    lemke,
    routh_impact,
    simulate,
    simulate_many,
)

G = 9.81
ALPHA, L = (rimless_wheel().parameters[k] for k in ("alpha", "l"))  # feet on a grid


def energy(system, traj):
    return compile_function(system, system.energy)(traj.q, traj.v)


def evaluate(system, arr, q, v=None):
    """Reference evaluation with pydrake's own Evaluate (independent of the compiler)."""
    env = {x: float(val) for x, val in zip(system.q, q)}
    env |= {x: float(val) for x, val in zip(system.v, np.zeros(system.n) if v is None else v)}
    return np.vectorize(lambda e: e.Evaluate(env), otypes=[float])(np.asarray(arr, object))


def kinetic(H, v):
    return 0.5 * v @ H @ v


def point_mass_3d(mu=0.5):
    x, y, z = Variable("x"), Variable("y"), Variable("z")
    vx, vy, vz = Variable("vx"), Variable("vy"), Variable("vz")
    return ContactSystem(
        q=[x, y, z],
        v=[vx, vy, vz],
        H=np.eye(3),
        C=[0, 0, G],
        contacts=[Contact(phi=z, tangent=[x, y], mu=mu, name="floor")],
        ignore=[x, y],
        equilibrium={x: 0.0, y: 0.0, z: 0.0},
        energy=0.5 * (vx**2 + vy**2 + vz**2) + G * z,
        name="point_mass_3d",
    )


def pushed_mass_3d(mu=0.5):
    """A point mass on a plane (3D friction) with a force input u ∈ ℝ³."""
    system = point_mass_3d(mu)
    u = [Variable(f"u{i}") for i in range(3)]
    return ContactSystem(
        system.q,
        system.v,
        system.H,
        system.C,
        system.contacts,
        B=np.eye(3),
        u=u,
        ignore=system.ignore,
        equilibrium=dict(zip(system.q, system.q0)),
        name="pushed_mass_3d",
    )


def pushed_mass():
    """A vertical mass on a floor with an input force (for controller tests)."""
    z, zd, u = Variable("z"), Variable("zd"), Variable("u")
    return ContactSystem(
        q=[z],
        v=[zd],
        H=[[1.0]],
        C=[G],
        contacts=[Contact(phi=z, name="floor")],
        B=[[1.0]],
        u=[u],
        equilibrium={z: 0.0},
        name="pushed_mass",
    )


def left_support(theta):
    """Rimless wheel configuration standing on its left foot at angle θ."""
    return np.array([0.0, L * math.cos(theta - ALPHA), theta])


# ------------------------------------------------------------------ the stepper
def test_passive_systems_never_gain_energy():
    bag, wheel = bean_bag(), rimless_wheel()
    runs = [
        (bag, simulate(bag, [0, 1.0], [1.0, 0.5], 1.5)),
        (wheel, simulate(wheel, left_support(0.3), [0, 0, -1.0], 3.0)),
        (wheel, simulate(wheel, [0, L * math.cos(ALPHA) + 0.2, 0.1], [0.5, 0, 2.0], 3.0)),
    ]
    for system, traj in runs:
        assert traj.status is StopReason.HORIZON
        e = energy(system, traj)
        assert np.max(np.diff(e)) <= 1e-9 * (1 + np.abs(e).max())
        assert e[-1] < e[0]
        assert np.min(compile_function(system, [c.phi for c in system.contacts])(traj.q)) >= -1e-9


@pytest.mark.parametrize("make", [bean_bag, rimless_wheel, point_mass_3d])
def test_rest_stays_at_rest(make):
    system = make()
    traj = simulate(system, system.q0, None, 1.0)
    assert traj.status is StopReason.HORIZON and len(traj.t) == 1001
    assert np.allclose(traj.q, system.q0, atol=1e-12)
    assert np.allclose(traj.v, 0, atol=1e-12)
    assert traj.active.all()
    total = traj.impulses[:, :, 0].sum(axis=1)  # the contacts carry the weight m g dt
    assert np.allclose(total, G * 1e-3)


def test_dropped_bean_bag_lands_and_stops():
    bag = bean_bag()
    traj = simulate(bag, {bag.q[0]: 0.0, bag.q[1]: 1.0, bag.v[0]: 0.5, bag.v[1]: 0.0}, None, 2.0)
    landing = np.argmax(traj.active[:, 0])
    assert abs(traj.t[landing + 1] - math.sqrt(2 / G)) < 2e-3
    assert abs(traj.q[-1, 1]) < 1e-12 and np.allclose(traj.v[-1], 0, atol=1e-12)
    assert traj.active[landing:, 0].all()


def test_sliding_mass_decelerates_at_mu_g():
    mu, v0, dt = 0.5, 2.0, 1e-3
    bag = bean_bag(mu=mu)
    traj = simulate(bag, [0, 0], [v0, 0], 0.6, dt=dt)
    stop = traj.t[np.argmax(traj.v[:, 0] <= 1e-12)]
    assert abs(stop - v0 / (mu * G)) <= 2 * dt
    assert np.max(np.abs(traj.q[:, 1])) < 1e-12  # no hovering while sliding
    sliding = traj.v[1:, 0] > 1e-12
    normal, tangential = traj.impulses[sliding, 0, 0], traj.impulses[sliding, 0, 1]
    assert np.allclose(normal, G * dt) and np.allclose(tangential, -mu * normal)


@pytest.mark.parametrize("angle", [0.0, math.pi / 8, 0.3, 2.0])
def test_3d_sliding_decelerates_along_the_slip_at_mu_g(angle):
    """Between the pyramid's fixed edges too (π/8): the cone turns to the slip."""
    mu, v0, dt = 0.5, 2.0, 1e-3
    direction = np.array([math.cos(angle), math.sin(angle), 0.0])
    traj = simulate(point_mass_3d(mu), [0, 0, 0], v0 * direction, 0.6, dt=dt)
    speed = np.linalg.norm(traj.v, axis=1)
    sliding = speed > 1e-12
    stop = traj.t[np.argmax(~sliding)]
    assert abs(stop - v0 / (mu * G)) <= dt
    assert np.allclose(speed[sliding], v0 - mu * G * traj.t[sliding], rtol=0, atol=1e-12)
    assert np.allclose(traj.v[sliding] / speed[sliding, None], direction, rtol=0, atol=1e-12)
    assert np.max(np.abs(traj.q[:, 2])) < 1e-12
    steps = sliding[1:]
    normal, tangential = traj.impulses[steps, 0, 0], traj.impulses[steps, 0, 1:]
    assert np.allclose(normal, G * dt)
    assert np.allclose(tangential, -mu * normal[:, None] * direction[:2], rtol=0, atol=1e-14)


def test_3d_friction_opposes_the_slip_as_it_turns():
    """A sideways push turns the slip: friction stays −μ Λ_N ŝ(v⁺) at every step."""
    mu, dt = 0.5, 1e-3
    mass = pushed_mass_3d(mu)
    traj = simulate(mass, [0, 0, 0], [2.0, 0, 0], 0.3, dt=dt, controller=lambda q, v: [0, 3.0, 0])
    slip = traj.v[1:, :2]
    normal, tangential = traj.impulses[:, 0, 0], traj.impulses[:, 0, 1:]
    assert np.allclose(normal, G * dt)
    unit = slip / np.linalg.norm(slip, axis=1, keepdims=True)
    assert np.allclose(tangential, -mu * normal[:, None] * unit, rtol=0, atol=1e-12)
    heading = np.arctan2(slip[:, 1], slip[:, 0])
    assert heading[-1] > 0.3 and np.all(np.diff(heading) > 0)  # the direction did turn


@pytest.mark.parametrize("push, sticks", [(0.99, True), (1.01, False)])
def test_3d_sticking_holds_up_to_mu_in_any_direction(push, sticks):
    mu, angle = 0.5, math.pi / 8  # between the edges of a fixed pyramid
    direction = np.array([math.cos(angle), math.sin(angle), 0.0])
    force = push * mu * G * direction
    traj = simulate(pushed_mass_3d(mu), [0, 0, 0], [0, 0, 0], 0.2, controller=lambda q, v: force)
    if sticks:
        assert np.abs(traj.v).max() < 1e-12
    else:  # slides along the push at (F − μmg)/m
        assert np.allclose(
            traj.v[-1], (push - 1) * mu * G * traj.t[-1] * direction, rtol=1e-9, atol=1e-12
        )


def test_batch_matches_single_runs():
    wheel = rimless_wheel()
    Q = np.array(
        [
            left_support(0.3),
            [0, L * math.cos(ALPHA) + 0.1, 0.05],
            [0, L * math.cos(ALPHA - 0.2), -0.2],
        ]
    )
    V = np.array([[0, 0, -1.0], [0.5, 0, 2.0], [0.2, -0.3, 0.5]])
    batch = simulate_many(wheel, Q, V, 1.5)
    for q0, v0, traj in zip(Q, V, batch):
        single = simulate(wheel, q0, v0, 1.5)
        assert traj.status is single.status and len(traj.t) == len(single.t)
        assert np.allclose(traj.q, single.q, rtol=0, atol=1e-12)
        assert np.array_equal(traj.active, single.active)


def test_rest_stop_is_a_fixed_point_not_an_apex():
    bag, dt = bean_bag(), 1e-3
    tossed = simulate(bag, [0, 0], [0, 500 * G * dt], 3.0, rest_tol=1e-9)  # v = 0 at t = 0.5
    assert abs(tossed.v[500, 1]) < 1e-9 and tossed.status is StopReason.AT_REST
    assert abs(tossed.t[-1] - 1.0) <= 2 * dt and abs(tossed.q[-1, 1]) < 1e-12  # landed at t = 1
    full = simulate(bag, [0, 0], [0, 500 * G * dt], 3.0)
    assert full.status is StopReason.HORIZON
    assert np.allclose(full.q[len(tossed.t) :], tossed.q[-1], atol=1e-12)  # it stayed there
    assert np.allclose(full.v[len(tossed.t) :], 0, atol=1e-12)


def test_progress_is_reported():
    calls = []
    simulate(bean_bag(), [0, 1.0], [0, 0], 1.0, progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (1000, 1000) and 10 <= len(calls) <= 21


def test_configuration_dependent_inertia_polar_point_mass():
    """The bean bag in polar coordinates (H = diag(m, m r²) depends on q) follows the
    Cartesian one: thrown at 1 m/s from (1, 0.5), it lands, slides and stops alike."""
    r, th, rd, thd = Variable("r"), Variable("th"), Variable("rd"), Variable("thd")
    polar = from_lagrangian(
        [r, th],
        [rd, thd],
        0.5 * (rd**2 + r**2 * thd**2),
        G * r * sin(th),
        [Contact(phi=r * sin(th), tangent=r * cos(th), mu=0.5, name="ground")],
        angles=[th],
        equilibrium={r: 1.0, th: 0.0},
        name="polar_mass",
    )
    R, TH = math.hypot(1.0, 0.5), math.atan2(0.5, 1.0)
    traj = simulate(polar, [R, TH], [math.cos(TH), -math.sin(TH) / R], 1.0)
    xz = np.column_stack(
        [traj.q[:, 0] * np.cos(traj.q[:, 1]), traj.q[:, 0] * np.sin(traj.q[:, 1])]
    )
    cartesian = simulate(bean_bag(), [1.0, 0.5], [1.0, 0.0], 1.0)
    assert traj.status is StopReason.HORIZON
    assert np.abs(xz - cartesian.q).max() < 1e-3  # O(dt): different linearisations
    assert np.abs(traj.v[-1]).max() < 1e-12 and abs(xz[-1, 1]) < 1e-12


@pytest.mark.parametrize(
    "q0, v0",
    [
        (left_support(0.1), [0, 0, 0]),  # tilted, falls
        (left_support(0.3), [0, 0, -1.0]),  # rocking
        ([0, L * math.cos(ALPHA), 0], [0, 0, 1.5]),
    ],
)  # kicked
def test_rimless_wheel_settles(q0, v0):
    wheel = rimless_wheel()
    traj = simulate(wheel, q0, v0, 3.0)
    assert traj.status is StopReason.HORIZON
    assert np.max(np.abs(traj.v[-1])) < 1e-6
    assert abs(traj.q[-1, 1] - L * math.cos(ALPHA)) < 1e-9 and abs(traj.q[-1, 2]) < 1e-9
    assert traj.active[-1].all()  # back in double support


def test_stop_region_chatter_and_failed_step():
    bag = bean_bag()
    left = simulate(bag, [0, 1.0], [0, 0], 2.0, stop_region=lambda q, v: q[1] > 0.5)
    assert left.status is StopReason.LEFT_REGION and left.q[-1, 1] <= 0.5 < left.q[-2, 1]
    assert abs(left.t[-1] - math.sqrt(2 * 0.5 / G)) < 2e-3

    mass = pushed_mass()
    bang_bang = simulate(
        mass, [0.0], [0.0], 1.0, controller=lambda q, v: [30.0] if q[0] <= 1e-12 else [-30.0]
    )
    assert bang_bang.status is StopReason.CHATTER and len(bang_bang.t) < 300
    held = simulate(mass, [0.0], [0.0], 0.5, controller=lambda q, v: [0.5 * G])
    assert held.status is StopReason.HORIZON
    assert np.allclose(held.impulses[:, 0, 0], 0.5 * G * 1e-3)

    failed = simulate(mass, [0.0], [0.0], 1.0, controller=lambda q, v: [math.nan])
    assert failed.status is StopReason.STEP_FAILED and len(failed.t) == 1


def test_bad_input_raises_model_error():
    bag, mass = bean_bag(), pushed_mass()
    with pytest.raises(ModelError):
        simulate(bag, [0, 0, 0], [0, 0], 1.0)  # wrong-length q0
    with pytest.raises(ModelError):
        simulate(bag, [0, 0], [0, 0, 0], 1.0)
    with pytest.raises(ModelError, match="penetrates"):
        simulate(bag, [0, -0.1], [0, 0], 1.0)
    with pytest.raises(ModelError):
        simulate(bag, [0, 1], [0, 0], 1.0, dt=0.0)
    with pytest.raises(ModelError, match="no inputs"):
        simulate(bag, [0, 1], [0, 0], 1.0, controller=lambda q, v: [0.0])
    with pytest.raises(ModelError, match="inputs"):
        simulate(mass, [0.0], [0.0], 1.0, controller=lambda q, v: [0.0, 1.0])
    with pytest.raises(ModelError):
        routh_impact(bag, [0, 0, 0], [0, -1])
    with pytest.raises(ModelError, match="unknown contact"):
        routh_impact(bag, [0, 0], [0, -1], contacts=["floor"])
    with pytest.raises(ModelError, match="weights"):
        routh_impact(bag, [0, 0], [0, -1], weights=[1.0, 2.0])


# ------------------------------------------------- Drake's MultibodyPlant, same bodies
def drake_point_mass(q0, v0, T, mu=0.5, dt=1e-3):
    """The bean bag (q = (y, z)) or the 3D point mass (q = (x, y, z)) in Drake: a 1 kg body
    on prismatic joints (it cannot roll) with a 1 cm sphere on a half-space, continuous
    time, stiff point contact (10⁶ N/m, Hunt–Crossley 200 s/m: nearly inelastic), Coulomb
    friction regularised below 1e-5 m/s, RK3 at accuracy 1e-5. Sampled every dt."""
    from pydrake.geometry import AddContactMaterial, HalfSpace, ProximityProperties, Sphere
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlantConfig
    from pydrake.multibody.tree import PrismaticJoint, SpatialInertia, UnitInertia
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder

    dims, radius = len(q0), 0.01
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=0.0, contact_model="point", stiction_tolerance=1e-5),
        builder,
    )
    frame = plant.world_frame()
    for i, axis in enumerate(np.eye(3)[[0, 2] if dims == 2 else [0, 1, 2]]):
        last = i == dims - 1
        inertia = (
            SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidSphere(radius))
            if last
            else SpatialInertia(0.0, np.zeros(3), UnitInertia(0, 0, 0))
        )
        body = plant.AddRigidBody(f"link{i}", inertia)
        plant.AddJoint(PrismaticJoint(f"slide{i}", frame, body.body_frame(), axis))
        frame = body.body_frame()
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=200.0, point_stiffness=1e6, friction=CoulombFriction(mu, mu), properties=props
    )
    plant.RegisterCollisionGeometry(body, RigidTransform(), Sphere(radius), "ball", props)
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "ground", CoulombFriction(mu, mu)
    )
    plant.Finalize()
    simulator = Simulator(builder.Build())
    simulator.get_mutable_integrator().set_target_accuracy(1e-5)
    context = plant.GetMyMutableContextFromRoot(simulator.get_mutable_context())
    lift = np.r_[np.zeros(dims - 1), radius]
    plant.SetPositions(context, np.asarray(q0, dtype=float) + lift)
    plant.SetVelocities(context, v0)
    Q, V = [], []
    for k in range(int(round(T / dt)) + 1):
        simulator.AdvanceTo(k * dt)
        Q.append(plant.GetPositions(context) - lift)
        V.append(plant.GetVelocities(context).copy())
    return np.array(Q), np.array(V)


def stop_time(traj_t, v, after):
    """First sample after `after` with the horizontal speed below 1 mm/s."""
    return traj_t[np.argmax((traj_t > after) & (np.linalg.norm(v[:, :-1], axis=1) < 1e-3))]


@pytest.mark.parametrize("mu_ours, agrees", [(0.5, True), (0.4, False)])
def test_landing_slide_matches_drake_multibodyplant(mu_ours, agrees):
    """Bean bag thrown at 4 m/s from 0.5 m: lands (t = 0.319 s), loses μ·3.13 m/s of its
    slide in the impact, decelerates at μ g, stops at 0.8155 s (analytic). Agreement with
    Drake: positions ≤ 3 mm, velocities ≤ 1 cm/s outside ±10 ms of the landing, stop ±2 ms.
    A 20 % different μ is detected."""
    q0, v0, T = [0.0, 0.5], [4.0, 0.0], 1.2
    traj = simulate(bean_bag(mu=mu_ours), q0, v0, T)
    Q, V = drake_point_mass(q0, v0, T)
    land = math.sqrt(2 * 0.5 / G)
    away = np.abs(traj.t - land) > 0.01
    close = bool(
        np.abs(traj.q - Q).max() <= 3e-3
        and np.abs(traj.v - V)[away].max() <= 1e-2
        and abs(stop_time(traj.t, traj.v, land) - stop_time(traj.t, V, land)) <= 2e-3
    )
    assert close is agrees
    if agrees:
        analytic = land + (4.0 - 0.5 * math.sqrt(2 * G * 0.5)) / (0.5 * G)
        assert abs(stop_time(traj.t, V, land) - analytic) <= 2e-3


def test_3d_slide_matches_drake_multibodyplant():
    """Sliding at 2 m/s at π/8 (between the pyramid's fixed edges): same straight path and
    stopping point as Drake's exact cone (≤ 1.5 mm), heading equal to 1e-12 rad."""
    direction = np.array([math.cos(math.pi / 8), math.sin(math.pi / 8), 0.0])
    traj = simulate(point_mass_3d(0.5), [0, 0, 0], 2.0 * direction, 0.6)
    Q, V = drake_point_mass([0, 0, 0], 2.0 * direction, 0.6)
    assert np.abs(traj.q - Q).max() <= 1.5e-3 and np.abs(traj.v - V).max() <= 1e-2
    headings = [math.atan2(P[-1, 1], P[-1, 0]) for P in (traj.q, Q)]
    assert np.allclose(headings, math.pi / 8, rtol=0, atol=1e-12)


# ----------------------------------------------------------------- Routh's impacts
def test_routh_frictionless_single_contact_is_eq_7():
    wheel = rimless_wheel(mu=0.0)
    q, v = left_support(0.2), np.array([1.5, -1.0, 1.0])
    path = routh_impact(wheel, q, v)
    assert path.contacts == ("foot_left",)
    H = evaluate(wheel, wheel.H, q)
    J = evaluate(wheel, wheel.J[1], q)[None, :]
    W = np.linalg.inv(H)
    Lambda = -np.linalg.solve(J @ W @ J.T, J @ v)  # eq. (6)
    v_plus = (np.eye(3) - W @ J.T @ np.linalg.solve(J @ W @ J.T, J)) @ v  # eq. (7)
    assert np.allclose(path.v_plus, v_plus, rtol=0, atol=1e-13)
    assert np.allclose(path.impulses[-1, 0], [Lambda[0], 0, 0], rtol=0, atol=1e-13)
    assert len(path.velocities) == 2


@pytest.mark.parametrize(
    "v_minus, v_plus",
    [
        ([2.0, -1.0], [1.5, 0.0]),  # slides throughout
        ([0.3, -1.0], [0.0, 0.0]),  # slides, then sticks
        ([0.0, -1.0], [0.0, 0.0]),
    ],
)  # sticks
def test_routh_bean_bag_matches_coulomb(v_minus, v_plus):
    path = routh_impact(bean_bag(mu=0.5), [0, 0], v_minus)
    assert np.allclose(path.v_plus, v_plus, atol=1e-14)
    assert math.isclose(path.impulses[-1, 0, 0], -v_minus[1])
    assert len(path.velocities) == (3 if 0 < v_minus[0] < 0.5 else 2)


def test_routh_3d_slides_against_the_slip():
    path = routh_impact(point_mass_3d(mu=0.5), [0, 0, 0], [0.6, 0.8, -1.0])
    assert np.allclose(path.v_plus, [0.3, 0.4, 0.0], atol=1e-12)


def test_routh_friction_dissipates_and_ends_at_zero_normal_velocity():
    rng = np.random.default_rng(1)
    H = np.diag([1.0, 1.0, 0.1])
    seen = 0
    for mu in (0.1, 0.3, 1.0):
        wheel = rimless_wheel(mu=mu)
        for _ in range(30):
            q = left_support(rng.uniform(0.0, 0.35))
            v = rng.normal(size=3)
            J = evaluate(wheel, wheel.J[1], q)
            if J @ v >= 0:
                continue
            seen += 1
            path = routh_impact(wheel, q, v)
            vs = path.velocities
            ke = [kinetic(H, x) for x in vs]
            mid = [kinetic(H, x) for x in 0.5 * (vs[1:] + vs[:-1])]
            assert np.all(np.diff(ke) <= 1e-12) and np.all(mid <= np.array(ke[:-1]) + 1e-12)
            assert abs(J @ path.v_plus) < 1e-9
            steps = np.diff(path.impulses[:, 0], axis=0)
            assert np.all(steps[:, 0] > 0)
            assert np.all(np.abs(steps[:, 1]) <= mu * steps[:, 0] * (1 + 1e-9))
    assert seen > 40


def test_routh_slip_reversal_slides_on_the_other_edge():
    """Fig. 1(b): the slip vanishes, sticking needs more than μ, the slip reverses."""
    mu = 0.2
    wheel = rimless_wheel(mu=mu)
    q, v = left_support(0.1), np.array([-0.5, -1.0, 1.0])
    path = routh_impact(wheel, q, v)
    Jf = evaluate(wheel, wheel.J_f[1], q)[0]
    slips = path.velocities @ Jf
    steps = np.diff(path.impulses[:, 0], axis=0)
    assert len(path.velocities) == 3
    assert slips[0] > 0 and abs(slips[1]) < 1e-12 and slips[2] < 0
    assert np.allclose(steps[:, 1], [-mu * steps[0, 0], mu * steps[1, 0]])


def test_routh_simultaneous_impacts_follow_the_weights():
    wheel = rimless_wheel()
    q, v = np.array([0, L * math.cos(ALPHA), 0]), np.array([0.3, -1.0, 0.5])
    H = np.diag([1.0, 1.0, 0.1])
    J = np.array([evaluate(wheel, Ji, q) for Ji in wheel.J])
    results = []
    for w in ([1.0, 3.0], {"foot_right": 1.0, "foot_left": 3.0}, [3.0, 1.0]):
        path = routh_impact(wheel, q, v, weights=w)
        first = path.impulses[1, :, 0] - path.impulses[0, :, 0]
        expected = np.array([w["foot_right"], w["foot_left"]] if isinstance(w, dict) else w)
        assert np.allclose(first / first.sum(), expected / expected.sum())
        assert np.all(J @ path.v_plus >= -1e-9)
        assert np.all(np.diff([kinetic(H, x) for x in path.velocities]) <= 1e-12)
        results.append(path.v_plus)
    assert np.allclose(results[0], results[1]) and not np.allclose(results[0], results[2])


def v_along_routh_paths(system, V, states):
    """V at the vertices and midpoints of Routh's path from each pre-impact state."""
    out = []
    for q, v in states:
        vs = routh_impact(system, q, v).velocities
        pts = np.empty((2 * len(vs) - 1, system.n))
        pts[0::2], pts[1::2] = vs, 0.5 * (vs[1:] + vs[:-1])
        out.append(compile_function(system, V)(np.tile(q, (len(pts), 1)), pts))
    return out


def test_condition_19_along_routh_paths(bean_bag_system, bean_bag_energy):
    """Condition (19) in action: along Routh's path from any pre-impact state, a certified V
    (the bean bag's energy, verified by program (30)) never increases; V = (ẏ + ż)², which
    is no certificate, does."""
    bag = bean_bag_system
    assert bean_bag_energy.verified
    rng = np.random.default_rng(4)
    states = [([0.0, 0.0], [rng.normal(), -abs(rng.normal())]) for _ in range(40)]
    for values in v_along_routh_paths(bag, bag.energy, states):
        assert np.all(np.diff(values) <= 1e-12)
    yd, zd = bag.v
    rises = [
        np.max(np.diff(values)) > 1e-3
        for values in v_along_routh_paths(bag, (yd + zd) ** 2, states)
    ]
    assert sum(rises) >= 5


def test_no_impact_leaves_the_velocity_unchanged():
    path = routh_impact(bean_bag(), [0, 0], [1.0, 0.5])
    assert path.contacts == () and np.array_equal(path.v_plus, [1.0, 0.5])


# -------------------------------------------------------------- compiler and LCP
def test_compiled_expressions_match_pydrake():
    wheel = rimless_wheel()
    rng = np.random.default_rng(2)
    exprs = [
        wheel.energy,
        *wheel.C,
        *(c.phi for c in wheel.contacts),
        *wheel.J[0],
        *wheel.J_f[1].ravel(),
    ]
    x, thd = wheel.q[0], wheel.v[2]
    exprs += [
        exp(x) / (1 + x**2),
        sqrt(x**2 + 1) ** 1.5,
        atan2(x, thd),
        tanh(thd) * sym_abs(x),
        sym_max(x, thd) - sym_min(x, thd),
    ]
    f = compile_function(wheel, exprs)
    for _ in range(20):
        q, v = rng.normal(size=3), rng.normal(size=3)
        assert np.allclose(f(q, v), evaluate(wheel, exprs, q, v), rtol=1e-13, atol=1e-13)
    with pytest.raises(ModelError, match="neither in q"):
        compile_function(wheel, [x * Variable("k")])


def test_lemke_solves_positive_definite_lcps():
    rng = np.random.default_rng(3)
    for n in (1, 4, 12):
        A, S = rng.normal(size=(n, n)), rng.normal(size=(n, n))
        M, q = A @ A.T + 0.1 * np.eye(n) + (S - S.T), rng.normal(size=n)
        z = lemke(M, q)
        w = M @ z + q
        assert np.all(z >= 0) and np.all(w >= -1e-10) and abs(z @ w) < 1e-10
    assert np.array_equal(lemke(np.eye(2), [1.0, 2.0]), [0.0, 0.0])
    assert lemke(-np.eye(1), [-1.0]) is None  # ray termination: no solution


def test_stool_on_three_feet_simulates_through_degenerate_lcps():
    """Three closed feet with 8-edge pyramids give a 30 × 30 LCP whose tangential block has
    rank 6; from this state Lemke with e = 1 ends on a ray by round-off (measured), and a
    random covering vector d > 0 solves it (`simulation.RETRIES`)."""
    import contactsos.simulation as S
    from contactsos.examples import stool

    s = stool()
    q0 = [0.0, 0.0, 0.36682787609097584, 0.003869339022232729, -0.03033971544085247]
    v0 = [
        0.017505926527167537,
        0.1031508651331896,
        0.024124759400109275,
        -0.03576530185746929,
        1.7203815080398206,
    ]
    assert S.simulate(s, q0, v0, 1.0).status is S.StopReason.HORIZON
    retries, S.RETRIES = S.RETRIES, 0
    try:
        assert S.simulate(s, q0, v0, 1.0).status is S.StopReason.STEP_FAILED
    finally:
        S.RETRIES = retries
