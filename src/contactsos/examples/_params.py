"""The examples' shared parameter check: every physical parameter is a finite real number
and lies where the model makes sense (masses, lengths, inertias and g positive, μ ≥ 0, a
spoke half-angle in (0, π/2)...), refused with a ModelError that says what to pass before
any expression is built (a NaN would otherwise surface as Drake's "NaN is detected", a zero
length as a ZeroDivisionError deep inside the model).

    @checked(m=positive("the mass in kg"), mu=nonnegative("the friction coefficient"))
    def bean_bag(m=1.0, g=9.81, mu=0.5): ...

Parameters without a rule must still be finite real numbers (or None where the default is
None)."""

from __future__ import annotations

import functools
import inspect
import math
import numbers
from dataclasses import dataclass

from ..errors import ModelError

__all__ = ["Rule", "positive", "nonnegative", "interval", "finite", "integer", "checked",
           "check_parameters"]


@dataclass(frozen=True)
class Rule:
    """lo < value < hi (or ≤ at a closed end); `what` says what the parameter is."""
    what: str = ""
    lo: float = -math.inf
    hi: float = math.inf
    lo_closed: bool = False
    hi_closed: bool = False
    whole: bool = False          # an integer (3.0 from the command line is accepted)

    def describe(self) -> str:
        if self.whole:
            return f"an integer ≥ {self.lo:g}" if math.isfinite(self.lo) else "an integer"
        if self.lo == 0 and not self.lo_closed and self.hi == math.inf:
            return "a finite number > 0"
        if self.lo == 0 and self.lo_closed and self.hi == math.inf:
            return "a finite number ≥ 0"
        if self.lo == -math.inf and self.hi == math.inf:
            return "a finite number"
        left = "[" if self.lo_closed else "("
        right = "]" if self.hi_closed else ")"
        return f"a number in {left}{_show(self.lo)}, {_show(self.hi)}{right}"

    def admits(self, value: float) -> bool:
        if self.whole and value != int(value):
            return False
        above = value >= self.lo if self.lo_closed else value > self.lo
        below = value <= self.hi if self.hi_closed else value < self.hi
        return above and below


def _show(x: float) -> str:
    for name, val in (("π/2", math.pi / 2), ("π", math.pi), ("2π", 2 * math.pi)):
        if x == val:
            return name
    return f"{x:g}"


def positive(what: str = "") -> Rule:
    return Rule(what, 0.0)


def nonnegative(what: str = "") -> Rule:
    return Rule(what, 0.0, lo_closed=True)


def interval(lo: float, hi: float, what: str = "", lo_closed=False, hi_closed=False) -> Rule:
    return Rule(what, lo, hi, lo_closed, hi_closed)


def finite(what: str = "") -> Rule:
    return Rule(what)


def integer(lo: float = -math.inf, what: str = "") -> Rule:
    return Rule(what, lo, lo_closed=True, whole=True)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_parameters(example: str, values: dict, rules: dict, optional=()) -> dict:
    """ModelError for the first parameter that is not a finite real number or breaks its
    rule; names in `optional` may also be None. Returns the values, integers as int."""
    out = dict(values)
    for name, value in values.items():
        rule = rules.get(name, Rule())
        if value is None and name in optional:
            continue
        about = f" ({rule.what})" if rule.what else ""
        if not _is_real(value) or not math.isfinite(float(value)):
            raise ModelError(f"{example}: parameter {name} = {value!r}{about} must be "
                             f"{rule.describe()}")
        if not rule.admits(float(value)):
            raise ModelError(f"{example}: parameter {name} = {value!r}{about} must be "
                             f"{rule.describe()}")
        if rule.whole:
            out[name] = int(value)
    return out


def checked(**rules):
    """Decorator of an example factory: `check_parameters` on its bound arguments (defaults
    included) before the body runs. The signature is kept (inspect.signature follows
    __wrapped__), so the command line's --param still lists the factory's parameters."""
    def wrap(fn):
        sig = inspect.signature(fn)
        unknown = set(rules) - set(sig.parameters)
        if unknown:
            raise TypeError(f"rules for parameters {sorted(unknown)} that {fn.__name__} lacks")
        optional = {n for n, p in sig.parameters.items() if p.default is None}

        @functools.wraps(fn)
        def factory(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            return fn(**check_parameters(fn.__name__, dict(bound.arguments), rules,
                                         optional))
        return factory
    return wrap
