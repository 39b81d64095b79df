"""Why a condition needs no certificate of its own: the cases `sos.program.presolve` and the
mirror reduction decide, typed, so that code tests the case and messages print the text."""

from __future__ import annotations

import enum
from dataclasses import dataclass

__all__ = ["Case", "Trivial", "is_empty_set"]


class Case(enum.Enum):
    EMPTY = "the set is empty"  # a constant constraint fails: nothing to prove
    ZERO = "p is identically zero"
    NONNEGATIVE = "p is a nonnegative constant"
    MIRROR = "the mirror image of a proved condition"


@dataclass(frozen=True)
class Trivial:
    """A trivial condition's case; `detail`: the failing constraint (EMPTY) or the proved
    condition (MIRROR)."""

    case: Case
    detail: str = ""

    def __str__(self) -> str:
        if self.case is Case.MIRROR:
            return f"the mirror image of {self.detail!r}, which is proved"
        return f"{self.case.value} ({self.detail})" if self.detail else self.case.value


def is_empty_set(trivial: Trivial | None) -> bool:
    """Whether the condition's set is empty (nothing to sample)."""
    return trivial is not None and trivial.case is Case.EMPTY
