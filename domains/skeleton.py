"""A first companion file for a domain that has none: what ``selfassess init`` writes.

A robot with no experience of a domain cannot be assessed on it: every estimate needs data
or a declared prior. The skeleton gives every primitive action one success group (its PDDL
effect) and a prior marked as a placeholder, with comments saying what to fill in, so the
domain can be assessed at once and improved as the robot records executions.
"""

from __future__ import annotations

from selfassess.domains.model import Action, Domain, Literal

PLACEHOLDER = "PLACEHOLDER"
# What the placeholder prior says: a coin flip worth two observations, so that the first real
# executions outweigh it at once, and a duration nobody should mistake for a measurement.
PLACEHOLDER_SUCCESS = 0.5
PLACEHOLDER_WEIGHT = 2
PLACEHOLDER_DURATION = (10.0, 5.0)


def _literal(lit: Literal) -> str:
    atom = f"({' '.join((lit.atom.pred, *lit.atom.args))})"
    return atom if lit.positive else f"(not {atom})"


def _action(action: Action) -> list[str]:
    params = " ".join(f"{p.name} - {p.type}" for p in action.params)
    effects = " ".join(_literal(lit) for lit in action.effects)
    mean, std = PLACEHOLDER_DURATION
    return [
        f"  (:action {action.name}",
        f"    ; parameters: ({params})" if params else "    ; no parameters",
        "    ; Σ: the PDDL effect as one success group; split it into groups that succeed",
        "    ; or fail independently, e.g. :groups ((grasp ...) (lift ...)).",
        f"    :groups ((success {effects}))" if effects else
        "    ; (no effect literals: the action succeeds when it runs)",
        "    ; Φ: name the ways it fails, the literals that hold after each, e.g.",
        "    ; :failures ((dropped (dropped ?o)))",
        f"    ; {PLACEHOLDER}: replace this prior with what you expect of your robot, or",
        "    ; record executions of the action (selfassess experience import), which",
        f"    ; outweigh it after a few runs. Success {PLACEHOLDER_SUCCESS} worth "
        f"{PLACEHOLDER_WEIGHT} observations, {mean:g} ± {std:g} s.",
        f"    :prior (:success {PLACEHOLDER_SUCCESS} :weight {PLACEHOLDER_WEIGHT} "
        f":duration ({mean:g} {std:g})))",
    ]


def companion_skeleton(domain: Domain, domain_file: str) -> str:
    """The text of a companion file for ``domain`` (read from ``domain_file``): every
    primitive action with its effect as one success group and a placeholder prior."""
    lines = [
        f";; Companion of {domain_file}, written by 'selfassess init': what PDDL has no",
        ";; place for (docs/guides/companion.md). Every action below has a prior marked",
        f";; {PLACEHOLDER}: the assessment uses it wherever the robot has no experience,",
        ";; and says so in its report ('backed off to the prior declared in the domain').",
        f"(define (assessment {domain.name})",
        f"  (:domain {domain.name})",
        "  ; (:problem problems/p01.pddl)  ; the problem used when a command names none",
    ]
    for name in sorted(domain.actions):
        lines.extend(_action(domain.actions[name]))
    lines.append(")")
    return "\n".join(lines) + "\n"
