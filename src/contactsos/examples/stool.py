"""A three-legged stool (§III-D): a 3D rigid body resting on three frictional feet."""

from __future__ import annotations

import math

from pydrake.symbolic import Variable, cos, sin

from ..model import Contact, ContactSystem, from_lagrangian
from ._params import checked, nonnegative, positive
from ._pivot import on_lowest_contact, tipping_barrier


@checked(m=positive("the mass in kg"),
         h=positive("the centre of mass's height above the feet in m"),
         r=positive("the radius of the feet's circle in m"),
         I_h=positive("the moment of inertia about a horizontal axis in kg m²"),
         I_z=positive("the moment of inertia about the vertical in kg m²"),
         g=positive("gravity in m/s²"), mu=nonnegative("the Coulomb friction coefficient"))
def stool(m: float = 2.0, h: float = 0.36, r: float = 0.2, I_h: float = 0.04,
          I_z: float = 0.04, g: float = 9.81, mu: float = 0.5) -> ContactSystem:
    """q = (x, y, z, θ, φ): centre of mass (x, y, z) and attitude R = R_y(θ) R_x(φ) (pitch θ,
    roll φ, no yaw); feet at body points (r cos γ_i, r sin γ_i, −h), γ_i = 0, ±2π/3. Each foot
    is a 3D contact (φ_i = its height, tangents its x and y; Contact.dim = 2).

    Yaw is locked (the body rides on a gimbal, outer axis y fixed in the world, inner axis
    the body's x, on a frictionless carriage): the tilt R_y R_x reaches every attitude the
    stool can tip into, and yaw, though it does not change the gaps, could not be ignored as
    cyclic — the friction directions J_f (world x, y) turn with it — so it would add three
    polynomial variables (s, w, rate). The body angular velocity is (φ̇, θ̇ cos φ, −θ̇ sin φ),
    so T = ½m‖ṗ‖² + ½(I_h φ̇² + (I_h cos² φ + I_z sin² φ) θ̇²), polynomial in sin/cos.

    Parameters (a kitchen stool): m = 2 kg (a 1.2 kg seat at 0.45 m and 0.8 kg of legs put
    the centre of mass h = 0.36 m above the feet); feet on a circle of radius r = 0.2 m;
    I_h = I_z = 0.04 kg m² (estimates for this seat and legs are 0.043 about a horizontal
    axis and 0.035 about the vertical; taking them equal makes H constant, while I_h ≠ I_z
    gives H(φ) with det H = m³ I_h (I_h cos² φ + I_z sin² φ), cleared as in §III-E);
    μ = 0.5 (wood on a floor); g = 9.81 m/s². The rest stands on all three feet, z = h,
    θ = φ = 0; x, y are cyclic and ignored: 8 states, 10 polynomial variables
    (z̃, s_θ, w_θ, s_φ, w_φ, ẋ, ẏ, ż, θ̇, φ̇). The cheapest way over is tipping about an edge
    between two feet (at the inradius r/2 from the centre): E* = m g (√(h² + r²/4) − h).
    The reflection (y, φ) → −(y, φ) fixes foot 0 and swaps feet 1 and 2 (`mirror`).

    Shapes: the sublevel sets Q ≤ E*/4 ("inner") and Q ≤ E* ("outer") of
    Q = T + E*[(z̃/z*)² + (δ²(θ) + δ²(φ))/t*²], δ²(a) = 2(1 − cos a) ≈ a², which approximates
    the energy on A near the rest: gravity is linear in z̃ and tilting at fixed height lowers a
    foot into the ground, so the energy has no curvature there; z̃² and the tilt get the
    edge-tipping rise z* and angle t* as half-axes. `landscape.derive` finds the same E*
    (the edge pass, 0.2674 J) and a G_O through it whose boundary stays at 0.998 E*, but
    per-coordinate half-axes (the pitch reaches E* over foot 0 at 0.073 rad, before the
    edge); these shapes stay declared because the stool's ρ (docs/results.md) was measured
    on them."""
    x, y, z, th, ph = (Variable(n) for n in ("x", "y", "z", "theta", "phi"))
    xd, yd, zd, thd, phd = (Variable(n) for n in ("xd", "yd", "zd", "thetad", "phid"))
    st, ct, sp, cp = sin(th), cos(th), sin(ph), cos(ph)
    feet = []
    half = r * math.sqrt(3.0) / 2      # feet 1 and 2 exact mirror images (y → −y)
    for i, (bx, by) in enumerate(((r, 0.0), (-r / 2, half), (-r / 2, -half))):
        bz = -h                                                    # foot in the body frame
        feet.append(Contact(
            phi=z - st * bx + ct * sp * by + ct * cp * bz,
            tangent=[x + ct * bx + st * sp * by + st * cp * bz, y + cp * by - sp * bz],
            mu=mu, name=f"foot{i}"))
    kinetic = 0.5 * (m * (xd ** 2 + yd ** 2 + zd ** 2) + I_h * phd ** 2
                     + (I_h * cp ** 2 + I_z * sp ** 2) * thd ** 2)
    rise, tilt = tipping_barrier(h, r / 2)
    E_star = m * g * rise
    Q = kinetic + E_star * (((z - h) / rise) ** 2 + 2 * (2 - ct - cp) / tilt ** 2)
    return from_lagrangian(
        [x, y, z, th, ph], [xd, yd, zd, thd, phd], kinetic, m * g * z, feet,
        angles=[th, ph], ignore=[x, y], equilibrium={x: 0.0, y: 0.0, z: h, th: 0.0, ph: 0.0},
        mirror=[y, ph],
        name="stool", shapes={"inner": Q / (E_star / 4), "outer": Q / E_star},
        parameters={"m": m, "h": h, "r": r, "I_h": I_h, "I_z": I_z, "g": g, "mu": mu})


def stool_slices(system: ContactSystem, half_angle: float = 0.3, half_rate: float = 3.0
                 ) -> list[dict]:
    """Two slices for `plot.save_slices`, each standing on its lowest foot (z lowered by
    min_i φ_i, which φ_i = z + … allows): (a) pitch θ against roll φ at rest; (b) roll φ
    against its rate φ̇."""
    th, ph = system.q[3], system.q[4]
    on_lowest_foot = on_lowest_contact(system, 2)
    return [{"axes": [(ph, (-half_angle, half_angle)), (th, (-half_angle, half_angle))],
             "through": on_lowest_foot, "title": "(a) attitude at rest, on the lowest foot"},
            {"axes": [(ph, (-half_angle, half_angle)), (system.v[4], (-half_rate, half_rate))],
             "through": on_lowest_foot, "title": "(b) roll and roll rate, on the lowest foot"}]
