"""A summary of experience: what was observed, per action, and what the model learns."""

from __future__ import annotations

from collections import Counter, defaultdict
from typing import Any

import numpy as np

from selfassess.assess.experience import Experience
from selfassess.assess.learning import classify, pre_set, pre_set_text
from selfassess.domains.model import Problem


def summarize_experience(problem: Problem, experience: Experience) -> dict[str, Any]:
    """Counts per ground action and pre-condition set: success rate and durations."""
    domain = problem.domain
    rows: dict[tuple[str, str], list[tuple[bool, float]]] = defaultdict(list)
    ignored = 0
    for obs in experience.observations:
        action = domain.actions.get(obs.action)
        if action is None or len(obs.args) != len(action.params):
            ignored += 1
            continue
        call = f"{obs.action}({', '.join(obs.args)})"
        pre = pre_set_text(action, pre_set(action, obs.args, obs.before))
        ok = all(classify(action, obs.args, obs.after).groups_ok)
        rows[(call, pre)].append((ok, obs.duration))
    actions = []
    for (call, pre), vals in sorted(rows.items()):
        d = np.array([v[1] for v in vals])
        actions.append({"call": call, "pre": pre, "n": len(vals),
                        "success_rate": sum(v[0] for v in vals) / len(vals),
                        "duration_mean": float(d.mean()), "duration_std": float(d.std())})
    return {
        "schema": "selfassess.experience-summary/1",
        "experience": experience.description,
        "domain": experience.domain.to_json() if experience.domain else None,
        # What the source holds for other domains: kept, not learned from here.
        "other_domains": [{"domain": d, "observations": n} for d, n in experience.elsewhere],
        "observations": len(experience.observations),
        "ignored": ignored,
        "sources": dict(Counter(o.source for o in experience.observations)),
        "actions": actions,
    }
