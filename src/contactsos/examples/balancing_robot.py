"""The balancing robot (§V-D, Fig. 6): a rimless-wheel base with two legs and an actuated torso."""

from __future__ import annotations

import math

from pydrake.symbolic import Expression, Variable, cos, sin

from ..errors import ModelError
from ..model import Contact, ContactSystem
from ..taylor import taylor_about_rest, taylor_system
from ._params import checked, finite, integer, interval, nonnegative, positive
from ._pivot import on_lowest_contact, tipping_barrier

__all__ = ["balancing_robot", "pd_controller", "closed_loop_energy", "robot_slices"]


@checked(m_base=positive("the base's mass in kg"),
         I_base=positive("the base's moment of inertia in kg m²"),
         l=positive("the spoke length in m"),
         alpha=interval(0.0, math.pi / 2, "the half-angle between the legs in rad"),
         m_torso=positive("the torso's mass in kg"),
         l_torso=positive("the torso mass's distance from the hip in m"),
         I_torso=nonnegative("the torso's own moment of inertia in kg m²"),
         g=positive("gravity in m/s²"), mu=nonnegative("the Coulomb friction coefficient"),
         kp=finite("the PD stiffness in N m/rad"), kd=nonnegative("the PD damping in N m s"),
         taylor_order=integer(1, "the Taylor order, or None for the exact model"))
def balancing_robot(m_base: float = 1.0, I_base: float = 0.1, l: float = 1.0,
                    alpha: float = math.pi / 8, m_torso: float = 1.0, l_torso: float = 0.5,
                    I_torso: float = 0.0, g: float = 9.81, mu: float = 1.0,
                    kp: float | None = None, kd: float = 1.0,
                    taylor_order: int | None = None) -> ContactSystem:
    """q = (x, z, θ, β): (x, z) the centre of mass of the whole robot, θ the base angle, β the
    torso's absolute angle; u the hip torque on the joint angle ψ = β − θ, so B = (0, 0, −1, 1).

    The feet are the rimless wheel's, carried by the hub (the base's centre of mass, ε =
    m_torso l_torso / M below (x, z) with the torso upright; `_feet`). With M the total mass
    and μ_r = m_base m_torso / M the reduced mass, T = ½M(ẋ² + ż²) + ½I_base θ̇² +
    ½(I_torso + μ_r l_torso²) β̇² and U = M g z: H, C and B are constant, so the dynamics are
    exactly polynomial and only the contact geometry carries sin/cos. x is cyclic and ignored:
    7 states (z̃, θ, β and four velocities), 9 polynomial variables (z̃, s_θ, w_θ, s_β, w_β, v)
    in the exact model.

    Parameters (the paper gives none):
    - base as the rimless wheel's: m_base = 1 kg, I_base = 0.1 kg m², l = 1 m, α = π/8,
      μ = 1.0 (rubber feet), g = 9.81 m/s²;
    - torso: a point mass m_torso = 1 kg (I_torso = 0) at l_torso = 0.5 m above the hip, as
      heavy as the base, so that on a held base it is an inverted pendulum of toppling
      stiffness m_torso g l_torso = 4.9 N m that the hip must actively hold up;
    - PD gains on ψ (`pd_controller`): kp = 2 m_torso g l_torso (default; twice the torso's
      toppling stiffness, so the closed loop with the base held has stiffness kp − m g l > 0),
      kd = 1.0 N m s (damping ratio ≈ 0.45 about the hip with the base held).
    The rest is double support with the torso upright, z = l cos α + ε, θ = β = 0; it needs
    no torque (u = 0) but is unstable without control. The reflection (x, θ, β) → −(x, θ, β)
    swaps the feet (`mirror`).

    taylor_order: None keeps the exact sin/cos model (H⁻¹ is constant here, so nothing is hard
    about it). An integer k returns the paper's form instead: φ and the tangents replaced by
    their degree-k Taylor polynomials in (z̃, θ̃, β̃) (`contactsos.taylor.taylor_system`; H, C,
    B are already polynomial), 7 polynomial variables. The remainder, O(‖q̃‖^{k+1}) in φ, is
    neglected as in the paper: certificates then hold for the expanded model and are to be
    checked against the exact one by simulation.

    Shapes ("inner", "outer"): Q ≤ E*/4 and Q ≤ E*, Q ≈ the closed-loop energy (`_shapes`;
    `landscape.derive` would read the open loop's, whose rest is unstable)."""
    M = m_base + m_torso
    eps = m_torso * l_torso / M
    kp, k_joint = _gains(kp, m_torso, g, l_torso)
    x, z, th, be = Variable("x"), Variable("z"), Variable("theta"), Variable("beta")
    xd, zd, thd, bed = Variable("xd"), Variable("zd"), Variable("thetad"), Variable("betad")
    u = Variable("u")
    z0 = l * math.cos(alpha) + eps
    I_beta = I_torso + m_base * m_torso / M * l_torso ** 2
    kinetic = 0.5 * M * (xd ** 2 + zd ** 2) + 0.5 * I_base * thd ** 2 + 0.5 * I_beta * bed ** 2
    system = ContactSystem(
        q=[x, z, th, be], v=[xd, zd, thd, bed],
        H=[[M, 0, 0, 0], [0, M, 0, 0], [0, 0, I_base, 0], [0, 0, 0, I_beta]],
        C=[0, M * g, 0, 0], B=[[0], [0], [-1], [1]], u=[u],
        contacts=_feet(x, z, th, be, eps, l, alpha, mu),
        angles=[th, be], ignore=[x], equilibrium={x: 0.0, z: z0, th: 0.0, be: 0.0},
        mirror=[x, th, be], energy=kinetic + M * g * z, name="balancing_robot",
        shapes=_shapes(kinetic, z, th, be, z0, M * g, l * math.sin(alpha), k_joint),
        parameters={"m_base": m_base, "I_base": I_base, "l": l, "alpha": alpha,
                    "m_torso": m_torso, "l_torso": l_torso, "I_torso": I_torso, "g": g,
                    "mu": mu, "kp": kp, "kd": kd, "taylor_order": None})
    return (system if taylor_order is None
            else taylor_system(system, taylor_order, name=system.name))


def _gains(kp, m_torso, g, l_torso) -> tuple[float, float]:
    """kp (None: the default 2 m_torso g l_torso) and k_joint = kp − m_torso g l_torso, the
    stiffness of the PD-held torso on a held base. The shapes are built on k_joint
    (`_shapes`), so it must be positive: ModelError otherwise."""
    kp = 2 * m_torso * g * l_torso if kp is None else float(kp)
    k_joint = kp - m_torso * g * l_torso
    if k_joint <= 0:
        raise ModelError(f"kp = {kp} must exceed m_torso g l_torso = "
                         f"{m_torso * g * l_torso:.4g} N m for the PD loop to hold the torso "
                         "up (the shapes use the closed-loop stiffness kp − m g l_torso)")
    return kp, k_joint


def _feet(x, z, th, be, eps, l, alpha, mu) -> list[Contact]:
    """The two feet, at hub + l (sin(θ ± α), −cos(θ ± α)) as on the rimless wheel, with the
    hub (the base's centre of mass) at (x + ε sin β, z − ε cos β), ε = m_torso l_torso / M:
    (x, z) is the whole robot's centre of mass and the torso mass sits at
    hub + l_torso (−sin β, cos β)."""
    hub_x, hub_z = x + eps * sin(be), z - eps * cos(be)
    return [Contact(phi=hub_z - l * cos(th + sign * alpha),
                    tangent=hub_x + l * sin(th + sign * alpha), mu=mu, name=name)
            for name, sign in (("foot_right", 1.0), ("foot_left", -1.0))]


def _shapes(kinetic, z, th, be, z0, weight, half_stance, k_joint) -> dict:
    """{"inner": Q/(E*/4), "outer": Q/E*} for a quadratic Q that approximates the
    closed-loop energy E + kp(1 − cos ψ̃) (`closed_loop_energy`) on A near the rest,
    Q = ½vᵀHv + E*[(z̃/z*)² + δ²(θ̃)/θ*²] + ½(kp − m_torso g l_torso) δ²(ψ̃),
    δ²(a) = 2(1 − cos a) ≈ a², where E* = M g z* is the barrier of tipping onto one foot with
    the torso locked (the centre of mass rises by z* while the robot turns by θ*;
    `tipping_barrier` of the height z0 and the half-stance l sin α). The energy's Hessian at
    the rest is modified (§V-D) in three directions: gravity is linear in z̃ (no curvature),
    so z̃² is matched at the barrier height z*; turning the base at fixed height lowers a foot
    into the ground (inadmissible), so the energy has no θ̃-curvature either and δ²(θ̃) gets
    the barrier angle θ* as half-axis; the torso's passive curvature − m g l_torso is
    negative and is replaced by the closed loop's k_joint = kp − m g l_torso."""
    rise, angle = tipping_barrier(z0, half_stance)
    E_star = weight * rise
    Q = (kinetic + E_star * (((z - z0) / rise) ** 2 + 2 * (1 - cos(th)) / angle ** 2)
         + k_joint * (1 - cos(be - th)))
    return {"inner": Q / (E_star / 4), "outer": Q / E_star}


def _joint(robot: ContactSystem):
    """ψ̃ = β − θ (the rest has ψ = 0) and ψ̇."""
    _, _, th, be = robot.q
    _, _, thd, bed = robot.v
    return be - th, bed - thd


def pd_controller(robot: ContactSystem) -> list[Expression]:
    """The initial controller of Algorithm 1 (§V-D): PD on the joint angle,
    u = −kp sin ψ̃ − kd ψ̇ (sin keeps it polynomial in s, c; ≈ −kp ψ̃ near the rest),
    Taylor-expanded like the model when `robot` is the Taylor form."""
    psi, psid = _joint(robot)
    p = robot.parameters
    u = -p["kp"] * sin(psi) - p["kd"] * psid
    order = p["taylor_order"]
    return [u if order is None else taylor_about_rest(robot, u, order)]


def closed_loop_energy(robot: ContactSystem) -> Expression:
    """E + kp(1 − cos ψ̃): along the PD loop dE/dt = −kd ψ̇² and impacts dissipate, so it is
    the natural Lyapunov candidate of the closed loop. For the Taylor form the spring term
    is expanded one order higher than the controller, so that its gradient is exactly the
    expanded PD torque."""
    psi, _ = _joint(robot)
    p = robot.parameters
    spring = p["kp"] * (1 - cos(psi))
    order = p["taylor_order"]
    return robot.energy + (spring if order is None
                           else taylor_about_rest(robot, spring, order + 1))


def robot_slices(robot: ContactSystem, theta: float = 0.2, beta: float = 0.8,
                 rate: float = 8.0) -> list[dict]:
    """The two slices of Fig. 7 for `plot.save_slices` (half-widths theta, beta in rad, rate
    in rad/s): (a) base angle θ against torso angle β with velocities zero, standing on the
    lowest foot (z lowered by min_i φ_i); (b) the angular velocities θ̇, β̇ at the rest,
    simulated from a grid of initial states ("simulate": converged ones marked, Fig. 7b)."""
    th, be = robot.q[2], robot.q[3]
    return [{"axes": [(th, (-theta, theta)), (be, (-beta, beta))],
             "through": on_lowest_contact(robot, 1),
             "title": "(a) base and torso angles, velocities zero, on the lowest foot"},
            {"axes": [(robot.v[2], (-rate, rate)), (robot.v[3], (-rate, rate))],
             "simulate": True,
             "title": "(b) angular velocities at the rest; ★ simulated, converged"}]
