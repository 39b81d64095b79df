"""A model in a certificate file: the polynomial form the conditions are built from, so that
a file re-checks, reports and simulates on its own — a reviewer needs neither the author's
code nor this package's examples.

Recorded (`model_to_json`): the names of q, v, u, the rest q₀, which coordinates are
angles, ignored or mirrored; and over the analysis state x (x̃ = q − q₀ for a translation,
s = sin(θ − θ₀), w = 1 − cos(θ − θ₀) for an angle, v): H, C, B, the energy, and per contact
its name, μ, φ, J and J_f. `model_from_json` turns each polynomial back into an expression
in q, v (x̃ ↦ q − q₀, s ↦ sin(θ − θ₀), w ↦ 1 − cos(θ − θ₀)), builds the ContactSystem and
refuses it unless its own polynomial form is the recorded one term by term: what is
checked is exactly what was written."""

from __future__ import annotations

import hashlib
import json

import numpy as np
from pydrake.symbolic import Expression, Variable, cos, sin

from .errors import CertificateError, ContactSOSError
from .jsonpoly import finite, polynomial_from_json, polynomial_to_json
from .model import Contact, ContactSystem

__all__ = ["MODEL_FORMAT", "model_to_json", "model_from_json", "model_digest"]

MODEL_FORMAT = "contactsos-model/1"


def model_to_json(system: ContactSystem) -> dict:
    """The model's polynomial form (module docstring) as a JSON-ready mapping."""
    pm = system.poly
    names = lambda vs: [v.get_name() for v in vs]
    poly = polynomial_to_json
    return {
        "format": MODEL_FORMAT, "name": system.name,
        "parameters": {k: float(v) for k, v in system.parameters.items()
                       if isinstance(v, (int, float)) and not isinstance(v, bool)},
        "q": names(system.q), "v": names(system.v), "u": names(system.u),
        "rest": [float(x) for x in system.q0],
        "angles": names(system.angles), "ignore": names(system.ignore),
        "mirror": names(system.mirror), "state": names(pm.x),
        "H": [[poly(h) for h in row] for row in pm.H],
        "C": [poly(c) for c in pm.C],
        "B": [[poly(b) for b in row] for row in pm.B],
        "energy": poly(pm.energy) if system.energy is not None else None,
        "contacts": [{"name": name, "mu": float(c.mu), "phi": poly(phi),
                      "J": [poly(j) for j in J], "J_f": [[poly(e) for e in row] for row in Jf]}
                     for c, name, phi, J, Jf in zip(system.contacts, system.contact_names,
                                                    pm.phi, pm.J, pm.J_f)],
    }


def model_digest(model: dict) -> str:
    """The sha256 of a model's canonical JSON: the model's identity in a file."""
    return hashlib.sha256(json.dumps(model, sort_keys=True, ensure_ascii=False,
                                     separators=(",", ":")).encode()).hexdigest()


def _names(data, key, what) -> list:
    items = data.get(key)
    if not isinstance(items, list) or not all(isinstance(n, str) and n for n in items):
        raise CertificateError(f"the embedded model's {key!r} must be a list of names "
                               f"({what})")
    return items


def _subset(data, key, by_name) -> list:
    names = _names(data, key, "coordinates of q")
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise CertificateError(f"the embedded model's {key!r} names {unknown}, not in q")
    return [by_name[n] for n in names]


class _Reader:
    """Rebuilds expressions in q, v from polynomials over the recorded state."""

    def __init__(self, data):
        if not isinstance(data, dict) or data.get("format") != MODEL_FORMAT:
            raise CertificateError(f"the embedded model must have format {MODEL_FORMAT!r}")
        self.data = data
        self.q = [Variable(n) for n in _names(data, "q", "configuration")]
        self.v = [Variable(n) for n in _names(data, "v", "velocities")]
        self.u = [Variable(n) for n in _names(data, "u", "inputs")]
        if not self.q or len(self.v) != len(self.q):
            raise CertificateError("the embedded model needs as many velocities as "
                                   "coordinates, at least one")
        rest = data.get("rest")
        if not isinstance(rest, list) or len(rest) != len(self.q):
            raise CertificateError(f"the embedded model's rest must hold {len(self.q)} numbers")
        self.q0 = [finite(r, "a coordinate of the rest") for r in rest]
        by_name = {x.get_name(): x for x in self.q}
        self.angles = _subset(data, "angles", by_name)
        self.ignore = _subset(data, "ignore", by_name)
        self.mirror = _subset(data, "mirror", by_name)
        self.state, self.back = self._state()

    def _state(self):
        """The analysis state's Variables (named as `PolynomialModel` names them) and the
        expression each stands for in q."""
        angle_ids = {a.get_id() for a in self.angles}
        ignored = {a.get_id() for a in self.ignore}
        state, back = [], {}
        for qi, q0 in zip(self.q, self.q0):
            d = qi - q0 if q0 else Expression(qi)
            if qi.get_id() in ignored:
                continue
            if qi.get_id() in angle_ids:
                s, w = Variable(f"s_{qi.get_name()}"), Variable(f"w_{qi.get_name()}")
                state += [s, w]
                back[s] = sin(d)
                back[w] = 1 - cos(d)
            else:
                t = Variable(f"{qi.get_name()}~")
                state.append(t)
                back[t] = d
        state += self.v
        recorded = _names(self.data, "state", "the analysis state")
        if [x.get_name() for x in state] != recorded:
            raise CertificateError(f"the embedded model's state {recorded} is not the one its "
                                   f"coordinates define, {[x.get_name() for x in state]}")
        return state, back

    def expr(self, terms, what) -> Expression:
        return polynomial_from_json(terms, self.state, what).ToExpression().Substitute(
            self.back)

    def matrix(self, key, rows, cols) -> np.ndarray:
        M = self.data.get(key)
        if not isinstance(M, list) or len(M) != rows or not all(
                isinstance(r, list) and len(r) == cols for r in M):
            raise CertificateError(f"the embedded model's {key} must be {rows}×{cols}")
        return np.array([[self.expr(e, f"{key}[{i}][{j}]") for j, e in enumerate(r)]
                         for i, r in enumerate(M)], dtype=object).reshape(rows, cols)

    def contact(self, k, c) -> Contact:
        if not isinstance(c, dict) or not isinstance(c.get("name"), str):
            raise CertificateError(f"the embedded model's contact {k} must be a mapping with "
                                   "a name")
        name, n = c["name"], len(self.q)
        J = c.get("J")
        Jf = c.get("J_f")
        if not isinstance(J, list) or len(J) != n or not isinstance(Jf, list) or not all(
                isinstance(r, list) and len(r) == n for r in Jf):
            raise CertificateError(f"contact {name!r}: J must hold {n} entries, J_f rows of {n}")
        return Contact(phi=self.expr(c.get("phi"), f"φ of {name}"),
                       mu=finite(c.get("mu"), f"μ of {name}"), name=name,
                       J=[self.expr(e, f"J of {name}") for e in J],
                       J_f=[[self.expr(e, f"J_f of {name}") for e in r] for r in Jf] or None)


def model_from_json(data) -> ContactSystem:
    """The ContactSystem a recorded model describes; CertificateError when the record is
    malformed or does not rebuild to exactly its own polynomial form."""
    r = _Reader(data)
    n, k = len(r.q), len(r.u)
    contacts = data.get("contacts")
    if not isinstance(contacts, list):
        raise CertificateError("the embedded model's contacts must be a list")
    params = data.get("parameters")
    if not isinstance(params, dict):
        raise CertificateError("the embedded model's parameters must be a mapping")
    C = data.get("C")
    if not isinstance(C, list) or len(C) != n:
        raise CertificateError(f"the embedded model's C must hold {n} entries")
    energy = data.get("energy")
    try:
        system = ContactSystem(
            r.q, r.v, r.matrix("H", n, n), [r.expr(c, f"C[{i}]") for i, c in enumerate(C)],
            [r.contact(i, c) for i, c in enumerate(contacts)],
            B=r.matrix("B", n, k) if k else None, u=r.u or None, angles=r.angles,
            ignore=r.ignore, equilibrium=dict(zip(r.q, r.q0)),
            energy=None if energy is None else r.expr(energy, "the energy"),
            name=str(data.get("name", "model")), mirror=r.mirror,
            parameters={p: finite(val, f"parameter {p!r}") for p, val in params.items()})
    except CertificateError:
        raise
    except ContactSOSError as exc:
        raise CertificateError(f"the embedded model builds no valid system: {exc}") from None
    if model_digest(model_to_json(system)) != model_digest(data):
        raise CertificateError("the embedded model does not rebuild to its own polynomial "
                               "form (edited, or written by another version)")
    return system

