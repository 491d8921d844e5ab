"""The documented bounds on what an input may ask for (docs/reference/semantics.md, "Limits").

Each bound is checked before any heavy work (when a file is read, when the options are
parsed), so that an input beyond it is one line naming the value, the bound and how to
raise it, rather than a hang, a crash or an out-of-memory. The bounds that only cost time
and memory can be raised through an environment variable (``SELFASSESS_MAX_RUNS`` and so
on); those set by Python's stack (nesting depths) cannot.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from selfassess.domains.errors import Position, SelfAssessError


@dataclass(frozen=True)
class Limit:
    """A bound, its default and the environment variable that overrides it (None: fixed)."""

    name: str
    default: int
    env: str | None

    def value(self) -> int:
        """The bound in force: the environment's, when set, else the default."""
        if self.env is None:
            return self.default
        text = os.environ.get(self.env, "").strip()
        if not text:
            return self.default
        if not text.isdigit() or int(text) < 1:
            raise SelfAssessError(f"${self.env} must be a whole number of at least 1, "
                                  f"found {text!r}")
        return int(text)

    def how(self) -> str:
        """How to raise it, for an error message."""
        if self.env is None:
            return "a fixed bound of selfassess"
        return f"set ${self.env} to raise it"


class LimitError(SelfAssessError):
    """An input asks for more than a documented bound allows."""

    exit_code = 4


# Disjuncts of one formula's DNF (the product of its disjunctions' sizes).
DISJUNCTS = Limit("disjuncts", 1024, "SELFASSESS_MAX_DISJUNCTS")
# Lists nested in one domain, companion or problem file: every reader walks them
# recursively, unified-planning's PDDL reader (pyparsing) deepest, out of stack beyond 60.
NESTING = Limit("nesting", 40, None)
# A script's :max-depth: each nested call is a few frames of each engine's Python stack.
SCRIPT_DEPTH = Limit(":max-depth", 100, None)
# A script's :max-steps: a GOTO loop that never exits runs that many entries in every pass
# of every engine (an assessment makes 101 passes with its posterior draws).
SCRIPT_STEPS = Limit(":max-steps", 10_000, "SELFASSESS_MAX_STEPS")
# Monte-Carlo runs of one assessment: each run's outcome, duration and location are kept.
RUNS = Limit("runs", 10_000_000, "SELFASSESS_MAX_RUNS")


def check(limit: Limit, value: int, what: str, where: Position | None = None) -> None:
    """Refuse ``value`` beyond ``limit`` (at ``where``); ``what`` names what was asked
    for."""
    bound = limit.value()
    if value > bound:
        raise LimitError(f"{what} is {value:,}, beyond the limit of {bound:,} "
                         f"({limit.how()})", where)
