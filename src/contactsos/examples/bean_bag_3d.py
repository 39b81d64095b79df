"""The bean bag in three dimensions (§III-D): a point mass on a plane with a friction cone."""

from __future__ import annotations

from pydrake.symbolic import Variable

from ..model import Contact, ContactSystem
from ._params import checked, nonnegative, positive


@checked(m=positive("the mass in kg"), g=positive("gravity in m/s²"),
         mu=nonnegative("the Coulomb friction coefficient"))
def bean_bag_3d(m: float = 1.0, g: float = 9.81, mu: float = 0.5) -> ContactSystem:
    """q = (x, y, z), φ = z, tangents (x, y) (Contact.dim = 2: λ_T ∈ ℝ², conditions (26)–(29),
    by default at the cone's edge circle, `conditions`);
    m ẍ = λ_T,x, m ÿ = λ_T,y, m z̈ = −m g + λ_N.

    Parameters as the planar bean bag's (m = 1 kg, g = 9.81 m/s², μ = 0.5; energy verifies for
    any m, g > 0, μ ≥ 0). x and y are cyclic and ignored: the state is (z, ẋ, ẏ, ż). The
    half-turn (x, y) → (−x, −y) maps the bag to itself (`mirror`)."""
    x, y, z = Variable("x"), Variable("y"), Variable("z")
    xd, yd, zd = Variable("xd"), Variable("yd"), Variable("zd")
    return ContactSystem(
        q=[x, y, z], v=[xd, yd, zd], H=[[m, 0, 0], [0, m, 0], [0, 0, m]], C=[0, 0, m * g],
        contacts=[Contact(phi=z, tangent=[x, y], mu=mu, name="ground")],
        ignore=[x, y], equilibrium={x: 0.0, y: 0.0, z: 0.0}, mirror=[x, y],
        energy=0.5 * m * (xd ** 2 + yd ** 2 + zd ** 2) + m * g * z,
        name="bean_bag_3d", parameters={"m": m, "g": g, "mu": mu})
