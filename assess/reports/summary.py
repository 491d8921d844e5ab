"""A summary of experience: what was observed, per action, and what the model learns."""

from __future__ import annotations

from typing import Any

import numpy as np

from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.statistics import group
from selfassess.assess.model.outcomes import classify
from selfassess.domains.ground import pre_set, pre_set_text
from selfassess.domains.model import Problem


def summarize_experience(problem: Problem, experience: Experience) -> dict[str, Any]:
    """Counts per ground action and pre-condition set: success rate and durations, from the
    experience's sufficient statistics (each signature classified once)."""
    domain = problem.domain
    stats = experience.statistics
    rows: dict[tuple[str, str], int] = {}
    code: list[int] = []
    successes: list[int] = []
    ignored = 0
    for sg in stats.signatures:
        action = domain.actions.get(sg.action)
        if action is None or len(sg.args) != len(action.params):
            ignored += sg.n
            code.append(-1)
            continue
        call = f"{sg.action}({', '.join(sg.args)})"
        pre = pre_set_text(action, pre_set(action, sg.args, sg.before))
        k = rows.setdefault((call, pre), len(rows))
        if k == len(successes):
            successes.append(0)
        if all(classify(action, sg.args, sg.after).groups_ok):
            successes[k] += sg.n
        code.append(k)
    durations = group(np.asarray(code, dtype=np.int64)[stats.sig], stats.seconds,
                      len(rows)) if rows else []
    actions = []
    for (call, pre), k in sorted(rows.items()):
        d = durations[k]
        actions.append({"call": call, "pre": pre, "n": len(d),
                        "success_rate": successes[k] / len(d),
                        "duration_mean": float(d.mean()), "duration_std": float(d.std())})
    return {
        "schema": "selfassess.experience-summary/1",
        "experience": experience.description,
        "domain": experience.domain.to_json() if experience.domain else None,
        # What the source holds for other domains: kept, not learned from here.
        "other_domains": [{"domain": d, "observations": n} for d, n in experience.elsewhere],
        "observations": stats.count,
        "ignored": ignored,
        "sources": experience.sources(),
        "actions": actions,
    }
