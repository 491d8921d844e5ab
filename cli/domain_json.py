"""``selfassess check --json``: a domain and a problem as read, the ``selfassess.check/1``
document (docs/reference/json.md)."""

from __future__ import annotations

from typing import Any

from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Action, Domain, Param, Problem, Script, dnf_str

SCHEMA = "selfassess.check/1"


def _params(params: tuple[Param, ...]) -> list[dict[str, str]]:
    return [{"name": p.name, "type": p.type} for p in params]


def _action(a: Action) -> dict[str, Any]:
    return {"name": a.name, "params": _params(a.params),
            "pre": [dnf_str((c,)) for c in a.pre],
            "operating": dnf_str(a.operating) if a.operating != ((),) else None,
            "groups": [{"name": g.name, "literals": [str(lit) for lit in g.literals]}
                       for g in a.groups],
            "failures": [{"name": f.name, "group": f.group,
                          "literals": [str(lit) for lit in f.literals]} for f in a.failures]}


def _script(s: Script) -> dict[str, Any]:
    return {"name": s.name, "params": _params(s.params), "steps": len(s.body),
            "max_steps": s.max_steps}


def check_json(domain: Domain, problem: Problem | None) -> dict[str, Any]:
    """What ``selfassess check`` shows, as data: the same conditions, in the same words."""
    return {"schema": SCHEMA,
            "domain": {"name": domain.name, "path": domain.domain_path,
                       "companion": domain.companion_path,
                       "fingerprint": domain_tag(domain).fingerprint},
            "problem": None if problem is None else {
                "name": problem.name, "path": problem.path, "objects": len(problem.objects)},
            "actions": [_action(a) for a in domain.actions.values()],
            "scripts": [_script(s) for s in domain.scripts.values()]}
