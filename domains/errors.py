"""The one exception tree of selfassess.

Every error a user can cause derives from :class:`SelfAssessError`; the CLI turns each into a
single ``file:line:col: message`` line and exit status 2. Library errors (unified-planning's,
sqlite3's, json's) are caught at the boundary and re-raised as one of these, with the file name
that the library lost.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Position:
    """A place in a text file, 1-based, as editors count."""

    path: str
    line: int
    col: int

    def __str__(self) -> str:
        return f"{self.path}:{self.line}:{self.col}"


class SelfAssessError(Exception):
    """Base of every error a user of selfassess can act on."""

    def __init__(self, message: str, position: Position | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.position = position

    def __str__(self) -> str:
        if self.position is None:
            return self.message
        return f"{self.position}: {self.message}"


class DomainError(SelfAssessError):
    """A domain, companion or problem file is malformed or inconsistent."""


class TaskError(SelfAssessError):
    """A task or plan does not fit the domain (unknown action, wrong arity, bad object)."""


class ExperienceError(SelfAssessError):
    """An experience record or store is unusable (bad field, bad database, bad version)."""


class PlanningError(SelfAssessError):
    """A planner could not be used or gave no plan (not installed, unsolvable, timed out)."""


class ModelError(SelfAssessError):
    """The learned model cannot answer (no data and no prior to back off to)."""


def choices(names: object) -> str:
    """List valid names for an error message, sorted, or say there are none."""
    items = sorted(str(n) for n in names)  # type: ignore[attr-defined]
    return ", ".join(items) if items else "(none)"


class OutputError(SelfAssessError):
    """An output file or directory cannot be written (missing directory, no permission)."""
