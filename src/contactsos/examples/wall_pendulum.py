"""An actuated pendulum leaning against a wall: a small controlled test system (Algorithm 1)."""

from __future__ import annotations

import math

from pydrake.symbolic import Expression, Variable, cos, sin

from ..errors import ModelError
from ..model import Contact, ContactSystem
from ._params import checked, finite, interval, nonnegative, positive

__all__ = ["wall_pendulum", "pd_controller"]


@checked(m=positive("the mass in kg"), l=positive("the rod's length in m"),
         lean=interval(0.0, math.pi / 2, "the rest's lean towards the wall in rad"),
         mu=nonnegative("the Coulomb friction coefficient"), g=positive("gravity in m/s²"),
         kp=finite("the PD stiffness in N m/rad"), kd=nonnegative("the PD damping in N m s"),
         outer_angle=interval(0.0, math.pi, "the outer shape's reach in rad", hi_closed=True))
def wall_pendulum(m: float = 1.0, l: float = 1.0, lean: float = 0.1, mu: float = 0.3,
                  g: float = 9.81, kp: float | None = None, kd: float = 1.0,
                  outer_angle: float = 1.0) -> ContactSystem:
    """A uniform rod hinged at its foot, angle θ from the upward vertical (positive towards the
    wall), leaning with its tip on a vertical wall at distance l sin(lean); a hinge torque u
    (B = 1). Tip at (l sin θ, l cos θ): φ = l sin(lean) − l sin θ, tangent the tip's height,
    Coulomb friction at the wall. H = m l²/3, C = −m g (l/2) sin θ. State (s, w, θ̇): three
    polynomial variables, with a frictional impact and an input: small enough for `make test`.

    Parameters: m = 1 kg, l = 1 m, g = 9.81 m/s²; lean = 0.1 rad, so the passive rest is
    stable only up to E* = m g (l/2)(1 − cos lean) = 0.0245 J (the upright, where it would fall
    away from the wall): a region a controller can enlarge a lot; μ = 0.3 (wood on plaster).
    PD gains (`pd_controller`): kp = m g l (default: twice gravity's toppling stiffness
    m g l/2, leaving the closed loop k_cl = 4.93 N m/rad at the rest), kd = 1 N m s (damping
    ratio ≈ 0.4).

    Shapes: Q = ½ I θ̇² + ½ k_cl δ²(θ̃), δ²(a) = 2(1 − cos a) ≈ a², the closed loop's energy
    to second order about the rest, k_cl = kp − m g (l/2) cos(lean) its stiffness (gravity's
    curvature there is negative). "outer" = {Q ≤ Q_O} with the level Q_O reached at
    |θ̃| = outer_angle (1 rad) at rest; "inner" = {Q ≤ Q_O/4}, a small initial G_I. They
    are not `landscape.derive`'s recipe, which reads the open-loop energy (u = 0): the
    design certifies the closed loop, whose energy is this Q."""
    kp = m * g * l if kp is None else float(kp)
    k_cl = kp - m * g * l / 2 * math.cos(lean)
    if k_cl <= 0:
        raise ModelError(f"kp = {kp} must exceed m g (l/2) cos(lean) = "
                         f"{m * g * l / 2 * math.cos(lean):.4g} N m: the shapes are levels "
                         "of the closed-loop energy, which needs a positive stiffness")
    th, thd, u = Variable("theta"), Variable("thetad"), Variable("u")
    I = m * l ** 2 / 3
    Q = 0.5 * I * thd ** 2 + k_cl * (1 - cos(th - lean))
    Q_outer = k_cl * (1 - math.cos(outer_angle))
    return ContactSystem(
        q=[th], v=[thd], H=[[I]], C=[-m * g * l / 2 * sin(th)], B=[[1.0]], u=[u],
        contacts=[Contact(phi=l * math.sin(lean) - l * sin(th), tangent=l * cos(th), mu=mu,
                          name="wall")],
        angles=[th], equilibrium={th: lean},
        energy=0.5 * I * thd ** 2 + m * g * l / 2 * cos(th), name="wall_pendulum",
        shapes={"inner": Q / (Q_outer / 4), "outer": Q / Q_outer},
        parameters={"m": m, "l": l, "lean": lean, "mu": mu, "g": g, "kp": kp, "kd": kd,
                    "outer_angle": outer_angle})


def pd_controller(pendulum: ContactSystem) -> list[Expression]:
    """An initial controller for Algorithm 1: u = −kp sin θ̃ − kd θ̇, θ̃ = θ − lean (zero at
    the rest, so the rest stays an equilibrium)."""
    (th,), (thd,) = pendulum.q, pendulum.v
    p = pendulum.parameters
    return [-p["kp"] * sin(th - p["lean"]) - p["kd"] * thd]
