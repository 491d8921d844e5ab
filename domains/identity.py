"""Which domain an experience record belongs to.

A record is learned from only by the domain it was recorded for: the same action name in
another domain may mean something else entirely. A domain is identified by its name and a
*fingerprint* of what the learner reads of it: the primitive actions' names and parameter
types, and the predicates their conditions mention (Π, Ω, every Σ group, every Φ mode).
Editing a prior, a comment, a script or a failure mode's name keeps the fingerprint, since the
records are re-read through the domain as it is now; adding a predicate to a pre-condition
changes it, since the recorded before-states never looked at that predicate.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Iterable
from dataclasses import dataclass

from selfassess.domains.model import Action, Conj, Dnf, Domain

FINGERPRINT_LENGTH = 16


@dataclass(frozen=True, order=True)
class DomainTag:
    """A domain's identity as an experience record keeps it."""

    name: str
    fingerprint: str

    def __str__(self) -> str:
        return f"{self.name} ({self.fingerprint})"

    def to_json(self) -> dict[str, str]:
        """``{"name": ..., "fingerprint": ...}``, the record's ``domain`` field."""
        return {"name": self.name, "fingerprint": self.fingerprint}


def _predicates(formulas: Iterable[Conj]) -> list[str]:
    return sorted({lit.atom.pred for conj in formulas for lit in conj})


def _dnf_predicates(dnf: Dnf) -> list[str]:
    return _predicates(dnf)


def _action_shape(action: Action) -> list[object]:
    return [action.name, [p.type for p in action.params],
            _dnf_predicates(action.pre), _dnf_predicates(action.operating),
            _predicates(g.literals for g in action.groups),
            _predicates(f.literals for f in action.failures)]


def fingerprint(domain: Domain) -> str:
    """A short hash of what the learner reads of ``domain`` (see the module's docstring)."""
    shape = [_action_shape(domain.actions[name]) for name in sorted(domain.actions)]
    body = json.dumps(shape, separators=(",", ":"))
    return hashlib.sha256(body.encode()).hexdigest()[:FINGERPRINT_LENGTH]


def domain_tag(domain: Domain) -> DomainTag:
    """The identity records of ``domain`` are stored under."""
    return DomainTag(domain.name, fingerprint(domain))
