"""The assessment report, from simulated runs (docs/reference/semantics.md, docs/reference/json.md).

Success probability with a 95% interval; durations over all runs and over successful runs;
the distribution of failure locations (where execution stopped) at each level of the trace
and its most likely entry; root causes; the distribution of failure states; and which
estimates were backed off. ``docs/reference/json.md`` documents the JSON.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfassess.assess.engines.exact import ExactResult
from selfassess.assess.engines.interpreter import Run, location
from selfassess.assess.engines.uncertainty import Posterior
from selfassess.assess.model.durations import Backoff
from selfassess.assess.model.pooling import Borrow
from selfassess.assess.reports.intervals import Summary, summarize, wilson
from selfassess.domains.model import Atom, Script, conj_holds, ground_conj

SCHEMA = "selfassess.assessment/1"
_ATTEMPT = re.compile(r"#\d+$")  # a step's attempt in a GOTO loop: ``4:grasp(robot, screw1)#2``


@dataclass(frozen=True)
class Location:
    """A failure location with its estimated probability over all runs."""

    path: str
    level: int
    count: int
    probability: float
    interval: tuple[float, float]
    reason: str | None

    @property
    def step(self) -> str:
        """The last element of the path without its step index and attempt: ``pickup(robot,
        largegear)`` for ``... / 5:pickup(robot, largegear)#2``."""
        last = self.path.split(" / ")[-1]
        call = last.split(":", 1)[1] if ":" in last else last
        return _ATTEMPT.sub("", call)

    def to_json(self) -> dict[str, Any]:
        """JSON form."""
        return {"path": self.path, "step": self.step, "level": self.level, "count": self.count,
                "probability": self.probability, "interval": list(self.interval),
                "reason": self.reason}


@dataclass(frozen=True)
class FailureState:
    """A state a failed run ended in, as its difference from the initial state."""

    added: tuple[str, ...]
    removed: tuple[str, ...]
    mode: str | None
    count: int
    probability: float

    def to_json(self) -> dict[str, Any]:
        """JSON form."""
        return {"added": list(self.added), "removed": list(self.removed), "mode": self.mode,
                "count": self.count, "probability": self.probability}


@dataclass(frozen=True)
class Assessment:
    """Everything the robot can say about a task before it acts."""

    task: str
    mode: str
    runs: int
    seed: int
    experience: str
    successes: int
    success_probability: float
    success_interval: tuple[float, float]
    duration: Summary | None
    duration_success: Summary | None
    failure_locations: tuple[Location, ...]
    by_level: dict[int, tuple[Location, ...]]
    root_causes: tuple[Location, ...]
    failure_states: tuple[FailureState, ...]
    backed_off: tuple[str, ...]
    standin: bool
    exact: ExactResult | None = None
    durations: tuple[float, ...] = field(default=(), repr=False)
    engine: str = "reference"
    posterior: Posterior | None = None
    what_if: tuple[str, ...] = ()  # how the starting state was changed (domains/whatif.py)
    pooling: str = "partial"  # how the learned model pooled (assess/model/pooling.py)
    borrowed: tuple[Borrow, ...] = ()  # the estimates the runs used that borrowed, and how much

    @property
    def most_likely_failure(self) -> Location | None:
        """The failure location with the highest probability (None if no run failed)."""
        return self.failure_locations[0] if self.failure_locations else None

    def to_json(self) -> dict[str, Any]:
        """The documented JSON form (docs/reference/json.md)."""
        mlf = self.most_likely_failure
        out: dict[str, Any] = {
            "schema": SCHEMA,
            "task": self.task,
            "mode": self.mode,
            "runs": self.runs,
            "seed": self.seed,
            "engine": self.engine,
            "experience": self.experience,
            "standin_experience": self.standin,
            "success_probability": self.success_probability,
            "success_interval": list(self.success_interval),
            "duration": self.duration.to_json() if self.duration else None,
            "duration_success": self.duration_success.to_json() if self.duration_success
            else None,
            "failure_locations": [loc.to_json() for loc in self.failure_locations],
            "failure_locations_by_level": {str(k): [loc.to_json() for loc in v]
                                           for k, v in self.by_level.items()},
            "most_likely_failure": mlf.to_json() if mlf else None,
            "root_causes": [loc.to_json() for loc in self.root_causes],
            "failure_states": [fs.to_json() for fs in self.failure_states],
            "posterior": self.posterior.to_json() if self.posterior else None,
            "backed_off": list(self.backed_off),
            "pooling": self.pooling,
            "borrowed": [{"call": b.call, "pre": b.pre, "what": b.what, "parent": b.parent,
                          "observations": b.n, "kappa": b.kappa, "weight": b.weight}
                         for b in sorted(self.borrowed, key=lambda b: (-b.weight, str(b)))],
        }
        if self.what_if:
            out["what_if"] = list(self.what_if)
        if self.exact is not None:
            out["exact"] = {
                "success_probability": self.exact.success_probability,
                "expected_duration": self.exact.expected_duration,
                "failure_locations": dict(sorted(self.exact.failure_locations.items(),
                                                 key=lambda kv: -kv[1])),
                "root_causes": dict(sorted(self.exact.root_causes.items(),
                                           key=lambda kv: -kv[1])),
            }
        return out


Located = Counter[tuple[tuple[str, ...], str | None]]  # (path, reason) -> runs


def _locations(pairs: Located, n: int, level: int | None) -> tuple[Location, ...]:
    counts: Counter[str] = Counter()
    why: dict[str, Counter[str | None]] = {}
    depth: dict[str, int] = {}
    for (path, reason), c in sorted(pairs.items(), key=lambda kv: (kv[0][0], str(kv[0][1]))):
        cut = path if level is None else path[: level + 1]
        key = location(cut)
        counts[key] += c
        why.setdefault(key, Counter())[reason] += c
        depth[key] = len(cut) - 1
    # Most likely first; ties broken by the path text so that the order is reproducible.
    ordered = sorted(counts.items(), key=lambda kv: (-kv[1], kv[0]))
    return tuple(Location(k, depth[k], c, c / n, wilson(c, n), why[k].most_common(1)[0][0])
                 for k, c in ordered)


def build(task: str, target_script: Script | None, binding: dict[str, str],
          init: frozenset[Atom], runs: Sequence[Run], backoffs: Sequence[Backoff], *,
          mode: str, seed: int, experience: str, standin: bool,
          exact: ExactResult | None = None) -> Assessment:
    """Summarise simulated runs of one task into an assessment."""
    failed = [r for r in runs if not r.success]
    stops: Located = Counter((r.stop or (), r.reason) for r in failed)
    roots: Located = Counter((r.root or (), r.reason) for r in failed)
    states: Counter[frozenset[Atom]] = Counter(r.state for r in failed)
    return summarise(task, target_script, binding, init,
                     success=np.array([r.success for r in runs], dtype=bool),
                     durations=np.array([r.duration for r in runs], dtype=float),
                     stops=stops, roots=roots, states=states, backoffs=backoffs, mode=mode,
                     seed=seed, experience=experience, standin=standin, exact=exact,
                     engine="reference")


def summarise(task: str, target_script: Script | None, binding: dict[str, str],
              init: frozenset[Atom], *, success: np.ndarray, durations: np.ndarray,
              stops: Located, roots: Located, states: Counter[frozenset[Atom]],
              backoffs: Sequence[Backoff], mode: str, seed: int, experience: str,
              standin: bool, exact: ExactResult | None, engine: str) -> Assessment:
    """The assessment from what the runs came to: outcomes and durations, run by run;
    where the failed ones stopped (and why), their root causes and final states, counted.
    Every engine summarises through here, so their reports cannot drift apart."""
    n = len(success)
    k = int(success.sum())
    max_depth = max((len(p) - 1 for p, _ in stops), default=0)
    by_level = {lvl: _locations(stops, n, lvl) for lvl in range(1, max_depth + 1)}
    named: Counter[tuple[tuple[str, ...], tuple[str, ...], str | None]] = Counter()
    for state, c in states.items():
        added = tuple(sorted(str(a) for a in state - init))
        removed = tuple(sorted(str(a) for a in init - state))
        named[(added, removed, _named_failure(target_script, binding, state))] += c
    fstates = tuple(FailureState(a, rm, m, c, c / n) for (a, rm, m), c in
                    sorted(named.items(), key=lambda kv: (-kv[1], kv[0][0], kv[0][1])))
    return Assessment(
        task=task, mode=mode, runs=n, seed=seed, experience=experience,
        successes=k, success_probability=k / n,
        success_interval=wilson(k, n), duration=summarize(durations),
        duration_success=summarize(durations[success]),
        failure_locations=_locations(stops, n, None), by_level=by_level,
        root_causes=_locations(roots, n, None), failure_states=fstates,
        backed_off=tuple(sorted({str(b) for b in backoffs})), standin=standin, exact=exact,
        durations=tuple(durations.tolist()), engine=engine)


def _named_failure(script: Script | None, binding: dict[str, str],
                   state: frozenset[Atom]) -> str | None:
    """The first of the script's declared Φ modes that holds in the failure state."""
    if script is None:
        return None
    for mode in script.failures:
        if conj_holds(ground_conj(mode.literals, binding), state):
            return mode.name
    return None
