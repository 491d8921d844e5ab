"""A ground action's formulas as learning and planning read states with them: its
pre-condition's disjuncts Π_i, its success groups and their failure modes, ground once per
ground action; and which disjuncts hold in a state (the Π set an estimate is conditioned
on, docs/reference/semantics.md)."""

from __future__ import annotations

from dataclasses import dataclass

from selfassess.domains.model import Action, Atom, Conj, binding_of, conj_holds, ground_conj


@dataclass(frozen=True)
class GroundForms:
    """The ground formulas of one ground action that learning reads observations with: its
    pre-condition's disjuncts, each success group's literals and each group's failure
    modes."""

    pre: tuple[Conj, ...]
    groups: tuple[Conj, ...]
    failures: tuple[tuple[tuple[str, Conj], ...], ...]


# Ground once per ground action, not once per observation: thousands of observations share
# a few dozen ground actions. Keyed by the action object's identity, which the entry keeps
# alive (so the identity cannot be reused while the entry stands).
_FORMS: dict[tuple[int, tuple[str, ...]], tuple[Action, GroundForms]] = {}


def ground_forms(action: Action, args: tuple[str, ...]) -> GroundForms:
    """The ground formulas of ``action(args)``, made once and kept."""
    k = (id(action), args)
    hit = _FORMS.get(k)
    if hit is not None and hit[0] is action:
        return hit[1]
    if len(_FORMS) >= 4096:
        _FORMS.clear()
    b = binding_of(action.params, args)
    forms = GroundForms(tuple(ground_conj(c, b) for c in action.pre),
                   tuple(ground_conj(g.literals, b) for g in action.groups),
                   tuple(tuple((f.name, ground_conj(f.literals, b))
                               for f in action.failures_of(g.name)) for g in action.groups))
    _FORMS[k] = (action, forms)
    return forms


def pre_set(action: Action, args: tuple[str, ...], state: frozenset[Atom]) -> frozenset[int]:
    """Indices of the pre-condition disjuncts Π_i that hold in ``state``."""
    pre = ground_forms(action, args).pre
    return frozenset(i for i, c in enumerate(pre) if conj_holds(c, state))


def pre_set_text(action: Action, piset: frozenset[int]) -> str:
    """``Π_1`` or ``Π_1+Π_2``: which disjuncts held (1-based, as in the paper)."""
    if len(action.pre) <= 1:
        return "Π"
    return "+".join(f"Π_{i + 1}" for i in sorted(piset)) or "none"
