"""Systems a user would build for themselves, none of them an example of the package: a
planar box resting on two corners (with or without a declared energy) and a pendulum
pushed by a force that is not a gradient. Built from `contactsos` alone."""

from pydrake.symbolic import Variable, cos, sin

from contactsos import Contact, ContactSystem


def planar_box(m=1.0, w=0.4, h=0.6, g=9.81, mu=0.5, energy=True):
    """A w × h box (centre of mass at its centre) standing on its two bottom corners:
    q = (x, z, θ), x cyclic. It tips over a corner at E* = m g (√(w² + h²) − h)/2."""
    inertia = m * (w * w + h * h) / 12
    x, z, th = Variable("x"), Variable("z"), Variable("theta")
    xd, zd, thd = Variable("xd"), Variable("zd"), Variable("thetad")
    c, s = cos(th), sin(th)
    corners = [
        Contact(phi=z + s * bx - c * h / 2, tangent=x + c * bx + s * h / 2, mu=mu, name=name)
        for name, bx in (("right", w / 2), ("left", -w / 2))
    ]
    kinetic = 0.5 * m * (xd**2 + zd**2) + 0.5 * inertia * thd**2
    return ContactSystem(
        q=[x, z, th],
        v=[xd, zd, thd],
        H=[[m, 0, 0], [0, m, 0], [0, 0, inertia]],
        C=[0, m * g, 0],
        contacts=corners,
        angles=[th],
        ignore=[x],
        equilibrium={x: 0.0, z: h / 2, th: 0.0},
        mirror=[x, th],
        energy=kinetic + m * g * z if energy else None,
        name="box",
    )


def swirled_mass(curl=1.0):
    """A point mass on the floor pushed by the force (0, m g) + curl·(z, −y): C(q, 0) is not
    a gradient when curl ≠ 0, so it has no potential energy."""
    y, z = Variable("y"), Variable("z")
    yd, zd = Variable("yd"), Variable("zd")
    return ContactSystem(
        q=[y, z],
        v=[yd, zd],
        H=[[1.0, 0], [0, 1.0]],
        C=[curl * z, 9.81 - curl * y],
        contacts=[Contact(phi=z, tangent=y, mu=0.5, name="floor")],
        equilibrium={y: 0.0, z: 0.0},
        name="swirl",
    )
