"""Polynomials as JSON: a list of [monomial, coefficient] pairs, each monomial a mapping
variable name → power, floats written with repr (an exact round trip). Reading is strict:
a name that is not one of the given variables, a power that is not an integer in
[0, MAX_DEGREE] or a coefficient that is not finite raises a CertificateError naming it."""

from __future__ import annotations

import math

from pydrake.symbolic import Expression, Monomial, Polynomial

from .errors import CertificateError

__all__ = ["polynomial_to_json", "polynomial_from_json", "monomial_to_json",
           "monomial_from_json", "term_list",
           "finite", "MAX_DEGREE"]

MAX_DEGREE = 32                         # of a recorded monomial (per variable and in all)


def polynomial_to_json(p: Polynomial | None):
    if p is None:
        return None
    terms = []
    for mono, coeff in p.monomial_to_coefficient_map().items():
        terms.append([monomial_to_json(mono), float(coeff.Evaluate())])
    terms.sort(key=lambda t: (sum(t[0].values()), sorted(t[0].items())))
    return terms


def monomial_to_json(mono: Monomial) -> dict:
    return {v.get_name(): int(k) for v, k in mono.get_powers().items()}


def monomial_from_json(powers, by_name: dict, what: str = "a monomial") -> Monomial:
    if not isinstance(powers, dict):
        raise CertificateError(f"{what}: a monomial must be a mapping variable → power, got "
                               f"{powers!r}")
    out = {}
    for name, k in powers.items():
        if name not in by_name:
            raise CertificateError(f"{what} names a variable {name!r} that the system's "
                                   f"state {sorted(by_name)} does not have")
        if not (isinstance(k, int) and not isinstance(k, bool) and 0 <= k <= MAX_DEGREE):
            raise CertificateError(f"{what}: the power of {name!r} must be an integer in "
                                   f"[0, {MAX_DEGREE}], got {str(k)[:20]!r}")
        if k:
            out[by_name[name]] = k
    if sum(out.values()) > MAX_DEGREE:
        raise CertificateError(f"{what}: a monomial of degree {sum(out.values())} > "
                               f"{MAX_DEGREE}")
    return Monomial(out) if out else Monomial()


def is_finite_number(value) -> bool:
    """An int or float (not a bool) that is finite as a float — an int too large for one
    is not."""
    try:
        return (isinstance(value, (int, float)) and not isinstance(value, bool)
                and math.isfinite(float(value)))
    except OverflowError:
        return False


def finite(value, what: str) -> float:
    """A JSON number that is finite as a float (CertificateError otherwise)."""
    if not is_finite_number(value):
        raise CertificateError(f"{what} must be a finite number, got {str(value)[:40]!r}")
    return float(value)


def term_list(terms, what: str) -> list:
    if not isinstance(terms, list) or not all(isinstance(t, list) and len(t) == 2
                                              for t in terms):
        raise CertificateError(f"{what} must be a list of [monomial, coefficient] pairs")
    return terms


def polynomial_from_json(terms, variables, what: str = "a polynomial") -> Polynomial:
    """Strict: every monomial over `variables` (by name), every coefficient finite."""
    by_name = {v.get_name(): v for v in variables}
    out = Polynomial()
    for powers, coeff in term_list(terms, what):
        mono = monomial_from_json(powers, by_name, what)
        out += Polynomial({mono: Expression(finite(coeff, f"a coefficient of {what}"))})
    return out
