"""Typed history records of the analyses: a bisection trial, a solve of an alternation or a
design step, a final certificate, a completed design iteration. `Result.history` holds
them in order; `as_dict` writes one to JSON (certificate files, checkpoints) and
`from_dict` reads it back."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

__all__ = ["BisectionTrial", "SolveStep", "FinalStep", "DesignIteration", "from_dict"]


class _Record:
    def as_dict(self) -> dict:
        """The record as JSON-ready fields (unset optional fields left out)."""
        fields = dataclasses.asdict(self)  # type: ignore[call-overload]  # subclasses are dataclasses
        return {k: v for k, v in fields.items() if v is not None}


@dataclass(frozen=True)
class BisectionTrial(_Record):
    """One trial ρ of `regional.bisect_rho`."""
    step: int
    rho: float
    status: str
    verified: bool
    solve_seconds: float
    reason: str = ""


@dataclass
class SolveStep(_Record):
    """One solve of an alternation's half-step or INITIALIZE (`bilinear`): its status and
    independent check; once judged, its Trace G_I and whether it was accepted (why not)."""
    step: str
    status: str
    checked: bool
    solve_seconds: float
    largest_block: int
    iteration: int | None = None
    build_seconds: float | None = None
    psd_blocks: int | None = None
    variables: int | None = None
    trace_GI: float | None = None
    accepted: bool | None = None
    why: str | None = None
    rho0: float | None = None
    gamma: float | None = None


@dataclass(frozen=True)
class FinalStep(_Record):
    """The final certificate program of an accepted iterate (every multiplier free)."""
    step: str
    status: str
    verified: bool
    solve_seconds: float
    trace_GI: float
    attempts: list = field(default_factory=list)
    iterate: str | None = None


@dataclass(frozen=True)
class DesignIteration(_Record):
    """A completed iteration of Algorithm 1: γ, the Trace G_I reached, its relative gain."""
    iteration: int
    gamma: float
    trace_GI: float
    gain: float
    seconds: float
    step: str = "iteration"


def from_dict(d: dict):
    """The record a dict written by `as_dict` holds (a checkpoint's history)."""
    if d.get("step") == "iteration":
        return DesignIteration(**d)
    if "rho" in d and "verified" in d:
        return BisectionTrial(**d)
    if "verified" in d:
        return FinalStep(**d)
    return SolveStep(**d)
