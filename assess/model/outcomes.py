"""Outcomes: which success groups and failure modes a post-state shows (which pre-condition
disjuncts held: :mod:`selfassess.domains.ground`)."""

from __future__ import annotations

from dataclasses import dataclass

from selfassess.domains.ground import ground_forms
from selfassess.domains.model import (
    Action,
    Atom,
    conj_holds,
)


@dataclass(frozen=True)
class Classified:
    """What an observation says happened: each group's result and the failure mode seen."""

    groups_ok: tuple[bool, ...]
    modes: tuple[str | None, ...]


def outcome_label(ok: tuple[bool, ...], modes: tuple[str | None, ...],
                  names: tuple[str, ...]) -> str:
    """The outcome durations are kept for: ``success`` when every group succeeded, else the
    failure mode of the first failed group, or ``GROUP-failed`` where no mode was seen."""
    for g_ok, mode, name in zip(ok, modes, names, strict=True):
        if not g_ok:
            return mode or ("failed" if name == "success" else f"{name}-failed")
    return "success"


def classify(action: Action, args: tuple[str, ...], after: frozenset[Atom]) -> Classified:
    """Read each group's success and the failure mode off the state after the action."""
    forms = ground_forms(action, args)
    ok: list[bool] = []
    modes: list[str | None] = []
    for lits, failures in zip(forms.groups, forms.failures, strict=True):
        good = conj_holds(lits, after)
        ok.append(good)
        mode = None
        if not good:
            for name, flits in failures:
                if conj_holds(flits, after):
                    mode = name
                    break
        modes.append(mode)
    return Classified(tuple(ok), tuple(modes))
