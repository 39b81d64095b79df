"""The rimless wheel (§V-B): a floating planar body with two contact spokes at ±α."""

from __future__ import annotations

import math

from pydrake.symbolic import Variable, cos, sin

from ..errors import ModelError
from ..model import Contact, ContactSystem
from ._params import checked, interval, nonnegative, positive

GRID = 1024    # foot offsets on the 2⁻¹⁰ m grid (docstring)


@checked(m=positive("the mass in kg"), l=positive("the spoke length in m"),
         I=positive("the moment of inertia about the hub in kg m²"),
         alpha=interval(0.0, math.pi / 2, "the half-angle between neighbouring spokes in rad"),
         g=positive("gravity in m/s²"), mu=nonnegative("the Coulomb friction coefficient"))
def rimless_wheel(m: float = 1.0, l: float = 1.0, I: float = 0.1, alpha: float = math.pi / 8,
                  g: float = 9.81, mu: float = 1.0) -> ContactSystem:
    """q = (x, z, θ), v = (ẋ, ż, θ̇); hub at (x, z), feet at (x + l sin(θ ± α), z − l cos(θ ± α)).

    Parameters (the paper gives none):
    - m = 1 kg, l = 1 m, g = 9.81 m/s²: unit scale, so energies read in units of m g l;
    - α = π/8: the half-angle between neighbouring spokes of an 8-spoke wheel;
    - I = 0.1 kg m² about the hub (light spokes, a hub of radius ≈ 0.45 m if a disk);
    - μ = 1.0: rubber-like feet, enough that a foot sticks while the wheel pivots on it.
      (With μ < tan α ≈ 0.41 the feet slip and a quartic V certifies states above the
      single-support energy, §V-B's claim; with μ = 1 it is held to the energy —
      docs/benchmarks.md.)
    The rest is double support, z = l cos α, θ = 0; x is cyclic and ignored, so the state is
    (z̃, s, w, ẋ, ż, θ̇) with s = sin θ, w = 1 − cos θ. The single-support equilibrium
    (θ = ±α, z = l) lies m g l (1 − cos α) above the rest. The reflection (x, θ) → (−x, −θ)
    swaps the feet (`mirror`), so each foot's conditions are proved once.

    The feet sit at (±l sin α, −l cos α) from the hub rounded to the 2⁻¹⁰ m grid, and l, α
    are those of the wheel so built (defaults: l = 1 + 1.9e-6 m, α = π/8 + 1.4e-4). With offsets
    of ten binary digits every product the compiler forms is exact in floating point, so the
    compiled conditions are this wheel's own: an energy-like V makes them tight (V̇ ≡ 0 in
    flight, no loss in a pivoting impact), and only then is its exact certificate
    (`sos.exact`) consistent (docs/exact_rimless_wheel.md).

    The shapes below are `landscape.derive`'s recipe (its inner shape is this one; its G_O's
    velocity margins 6 %, not 6.4 % and 8.7 %), written out for the exact certificate."""
    h, r = (round(l * f(alpha) * GRID) / GRID for f in (math.cos, math.sin))
    if h == 0 or r == 0:
        raise ModelError(f"rimless_wheel: the feet sit on the 2⁻¹⁰ m grid, and l = {l!r}, "
                         f"α = {alpha!r} put a foot offset (l cos α = {l * math.cos(alpha):.3g}, "
                         f"l sin α = {l * math.sin(alpha):.3g} m) on 0: use l sin α and "
                         "l cos α ≥ 2⁻¹¹ m (a longer spoke or an α farther from 0 and π/2)")
    l, alpha = math.hypot(h, r), math.atan2(r, h)
    x, z, th = Variable("x"), Variable("z"), Variable("theta")
    xd, zd, thd = Variable("xd"), Variable("zd"), Variable("thetad")
    E_star = m * g * (l - h)                # single-support energy above rest
    dz, sn, w = z - h, sin(th), 1 - cos(th)
    # G_O: an ellipsoid in (z̃, s, 1 − c, v) whose boundary passes through the single-support
    # saddle (z̃, s, w) = (l(1 − cos α), l sin α, 1 − cos α)·(1/√3 of each half-axis²) and
    # whose velocity half-axes exceed the kinetic-energy reach √(2E*/m), √(2E*/I) by ≈ 6 %:
    # sampled, E ≥ 1.002 E* on ∂G_O ∩ A, so a scaled energy is feasible.
    k = math.sqrt(3.0)
    a = {"z": k * (l - h), "s": k * r, "w": k * (1 - h / l),
         "v": 1.064 * math.sqrt(2 * E_star / m), "w_th": 1.087 * math.sqrt(2 * E_star / I)}
    outer = ((dz / a["z"]) ** 2 + (sn / a["s"]) ** 2 + (w / a["w"]) ** 2
             + (xd ** 2 + zd ** 2) / a["v"] ** 2 + (thd / a["w_th"]) ** 2)
    # inner shape: energy-matched half-axes (E = E* at each axis end; z̃ via m g z̃ = E*)
    inner = ((dz / (l - h)) ** 2 + (sn / r) ** 2 + (w / (1 - h / l)) ** 2
             + m * (xd ** 2 + zd ** 2) / (2 * E_star) + I * thd ** 2 / (2 * E_star))
    feet = []
    for name, sign in (("foot_right", 1.0), ("foot_left", -1.0)):
        feet.append(Contact(phi=z - (h * cos(th) - sign * r * sin(th)),   # z − l cos(θ ± α)
                            tangent=x + h * sin(th) + sign * r * cos(th), mu=mu, name=name))
    return ContactSystem(
        q=[x, z, th], v=[xd, zd, thd], H=[[m, 0, 0], [0, m, 0], [0, 0, I]],
        C=[0, m * g, 0], contacts=feet, angles=[th], ignore=[x],
        equilibrium={x: 0.0, z: h, th: 0.0},
        energy=0.5 * m * (xd ** 2 + zd ** 2) + 0.5 * I * thd ** 2 + m * g * z,
        name="rimless_wheel", shapes={"inner": inner, "outer": outer}, mirror=[x, th],
        parameters={"m": m, "l": l, "I": I, "alpha": alpha, "g": g, "mu": mu})
