"""Boxes built from model files through `from_multibody` (issue 20): a planar box on two
corners (`models/planar_box.urdf`) and a 3D box on four (`models/box_3d.sdf`)."""

from __future__ import annotations

import os

from ..model import ContactSystem
from ..multibody import from_multibody
from ._params import checked, nonnegative

MODELS = os.path.join(os.path.dirname(__file__), "models")


@checked(mu=nonnegative("the Coulomb friction coefficient"))
def planar_box(mu: float = 0.5) -> ContactSystem:
    """The 0.4 × 0.6 m, 1 kg box of `models/planar_box.urdf` standing on its two bottom
    corners: q = (x, z, θ), x cyclic; it tips over a corner at E* = m g (√(w² + h²) − h)/2
    = 0.594 J above the rest. μ = 0.5 (wood on a floor). No shapes are declared: they are
    derived from the energy (`analysis.shapes.default_shapes`). The reflection (x, θ) →
    −(x, θ) swaps the corners."""
    corners = {name: ("box", (sign * 0.2, 0.0, -0.3))
               for name, sign in (("right", 1.0), ("left", -1.0))}
    return from_multibody(os.path.join(MODELS, "planar_box.urdf"), corners, mu=mu,
                          mirror=["x", "theta"], parameters={"mu": mu})


@checked(mu=nonnegative("the Coulomb friction coefficient"))
def box_3d(mu: float = 0.5) -> ContactSystem:
    """The 0.4 × 0.3 × 0.2 m, 1 kg box of `models/box_3d.sdf` resting on its four bottom
    corners: q = (x, y, z, ψ, θ, φ) (yaw, pitch, roll), x and y cyclic: 12 states. Yaw is
    kept: the friction directions turn with it (see `stool`). Each corner is a 3D contact.
    The reflection (y, φ) → −(y, φ) maps the box to itself (a second plane, (x, θ), too)."""
    corners = {f"corner{i}": ("box", (sx * 0.2, sy * 0.15, -0.1))
               for i, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1)))}
    return from_multibody(os.path.join(MODELS, "box_3d.sdf"), corners, mu=mu,
                          mirror=["y", "roll"], parameters={"mu": mu})
