"""Taylor-expanded contact systems (paper §III-E, §V-D).

"While Taylor approximation of the preceding conditions can always be used ..." (§III-E): a
model whose terms are not polynomial after the sin/cos substitution, or whose polynomial form
is too large, can be replaced by its Taylor expansion about the rest. `taylor_system` builds
that replacement as an ordinary `ContactSystem`, so everything downstream (conditions,
certificates, simulation) treats it as a model in its own right.

What is expanded, about (q₀, v = 0), to total degree `order` in (q − q₀, v):
  H, C, B;  each gap φ_i and tangential coordinate (J_i, J_f,i are their exact derivatives,
  so J_i v = d/dt φ_i still holds for the expanded geometry);  the energy.
The shapes (inner/outer) are expanded to second order: they are quadratic approximations.

The remainder is *not* bounded: a certificate of the expanded model is a certificate of the
expanded model only. Judge it against the exact model (simulate it from inside the verified
region, or certify the exact model where that is affordable).
"""

from __future__ import annotations

import numpy as np
from pydrake.symbolic import Expression, TaylorExpand, Variable

from .errors import ModelError
from .model import Contact, ContactSystem
from .poly import as_expression

__all__ = ["taylor_expand", "taylor_about_rest", "taylor_system"]


def taylor_expand(expr, about: dict, order: int) -> Expression:
    """The Taylor polynomial of `expr` about `about` ({Variable: value}) to total degree
    `order` in the deviations; variables not in `about` are treated as parameters."""
    if not isinstance(order, int) or order < 1:
        raise ModelError(f"a Taylor expansion needs an integer order ≥ 1, got {order!r}")
    return TaylorExpand(as_expression(expr), {k: float(v) for k, v in about.items()}, order)


def _rest(system: ContactSystem) -> dict[Variable, float]:
    point = {x: float(val) for x, val in zip(system.q, system.q0)}
    point.update({x: 0.0 for x in system.v})
    return point


def taylor_about_rest(system: ContactSystem, expr, order: int) -> Expression:
    """`expr` (in the system's q, v) expanded about the rest (q₀, v = 0) to degree `order`."""
    return taylor_expand(expr, _rest(system), order)


def taylor_system(system: ContactSystem, order: int = 3,
                  name: str | None = None) -> ContactSystem:
    """`system` with every term replaced by its Taylor polynomial about the rest (module
    docstring). Angles become ordinary coordinates (no sin/cos substitution is needed);
    ignored coordinates stay ignored, and so does a declared mirror (an expansion about a
    mirror-symmetric rest is mirror-symmetric). `parameters["taylor_order"]` records the
    order; the name defaults to the system's with a `_taylor{order}` suffix."""
    point = _rest(system)

    def expand(arr, k=order):
        return np.vectorize(lambda e: taylor_expand(e, point, k), otypes=[object])(
            np.asarray(arr, dtype=object))

    contacts = []
    for c in system.contacts:
        if c.J is not None or c.J_f is not None:
            raise ModelError(f"contact {c.name!r} gives explicit J / J_f; taylor_system "
                             "expands φ and the tangent and differentiates them, so give "
                             "`phi=` and `tangent=` instead")
        tangent = None if c.tangent is None else list(expand(np.atleast_1d(
            np.asarray(c.tangent, dtype=object))))
        contacts.append(Contact(phi=taylor_expand(c.phi, point, order), tangent=tangent,
                                mu=c.mu, name=c.name))
    shapes = {key: taylor_expand(val, point, 2) for key, val in system.shapes.items()}
    return ContactSystem(
        system.q, system.v, expand(system.H), expand(system.C), contacts,
        B=expand(system.B) if system.u else None, u=system.u or None,
        ignore=system.ignore, equilibrium=system.q0, mirror=system.mirror,
        energy=None if system.energy is None else taylor_expand(system.energy, point, order),
        name=name or f"{system.name}_taylor{order}",
        parameters=dict(system.parameters, taylor_order=order), shapes=shapes)
