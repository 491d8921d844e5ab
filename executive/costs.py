"""Risk-aware planning: the learned statistics compiled into action costs.

Each compiled ground action stands for one domain action under one disjunct Π_i of its
pre-condition. Its cost is read off the learned model in the smallest state where that
disjunct holds:

- ``reliability``: −log P(success), in thousandths (a plan's cost is then −1000 log of the
  product of its steps' success probabilities: the cheapest plan is the most reliable one);
- ``time``: the expected duration over the action's outcomes, in tenths of a second.

One is added to every cost so that no step is free. Costs only matter to engines that honour
them (:data:`selfassess.planner.engines.ENGINES`); the others are refused.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from selfassess.assess.model.learned import LearnedModel
from selfassess.domains.errors import ModelError, PlanningError
from selfassess.domains.model import Atom, binding_of, ground_conj
from selfassess.planner.engines import Prepared

OBJECTIVES = ("reliability", "time")


@dataclass(frozen=True)
class Costs:
    """Integer costs per compiled action, and the steps nothing could be estimated for."""

    objective: str
    costs: dict[str, int]
    unestimated: tuple[str, ...]


def action_costs(prepared: Prepared, model: LearnedModel, objective: str) -> Costs:
    """Costs of every compiled action for ``objective``."""
    if objective not in OBJECTIVES:
        raise PlanningError(f"unknown objective '{objective}'; valid: {', '.join(OBJECTIVES)}")
    domain = model.domain
    out: dict[str, int] = {}
    missing: list[str] = []
    for name, (act_name, args) in prepared.original.items():
        action = domain.actions[act_name]
        i = prepared.disjunct.get(name, 0)
        b = binding_of(action.params, args)
        conj = ground_conj(action.pre[i], b) if action.pre else ()
        state = frozenset(lit.atom for lit in conj if lit.positive) | \
            _operating_atoms(action, b)
        try:
            m = model.model(action, args, state)
        except ModelError:
            missing.append(f"{act_name}({', '.join(args)})")
            out[name] = 1 + (693 if objective == "reliability" else 600)  # p = 0.5, 60 s
            continue
        if objective == "reliability":
            out[name] = 1 + round(-1000 * math.log(max(m.success_probability, 1e-9)))
        else:
            mean = sum(br.prob * m.durations[br.label].mean for br in m.branches)
            out[name] = 1 + round(10 * mean)
    return Costs(objective, out, tuple(sorted(set(missing))))


def _operating_atoms(action, b) -> frozenset[Atom]:  # type: ignore[no-untyped-def]
    if not action.operating or not action.operating[0]:
        return frozenset()
    return frozenset(lit.atom for lit in ground_conj(action.operating[0], b) if lit.positive)
