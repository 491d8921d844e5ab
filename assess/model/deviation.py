"""How much what the robot did deviated from what its experience led it to expect.

Each executed step, an :class:`~selfassess.assess.experience.observation.Observation`, is scored
against the learned model for its action, ground arguments and the pre-condition disjuncts that held
in the observed before-state: the probability the model gave to the outcome seen (success, or the
failure mode seen, read off the after-state as the learner reads it) and the duration's percentile
among the model's durations of that outcome. A step deviates when its outcome had a probability
under ``surprise`` or its duration lies beyond the ``duration_percentile``-th percentile.
``selfassess explain`` scores a run after it ended; the same scoring applies to each observation as
it arrives.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.action import ActionModel
from selfassess.assess.model.durations import Durations
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.outcomes import classify, outcome_label
from selfassess.domains.ground import pre_set


@dataclass(frozen=True)
class Thresholds:
    """When a step deviates: an outcome the model gave a probability under ``surprise``, or
    a duration beyond the ``duration_percentile``-th percentile of that outcome's."""

    surprise: float = 0.01
    duration_percentile: float = 99.0

    def __post_init__(self) -> None:
        if not 0 <= self.surprise <= 1:
            raise ValueError(f"surprise must be a probability, got {self.surprise}")
        if not 0 <= self.duration_percentile <= 100:
            raise ValueError("duration_percentile must be between 0 and 100, got "
                             f"{self.duration_percentile}")


@dataclass(frozen=True)
class Deviation:
    """One way a step departed from what was expected, with the sentence that says so."""

    kind: Literal["outcome", "duration"]
    reason: str


@dataclass(frozen=True)
class StepScore:
    """One executed step against the learned model.

    ``probability`` is the model's probability of the joint outcome seen (each success
    group's result and failure mode); ``duration_percentile`` (0–100) places the duration
    among the model's durations of that outcome, None when the model has no such outcome.
    ``level`` and ``observations`` say what the estimate rests on (``ground``, ``typed``,
    ``action`` or ``prior``, and how many observations); ``durations_from`` what the durations were:
    ``observed`` (of this key and outcome), or where the model backed off to.
    """

    call: str
    path: str
    pre: str
    level: str
    observations: int
    outcome: str
    probability: float
    duration: float
    duration_percentile: float | None
    durations_from: str | None
    deviations: tuple[Deviation, ...]

    @property
    def step(self) -> str:
        """The step's place in its script: ``5:pickup(robot, largegear)`` (the call alone
        when it ran outside a script)."""
        return self.path.rsplit(" / ", 1)[-1] if self.path else self.call

    def to_json(self) -> dict[str, Any]:
        """JSON form (docs/reference/json.md, ``selfassess explain``)."""
        return {"call": self.call, "path": self.path, "pre": self.pre, "level": self.level,
                "observations": self.observations, "outcome": self.outcome,
                "probability": self.probability, "duration": self.duration,
                "duration_percentile": self.duration_percentile,
                "durations_from": self.durations_from,
                "deviations": [{"kind": d.kind, "reason": d.reason} for d in self.deviations]}


def outcome_probability(m: ActionModel, groups_ok: tuple[bool, ...],
                        modes: tuple[str | None, ...]) -> float:
    """The probability ``m`` gives to the joint outcome: each group's result and, for a
    failed group, the failure mode seen (None: no declared mode held)."""
    return float(sum(br.prob for br in m.branches
                     if br.groups_ok == groups_ok and br.modes == modes))


def duration_percentile(d: Durations, seconds: float) -> float:
    """Where ``seconds`` falls in a duration distribution, 0–100: the mid-rank among the
    observed durations (ties count half), or the prior's gamma distribution function."""
    if d.samples is not None and d.weights is not None:  # a pooled mixture
        # Correctly rounded sums, as shares of their own total (the weights sum to 1 only
        # within rounding): beyond every sample is 100 exactly, whatever numpy sums with.
        total = math.fsum(d.weights.tolist())
        below = math.fsum(d.weights[d.samples < seconds].tolist())
        equal = math.fsum(d.weights[d.samples == seconds].tolist())
        return min(100.0, 100.0 * (below + 0.5 * equal) / total)
    if d.samples is not None:
        below = float(np.count_nonzero(d.samples < seconds))
        equal = float(np.count_nonzero(d.samples == seconds))
        return 100.0 * (below + 0.5 * equal) / len(d.samples)
    if d.std <= 0:
        return 100.0 if seconds > d.mean else 0.0 if seconds < d.mean else 50.0
    from scipy.stats import gamma

    shape = (d.mean / d.std) ** 2
    return 100.0 * float(gamma.cdf(seconds, shape, scale=d.mean / shape))


def score_step(model: LearnedModel, obs: Observation,
               thresholds: Thresholds = Thresholds()) -> StepScore:
    """Score one executed step (its action must be one of the model's domain)."""
    action = model.domain.actions[obs.action]
    m = model.model_of(action, obs.args, pre_set(action, obs.args, obs.before))
    seen = classify(action, obs.args, obs.after)
    label = outcome_label(seen.groups_ok, seen.modes, tuple(g.name for g in action.groups))
    p = outcome_probability(m, seen.groups_ok, seen.modes)
    durations = m.durations.get(label)
    pct = duration_percentile(durations, obs.duration) if durations is not None else None
    basis = None if durations is None else next(
        (b.level for b in m.backoffs if b.what == f"duration of outcome '{label}'"),
        "observed" if m.level != "prior" else "the prior declared in the domain")
    found: list[Deviation] = []
    if p < thresholds.surprise:
        found.append(Deviation("outcome", f"{m.call} ended '{label}', which the model gave "
                                          f"probability {p:.3g} (under {thresholds.surprise:g})"))
    if pct is not None and durations is not None and pct > thresholds.duration_percentile:
        found.append(Deviation("duration", _late(m.call, obs.duration, label, pct, durations,
                                                 thresholds.duration_percentile)))
    return StepScore(m.call, obs.path, m.pre, m.level, m.n, label, p, obs.duration, pct,
                     basis, tuple(found))


def _late(call: str, seconds: float, label: str, pct: float, d: Durations,
          limit: float) -> str:
    if d.samples is None:
        longest = f"; the prior's mean is {d.mean:.1f} s"
    elif d.weights is not None:
        # A pooled mixture holds its parents' durations too: not this key's own count.
        longest = (f"; the longest of the {len(d.samples)} durations it pools with its "
                   f"parents' took {float(d.samples.max()):.1f} s")
    else:
        longest = f"; the longest of {len(d.samples)} seen took {float(d.samples.max()):.1f} s"
    return (f"{call} took {seconds:.1f} s, beyond the {limit:g}th percentile of its "
            f"'{label}' durations (at the {pct:.1f}th{longest})")


def score_steps(model: LearnedModel, observations: Sequence[Observation],
                thresholds: Thresholds = Thresholds()) -> list[StepScore]:
    """Score each step of a run, in execution order."""
    return [score_step(model, o, thresholds) for o in observations]


def first_deviation(scores: Sequence[StepScore]) -> int | None:
    """The index (0-based) of the first step that deviated, or None."""
    return next((i for i, s in enumerate(scores) if s.deviations), None)
