"""Immutable results of the analyses: status, numbers, timings; they speak the system's
own coordinates (`value(q, v)`, `inner_contains(q, v)`). `Result(kind, ...)` is an instance
of the kind's class — `GlobalResult` (30), `RegionResult` (33), `SafetyResult` (34),
`ControlResult` (Alg. 1) — each with its kind's figures as typed properties."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.symbolic import Polynomial

from ..model import ContactSystem
from ..poly import evaluate
from ..conditions import Claim
from ..sos import Solution, Status
from .certify import Verdict
from .common import multiplier_polynomials

__all__ = ["Result", "GlobalResult", "RegionResult", "SafetyResult", "ControlResult"]


@dataclass(frozen=True, eq=False)
class Result:
    """What an analysis established.

    kind:      "global" (30), "region" (33), "safety" (34) or "control" (Alg. 1).
    verified:  solver success AND independent certificate check AND sampled conditions.
    V:         the Lyapunov function, a numeric Polynomial in `system.poly.x`.
    rho, bracket: bisection's verified ρ and [ρ_ok, ρ_fail].
    g_I, g_O:  the inner / outer shapes as Polynomials in x ({g ≤ 1} are G_I, G_O).
    history:   typed records of every solve (`history`: bisection trials, alternation
               and design steps, final certificates, design iterations).
    stats:     SDP sizes, build and solve seconds, solver and its raw status.
    claim:     what the certificate asserts, with every setting that defines it
               (`conditions.Claim`: V, g_O, g_I, the inner form, controller, eps, friction,
               lift, unsafe sets): the independent check rebuilds the conditions from it.
    shape:     the inner shape s with g_I = s/ρ (bisection), from which ρ is re-derived."""
    kind: str
    system: ContactSystem
    verified: bool
    status: Status
    reason: str
    V: Polynomial | None
    stats: dict = field(default_factory=dict)
    verdict: Verdict | None = None
    solution: Solution | None = None
    rho: float | None = None
    bracket: tuple | None = None
    g_I: Polynomial | None = None
    g_O: Polynomial | None = None
    history: tuple = ()
    controller: tuple | None = None
    claim: Claim | None = None
    shape: Polynomial | None = None

    def __new__(cls, kind=None, *args, **kwargs):
        """The class of `kind` when constructed as Result(kind, ...)."""
        if cls is Result:
            cls = _CLASSES.get(kind, Result)
        return super().__new__(cls)

    # ------------------------------------------------------------- settings
    @property
    def eps(self) -> float | None:
        """The positivity margin the certificate is for (the claim's; None without V > 0)."""
        return None if self.claim is None else self.claim.eps

    @property
    def friction(self) -> str | None:
        """How (19) treats friction: "edges" or "indeterminate" (the claim's)."""
        return None if self.claim is None else self.claim.friction

    @property
    def decay(self) -> float | None:
        """The proved decay rate α, V(x(t)) ≤ e^{−αt} V(x(0)) (the claim's; None without)."""
        return None if self.claim is None else self.claim.decay

    @property
    def lift(self) -> bool | None:
        """Whether H⁻¹ is lifted to indeterminates (the claim's)."""
        return None if self.claim is None else self.claim.lift

    def __repr__(self):
        extra = f", rho={self.rho:.4g}" if self.rho is not None else ""
        return (f"Result({self.kind}, {self.system.name}, verified={self.verified}, "
                f"status={self.status.value}{extra})")

    # ---------------------------------------------------------------- states
    def _x(self, q, v=None) -> np.ndarray:
        return self.system.poly.states(*self._coordinates(q, v))

    def _scalar(self, vals, q):
        """One state's value as a Python float or bool, many states' as an array."""
        return vals[0].item() if (isinstance(q, dict) or np.ndim(q) == 1) else vals

    def value(self, q, v=None):
        """V at system coordinates (dicts keyed by Variables, or arrays over all of q, v;
        2-D arrays evaluate many states)."""
        if self.V is None:
            raise ValueError(f"this result has no V (status {self.status.value})")
        return self._scalar(evaluate(self.V, self.system.poly.x, self._x(q, v)), q)

    def admissible(self, q, v=None):
        X = self._x(q, v)
        ok = np.ones(X.shape[0], dtype=bool)
        for phi in self.system.poly.phi:
            ok &= evaluate(phi, self.system.poly.x, X) >= 0
        return self._scalar(ok, q)

    def inner_contains(self, q, v=None):
        """Membership (bool) of the inner set G_I ∩ G_O ∩ A ∩ Ω₁, the paper's volume proxy
        (§IV-B): an ellipsoid the certificate is proved to contain. It lies in C (see
        `certified`) when G_I ∩ G_O ∩ A is connected — so for ellipsoids G_I, G_O and gaps
        φ_i linear in x, as on flat ground. Smaller than C: a state outside G_I may well be
        certified."""
        if self.g_I is None:
            raise ValueError("this result has no inner set g_I (a global result certifies "
                             "every sublevel set of V on A instead)")
        X = self._x(q, v)
        x = self.system.poly.x
        ok = evaluate(self.g_I, x, X) <= 1
        ok &= evaluate(self.V, x, X) < 1
        if self.g_O is not None:
            ok &= evaluate(self.g_O, x, X) <= 1
        for phi in self.system.poly.phi:
            ok &= evaluate(phi, x, X) >= 0
        return self._scalar(ok, q)

    def certified(self, q, v=None):
        """Membership (bool) of what the theorem certifies: for a regional, safety or
        control result the connected component C of Ω₁ ∩ A ∩ G_O containing the rest
        (Theorems 2, 4; `analysis.component`: True when a path to the rest inside it was
        found); for a global result every admissible state (each sublevel set of V on A
        is invariant). Not verified: False everywhere. `inner_contains` is its inner
        ellipsoid G_I; `value(q, v) < 1` alone also admits states of other components
        (past a tipping point)."""
        if not self.verified or self.V is None:
            return self._scalar(np.zeros(self._x(q, v).shape[0], dtype=bool), q)
        if self.kind == "global":
            return self.admissible(q, v)
        from .component import component
        Q, Vel = self._coordinates(q, v)
        return self._scalar(component(self).contains(Q, Vel), q)

    def _coordinates(self, q, v=None):
        """(Q, V) as 2-D arrays over the system's q and v."""
        if isinstance(q, dict) or np.ndim(q) == 1:
            qa, va = self.system.as_state(q, v)
            return qa[None, :], va[None, :]
        Q = np.atleast_2d(np.asarray(q, dtype=float))
        return Q, (np.zeros_like(Q) if v is None else np.atleast_2d(np.asarray(v, float)))

    # ------------------------------------------------------------ certificate
    def multipliers(self, condition: str) -> dict:
        """{constraint label: multiplier polynomial} of one condition's certificate (parity
        blocks of a split multiplier summed; σ₀ under the label "σ₀")."""
        if self.solution is None or not self.solution.has_values:
            raise ValueError("no solved certificate is attached to this result")
        return multiplier_polynomials(self.solution, condition)

    @property
    def failing(self) -> list[str]:
        """Names of the conditions that failed (empty when verified)."""
        if self.verdict is None:
            return list(self.stats.get("failing", []))
        rows = self.verdict.report()
        return [r["condition"] for r in rows
                if not (r.get("sos_passed", True) and r.get("sample_passed", True))]

    def report(self) -> list[dict]:
        return self.verdict.report() if self.verdict else []

    def save(self, path, validation=None) -> str:
        """Write this result as a certificate file (`contactsos.certificate.save`); with its
        `trust.validate(self)` Validation, the file also records the exact certificate
        it found (and the exact V it is for), which `contactsos check` re-proves in ℚ."""
        from ..certificate import save
        return save(self, path, validation)


class GlobalResult(Result):
    """Program (30): every sublevel set of V on A is positively invariant."""


class RegionResult(Result):
    """Program (33): the component of Ω₁ ∩ A at the rest is invariant within G_O."""

    @property
    def trace_GI(self) -> float | None:
        """Trace G_I of an alternation's certificate (the volume proxy's negative)."""
        return self.stats.get("trace_GI")


class SafetyResult(Result):
    """Program (34): no trajectory from G_I ∩ A reaches an unsafe set."""

    @property
    def first_contact(self) -> dict:
        """{unsafe set: the ρ at which {inner < ρ} ∩ A first meets it}."""
        return dict(self.stats.get("first_contact", {}))

    @property
    def energy_rho(self) -> float | None:
        """The ρ that V = E/E* verifies (None without an energy)."""
        return self.stats.get("energy_rho")


class ControlResult(Result):
    """Algorithm 1: a feedback u(x) and the closed loop's regional certificate."""

    @property
    def trace_GI(self) -> float | None:
        return self.stats.get("trace_GI")


_CLASSES = {"global": GlobalResult, "region": RegionResult, "safety": SafetyResult,
            "control": ControlResult}
