"""The rimless wheel (§V-B): a floating planar body with two contact spokes at ±α."""

from __future__ import annotations

import math

from pydrake.symbolic import Variable, cos, sin

from ..model import Contact, ContactSystem


def rimless_wheel(m: float = 1.0, l: float = 1.0, I: float = 0.1, alpha: float = math.pi / 8,
                  g: float = 9.81, mu: float = 1.0) -> ContactSystem:
    """q = (x, z, θ), v = (ẋ, ż, θ̇); hub at (x, z), feet at (x + l sin(θ ± α), z − l cos(θ ± α)).

    Parameters (the paper gives none):
    - m = 1 kg, l = 1 m, g = 9.81 m/s²: unit scale, so energies read in units of m g l;
    - α = π/8: the half-angle between neighbouring spokes of an 8-spoke wheel;
    - I = 0.1 kg m² about the hub (light spokes, a hub of radius ≈ 0.45 m if a disk);
    - μ = 1.0: rubber-like feet, enough that a foot sticks while the wheel pivots on it.
    The rest is double support, z = l cos α, θ = 0; x is cyclic and ignored, so the state is
    (z̃, s, w, ẋ, ż, θ̇) with s = sin θ, w = 1 − cos θ. The single-support equilibrium
    (θ = ±α, z = l) lies m g l (1 − cos α) above the rest."""
    x, z, th = Variable("x"), Variable("z"), Variable("theta")
    xd, zd, thd = Variable("xd"), Variable("zd"), Variable("thetad")
    feet = []
    for name, sign in (("foot_right", 1.0), ("foot_left", -1.0)):
        feet.append(Contact(phi=z - l * cos(th + sign * alpha),
                            tangent=x + l * sin(th + sign * alpha), mu=mu, name=name))
    return ContactSystem(
        q=[x, z, th], v=[xd, zd, thd], H=[[m, 0, 0], [0, m, 0], [0, 0, I]],
        C=[0, m * g, 0], contacts=feet, angles=[th], ignore=[x],
        equilibrium={x: 0.0, z: l * math.cos(alpha), th: 0.0},
        energy=0.5 * m * (xd ** 2 + zd ** 2) + 0.5 * I * thd ** 2 + m * g * z,
        name="rimless_wheel",
        parameters={"m": m, "l": l, "I": I, "alpha": alpha, "g": g, "mu": mu})
