"""The ranking report: every candidate assessed from the same initial state, ranked.

Criteria: ``success`` (probability of success, higher first), ``time`` (expected duration,
lower first), ``deadline`` (probability of succeeding within the deadline), ``reward``
(expected reward: R × P(success) − c × E[duration]). Every plan is simulated with the same
seed and, by the vectorized engine under strict semantics, with common random numbers
(draws keyed by ground action), so that their runs are paired where their steps agree.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from selfassess.assess import Scored, assess
from selfassess.assess.experience import Experience
from selfassess.assess.interpreter import Mode
from selfassess.assess.learning import LearnedModel
from selfassess.assess.stats import Z95, wilson
from selfassess.domains.errors import PlanningError
from selfassess.domains.model import Problem
from selfassess.planner.candidates import Candidate
from selfassess.planner.engines import to_plan
from selfassess.planner.planfile import plan_script

CRITERIA = ("success", "time", "deadline", "reward")
SCHEMA = "selfassess.ranking/1"


@dataclass(frozen=True)
class Options:
    """What the ranking maximises and its parameters."""

    by: str = "success"
    deadline: float | None = None
    reward: float = 100.0
    time_cost: float = 0.1  # reward lost per second


@dataclass(frozen=True)
class Entry:
    """One ranked plan: its steps, its assessment and its score on the criterion."""

    rank: int
    number: int  # the candidate's number in the order found
    candidate: Candidate
    scored: Scored
    score: float
    interval: tuple[float, float]

    @property
    def steps(self) -> list[str]:
        """The plan's steps in the paper's notation."""
        return [f"{n}({', '.join(a)})" for n, a in self.candidate.steps]


@dataclass(frozen=True)
class Ranking:
    """The ranked candidates and the sentence that explains the winner."""

    task: str
    options: Options
    entries: tuple[Entry, ...]
    reason: str
    runs: int
    seed: int
    mode: str
    planner: dict[str, Any]


def _score(scored: Scored, opts: Options) -> tuple[float, tuple[float, float]]:
    success, dur = scored.simulation.outcomes()
    n = len(success)
    ok = success.astype(float)
    if opts.by == "success":
        k = int(ok.sum())
        return k / n, wilson(k, n)
    if opts.by == "time":
        half = Z95 * float(dur.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
        return float(dur.mean()), (float(dur.mean()) - half, float(dur.mean()) + half)
    if opts.by == "deadline":
        assert opts.deadline is not None
        k = int(((ok > 0) & (dur <= opts.deadline)).sum())
        return k / n, wilson(k, n)
    value = opts.reward * ok - opts.time_cost * dur
    half = Z95 * float(value.std(ddof=1)) / math.sqrt(n) if n > 1 else 0.0
    return float(value.mean()), (float(value.mean()) - half, float(value.mean()) + half)


def rank(problem: Problem, plans: list[Candidate], experience: Experience, *, opts: Options,
         runs: int, seed: int, mode: Mode, task: str, planner: dict[str, Any],
         progress: Callable[[int], None] | None = None, engine: str = "vector") -> Ranking:
    """Assess every candidate and rank them on ``opts.by``; ``progress(i)`` is called as the
    i-th plan's assessment is done."""
    if opts.by not in CRITERIA:
        raise PlanningError(f"unknown criterion '{opts.by}'; valid: {', '.join(CRITERIA)}")
    if opts.by == "deadline" and opts.deadline is None:
        raise PlanningError("ranking by deadline needs --deadline SECONDS")
    if not plans:
        raise PlanningError("no candidate plans to rank")
    model = LearnedModel(problem.domain, experience.observations, problem.objects)
    scored = []
    for i, cand in enumerate(plans, start=1):
        script = plan_script(to_plan(cand.steps, f"candidate {i}"), problem)
        s = assess(problem, script, (), experience, runs=runs, seed=seed, mode=mode,
                   label=f"plan {i}", model=model, engine=engine,
                   common_random_numbers=True)
        score, interval = _score(s, opts)
        scored.append((i, cand, s, score, interval))
        if progress is not None:
            progress(i)
    lower_better = opts.by == "time"
    scored.sort(key=lambda t: (t[3] if lower_better else -t[3], t[0]))
    entries = tuple(Entry(r, i, c, s, score, iv)
                    for r, (i, c, s, score, iv) in enumerate(scored, start=1))
    return Ranking(task, opts, entries, explain(entries, opts), runs, seed, mode, planner)


def _steps_of(e: Entry) -> Counter[str]:
    return Counter(f"{n}({', '.join(a)})" for n, a in e.candidate.steps)


def explain(entries: tuple[Entry, ...], opts: Options) -> str:
    """One line: why the winner beats the runner-up."""
    win = entries[0]
    if len(entries) == 1:
        return f"plan {win.number} is the only candidate"
    other = entries[1]
    a, b = win.scored.assessment, other.scored.assessment
    wd = a.duration.mean if a.duration else 0.0
    od = b.duration.mean if b.duration else 0.0
    speed = f"is {wd - od:.0f} s slower but" if wd > od else f"is {od - wd:.0f} s faster and"
    line = (f"plan {win.number} {speed} succeeds {a.success_probability:.2f} against "
            f"{b.success_probability:.2f} (plan {other.number})")
    avoided = _steps_of(other) - _steps_of(win)
    gained = _steps_of(win) - _steps_of(other)
    mlf = b.most_likely_failure
    if mlf is not None and mlf.step in avoided:
        line += f", because it avoids {mlf.step}, plan {other.number}'s most likely failure " \
                f"(p = {mlf.probability:.2f})"
    elif avoided or gained:
        line += ", because it " + _difference(gained, avoided)
    if opts.by != "success":
        line += f"; ranked by {opts.by}: {win.score:.3g} against {other.score:.3g}"
    return line


def _difference(gained: Counter[str], avoided: Counter[str]) -> str:
    def some(c: Counter[str]) -> str:
        items = sorted(c)
        return ", ".join(items[:3]) + (f" and {len(items) - 3} more" if len(items) > 3 else "")

    if gained and avoided:
        return f"uses {some(gained)} instead of {some(avoided)}"
    if gained:
        return f"adds {some(gained)}"
    return f"leaves out {some(avoided)}"


def to_json(r: Ranking) -> dict[str, Any]:
    """The documented JSON of a ranking (docs/json.md)."""
    return {
        "schema": SCHEMA,
        "task": r.task,
        "criterion": r.options.by,
        "deadline": r.options.deadline,
        "reward": r.options.reward if r.options.by == "reward" else None,
        "time_cost": r.options.time_cost if r.options.by == "reward" else None,
        "runs": r.runs, "seed": r.seed, "mode": r.mode,
        "planner": r.planner,
        "reason": r.reason,
        "plans": [{
            "rank": e.rank,
            "candidate": e.number,
            "origin": e.candidate.origin,
            "actions": e.steps,
            "score": e.score,
            "score_interval": list(e.interval),
            "assessment": e.scored.assessment.to_json(),
        } for e in r.entries],
    }
