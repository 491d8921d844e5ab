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

import numpy as np

from selfassess.assess import Scored, assess
from selfassess.assess.engines.interpreter import Mode
from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.assess.model.warm import keep, learned
from selfassess.assess.reports.intervals import Z95, wilson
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
         progress: Callable[[int], None] | None = None, engine: str = "vector",
         pooling: Pooling = DEFAULT_POOLING) -> Ranking:
    """Assess every candidate and rank them on ``opts.by``; ``progress(i)`` is called as the
    i-th plan's assessment is done."""
    if opts.by not in CRITERIA:
        raise PlanningError(f"unknown criterion '{opts.by}'; valid: {', '.join(CRITERIA)}")
    if opts.by == "deadline" and opts.deadline is None:
        raise PlanningError("ranking by deadline needs --deadline SECONDS")
    if not plans:
        raise PlanningError("no candidate plans to rank")
    model = learned(problem.domain, experience, problem.objects, pooling)  # warm, cached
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
    keep(model)
    lower_better = opts.by == "time"
    scored.sort(key=lambda t: (t[3] if lower_better else -t[3], t[0]))
    entries = tuple(Entry(r, i, c, s, score, iv)
                    for r, (i, c, s, score, iv) in enumerate(scored, start=1))
    return Ranking(task, opts, entries, explain(entries, opts), runs, seed, mode, planner)


def _steps_of(e: Entry) -> Counter[str]:
    return Counter(f"{n}({', '.join(a)})" for n, a in e.candidate.steps)


def values(success: np.ndarray, duration: np.ndarray, opts: Options) -> np.ndarray:
    """The per-rollout value the criterion maximises."""
    if opts.by == "success":
        return success.astype(float)
    if opts.by == "time":
        return -duration
    if opts.by == "deadline":
        if opts.deadline is None:
            raise PlanningError("ranking by deadline needs --deadline SECONDS")
        return np.asarray(success & (duration <= opts.deadline), dtype=float)
    return np.asarray(opts.reward * success - opts.time_cost * duration, dtype=float)


def difference(win: Entry, other: Entry, opts: Options) -> tuple[float, float, float]:
    """The criterion's difference, winner minus runner-up in the score's units (seconds for
    ``time``), with its 95% interval. The plans' rollouts are paired (the same seed, and
    common random numbers under strict semantics), so the interval is that of the mean of
    per-rollout differences; for independent rollouts the same formula is the usual
    unpaired one."""
    a = values(*win.scored.simulation.outcomes(), opts)
    b = values(*other.scored.simulation.outcomes(), opts)
    sign = -1.0 if opts.by == "time" else 1.0  # values are −duration for time
    if len(a) == len(b):
        d = sign * (a - b)
        mean = float(d.mean())
        var = float(d.var(ddof=1)) / len(d) if len(d) > 1 else 0.0
    else:
        mean = sign * float(a.mean() - b.mean())
        var = sum(float(v.var(ddof=1)) / len(v) for v in (a, b) if len(v) > 1)
    half = Z95 * math.sqrt(var)
    return mean, mean - half, mean + half


def _measure(e: Entry, opts: Options) -> str:
    if opts.by == "time":
        return f"{e.score:.0f} s"
    return f"{e.score:.3f}" if opts.by in ("success", "deadline") else f"{e.score:.3g}"


def _criterion(opts: Options) -> str:
    if opts.by == "deadline":
        return f"P(success within {opts.deadline:g} s)"
    return {"success": "P(success)", "time": "expected duration",
            "reward": "expected reward"}[opts.by]


def _lead(win: Entry, other: Entry, opts: Options) -> str:
    """The criterion's difference, in words: 'succeeds 0.120 against 0.090 (plan 1)'."""
    mine, than = _measure(win, opts), f"{_measure(other, opts)} (plan {other.number})"
    if opts.by == "success":
        return f"succeeds {mine} against {than}"
    if opts.by == "time":
        return f"takes {mine} on average against {than}"
    if opts.by == "deadline":
        return f"succeeds within {opts.deadline:g} s with probability {mine} against {than}"
    return f"has an expected reward of {mine} against {than}"


def _aside(win: Entry, other: Entry, opts: Options) -> str:
    """What else sets the winner apart: its time (or, ranked by time, its success)."""
    a, b = win.scored.assessment, other.scored.assessment
    if opts.by == "time":
        return f"succeeds {a.success_probability:.2f} against {b.success_probability:.2f}"
    wd = a.duration.mean if a.duration else 0.0
    od = b.duration.mean if b.duration else 0.0
    return f"is {wd - od:.0f} s slower" if wd > od else f"is {od - wd:.0f} s faster"


def _why(win: Entry, other: Entry) -> str:
    """How the winner's steps differ from the runner-up's, most telling first."""
    avoided = _steps_of(other) - _steps_of(win)
    gained = _steps_of(win) - _steps_of(other)
    mlf = other.scored.assessment.most_likely_failure
    if mlf is not None and mlf.step in avoided:
        return f"it avoids {mlf.step}, plan {other.number}'s most likely failure " \
               f"(p = {mlf.probability:.2f})"
    return f"it {_difference(gained, avoided)}" if avoided or gained else ""


def _span(mean: float, lo: float, hi: float, opts: Options) -> tuple[str, str]:
    """The difference and its interval as text: ('0.0012', '0.00052 to 0.0019')."""
    def num(x: float) -> str:
        return f"{x:.1f}" if opts.by == "time" else f"{x:.2g}"

    unit = " s" if opts.by == "time" else ""
    return f"{num(mean)}{unit}", f"{num(lo)} to {num(hi)}{unit}"


def explain(entries: tuple[Entry, ...], opts: Options) -> str:
    """One line: why the winner is first. When the runner-up is within noise of it on the
    criterion (the 95% interval of their paired difference holds 0), the line says so and
    what decided; otherwise it gives the criterion's difference first."""
    win = entries[0]
    if len(entries) == 1:
        return f"plan {win.number} is the only candidate"
    other = entries[1]
    mean, lo, hi = difference(win, other, opts)
    diff, span = _span(mean, lo, hi, opts)
    why = _why(win, other)
    if lo <= 0.0 <= hi:
        decided = "the candidates' order" if mean == 0.0 else "the point estimate alone"
        line = (f"plans {win.number} and {other.number} are within noise of each other on "
                f"{_criterion(opts)} ({_measure(win, opts)} against {_measure(other, opts)}; "
                f"their paired difference {diff}, 95% {span}): plan {win.number} is first "
                f"on {decided}; it {_aside(win, other, opts)}")
        return line + (f" and {why.removeprefix('it ')}" if why else "")
    line = (f"plan {win.number} {_lead(win, other, opts)}, a paired difference of {diff} "
            f"(95% {span}), and {_aside(win, other, opts)}")
    return line + (f", because {why}" if why else "")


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
    """The documented JSON of a ranking (docs/reference/json.md)."""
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
