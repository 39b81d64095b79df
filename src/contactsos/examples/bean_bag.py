"""The bean bag toss (§V-A): a planar point mass landing inelastically on the ground."""

from __future__ import annotations

from pydrake.symbolic import Variable

from ..model import Contact, ContactSystem
from ._params import checked, nonnegative, positive


@checked(m=positive("the mass in kg"), g=positive("gravity in m/s²"),
         mu=nonnegative("the Coulomb friction coefficient"))
def bean_bag(m: float = 1.0, g: float = 9.81, mu: float = 0.5) -> ContactSystem:
    """q = (y, z), φ = z, tangent y; m ÿ = λ_T, m z̈ = −m g + λ_N.

    m = 1 kg and g = 9.81 m/s² (the paper's analysis holds for any m, g > 0);
    μ = 0.5, a typical value for a fabric bag on a floor (the paper gives none; energy
    verifies for every μ ≥ 0). y is cyclic and ignored: the state is (z, ẏ, ż). The
    reflection y → −y maps the slip-forward contact condition onto the slip-backward one
    (`mirror`), so only one is compiled."""
    y, z = Variable("y"), Variable("z")
    yd, zd = Variable("yd"), Variable("zd")
    return ContactSystem(
        q=[y, z], v=[yd, zd], H=[[m, 0], [0, m]], C=[0, m * g],
        contacts=[Contact(phi=z, tangent=y, mu=mu, name="ground")],
        ignore=[y], equilibrium={y: 0.0, z: 0.0}, mirror=[y],
        energy=0.5 * m * (yd ** 2 + zd ** 2) + m * g * z,
        name="bean_bag", parameters={"m": m, "g": g, "mu": mu})
