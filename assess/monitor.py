"""Self-assessment while the robot acts: after every observed primitive, the rest of the task
is assessed again from where the robot now is, and deviations are flagged with their reasons.

A :class:`Monitor` is held by the robot's executive (or by ``selfassess execute`` and
``selfassess run``). It starts with the assessment of the whole task; each
:meth:`Monitor.observe` folds one observation into the believed state, scores the step
against the learned model (:mod:`selfassess.assess.model.deviation`), and simulates the rest of
the task from the observed state and the place in the program (the frames of the scripts in
progress, :mod:`selfassess.assess.engines.continuation`) with the vectorized engine. It reports
P(success from here) with its 95% interval, the expected remaining time with its 90%
interval, the most likely remaining failure, and every deviation:

- ``outcome``: the step ended in an outcome the model gave a probability under
  ``surprise`` (1%);
- ``duration``: the step took longer than the ``duration_percentile`` (99th) of its outcome;
- ``below``: P(success from here) fell below ``below``;
- ``drop``: P(success from here) fell by more than ``drop`` since the start;
- ``deadline``: the expected finish passed the ``deadline`` (seconds from the start).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from selfassess.assess.engines.continuation import Continuation, Frame, continuation, original_path
from selfassess.assess.engines.interpreter import Mode, Target, location
from selfassess.assess.engines.simulate import simulate_vector
from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.deviation import StepScore, Thresholds, score_step
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.reports.intervals import wilson
from selfassess.domains.model import (
    Action,
    Atom,
    Call,
    Grounded,
    Problem,
    Script,
    action_atoms,
    binding_of,
)

_SEGMENT = re.compile(r"^(\d+):(.*?)(?:#(\d+))?$")


@dataclass(frozen=True)
class Alerts:
    """When a re-assessment raises an alert (see the module's docstring); None: never."""

    step: Thresholds = field(default_factory=Thresholds)
    below: float | None = None
    drop: float | None = 0.2
    deadline: float | None = None


@dataclass(frozen=True)
class Deviation:
    """One alert: its kind and the sentence that says why."""

    kind: str
    reason: str

    def to_json(self) -> dict[str, str]:
        """``{"kind": ..., "reason": ...}``."""
        return {"kind": self.kind, "reason": self.reason}


@dataclass(frozen=True)
class Outlook:
    """The rest of the task as simulated from here."""

    success_probability: float
    success_interval: tuple[float, float]
    remaining_mean: float
    remaining_interval: tuple[float, float]
    likely_failure: str | None
    likely_failure_probability: float
    runs: int

    def to_json(self) -> dict[str, Any]:
        """JSON form (docs/reference/json.md, events)."""
        return {"success_probability": self.success_probability,
                "success_interval": list(self.success_interval),
                "remaining_mean": self.remaining_mean,
                "remaining_interval": list(self.remaining_interval),
                "likely_failure": self.likely_failure,
                "likely_failure_probability": self.likely_failure_probability,
                "runs": self.runs}


@dataclass(frozen=True)
class Reassessment:
    """What the monitor says after one observation (step 0 is the start, no observation)."""

    step: int
    observation: Observation | None
    score: StepScore | None
    elapsed: float
    outlook: Outlook
    deviations: tuple[Deviation, ...]
    episode: str | None = None

    @property
    def expected_finish(self) -> float:
        """Seconds from the start at which the task is expected to end."""
        return self.elapsed + self.outlook.remaining_mean

    def line(self) -> str:
        """The one-line account a terminal shows as the task runs."""
        o = self.outlook
        lo, hi = o.success_interval
        text = (f"P(success) {o.success_probability:.2f} ({lo:.2f}–{hi:.2f}), "
                f"{o.remaining_mean:.0f} s to go (90% {o.remaining_interval[0]:.0f}–"
                f"{o.remaining_interval[1]:.0f}), finish at {self.expected_finish:.0f} s")
        if self.deviations:
            text += "; ALERT " + "; ".join(d.reason for d in self.deviations)
        return text

    def to_json(self) -> dict[str, Any]:
        """One event (``selfassess.event/1``, docs/reference/json.md)."""
        return {"schema": "selfassess.event/1", "step": self.step, "episode": self.episode,
                "observation": self.observation.to_json() if self.observation else None,
                "score": self.score.to_json() if self.score else None,
                "elapsed": self.elapsed, "expected_finish": self.expected_finish,
                "reassessment": self.outlook.to_json(),
                "deviations": [d.to_json() for d in self.deviations]}


class Monitor:
    """Re-assesses a task as it runs. ``model`` is the learned model (kept warm: it is
    learned once); ``runs`` the Monte-Carlo runs of each re-assessment; ``start`` the state
    the task starts in (default: the problem's initial state)."""

    def __init__(self, problem: Problem, target: Target, args: tuple[str, ...],
                 model: LearnedModel, *, mode: Mode = "strict", runs: int = 10_000,
                 seed: int = 0, alerts: Alerts | None = None, episode: str | None = None,
                 start: frozenset[Atom] | None = None) -> None:
        self.problem = problem
        self.target = target
        self.args = args
        self.model = model
        self.mode = mode
        self.runs = runs
        self.seed = seed
        self.alerts = alerts or Alerts()
        self.episode = episode
        self.state = problem.init if start is None else start
        self.elapsed = 0.0
        self.steps = 0
        self.failed = False
        # Per script activation (the path above it): the steps observed, and how often each
        # body entry ran (its attempts), read off the observations' paths.
        self._steps: dict[tuple[str, ...], int] = {}
        self._tries: dict[tuple[str, ...], dict[int, int]] = {}
        self._ground = Grounded()  # formulas grounded once for every re-assessment
        self.history: list[Reassessment] = []
        self.last_frames: tuple[Frame, ...] = ()  # where the last observation left the task
        outlook = self._simulate(target, args, model, None)
        self.history.append(Reassessment(0, None, None, 0.0, outlook, (), episode))

    @property
    def start(self) -> Reassessment:
        """The assessment of the whole task, before anything ran."""
        return self.history[0]

    def observe(self, obs: Observation, *, frames: tuple[Frame, ...] | None = None,
                state: frozenset[Atom] | None = None) -> Reassessment:
        """Fold one executed primitive into what the monitor believes and re-assess the rest.

        ``frames``: the scripts in progress (outermost first), as the executing interpreter
        knows them; by default they are read off the observation's ``path``, counting each
        frame's steps from the calls observed (a GOTO entry is not observed: pass frames
        for a loop's exact step budget). ``state``: the full observed state after the step;
        by default the believed state with the atoms the action's conditions mention
        replaced by the observation's ``after``.
        """
        action = self.problem.domain.actions[obs.action]
        # The place in the program first: a path that is missing or cannot be read is
        # refused before anything of the observation is folded in.
        frames = frames if frames is not None else self._frames(obs.path)
        self.state = state if state is not None else self._fold(action, obs)
        self.elapsed += obs.duration
        self.steps += 1
        score = score_step(self.model, obs, self.alerts.step)
        ok = score.outcome == "success"
        if not ok and (self.mode == "strict" or not isinstance(self.target, Script)):
            self.failed = True  # Algorithm 1: a failed step fails the task at once
        self.last_frames = frames
        outlook = self._rest(frames)
        found = [Deviation(d.kind, d.reason) for d in score.deviations]
        found.extend(self._run_alerts(outlook))
        r = Reassessment(self.steps, obs, score, self.elapsed, outlook, tuple(found),
                         self.episode)
        self.history.append(r)
        return r

    # --- the believed state and the place in the program ------------------------------------
    def _fold(self, action: Action, obs: Observation) -> frozenset[Atom]:
        relevant = action_atoms(action, binding_of(action.params, obs.args))
        return (self.state - relevant) | (obs.after & relevant)

    def _frames(self, path: str) -> tuple[Frame, ...]:
        """The frames a primitive's ``path`` (``task / 2:fetch(...) / 5:pickup(...)``) ran in.
        The counts of steps and attempts it updates are kept only once the whole path has
        been read: a path that cannot be read (ValueError) leaves them as they were."""
        segs = path.split(" / ")
        if not isinstance(self.target, Script):
            return ()
        if len(segs) < 2:
            # Without its place, a step of a script would read as the whole task done.
            raise ValueError(f"an observation of a step of '{self.target.name}' needs its "
                             f"path in the task ('{path}' names none; e.g. "
                             f"'{self.target.name}(...) / 5:pickup(...)'), or frames=")
        frames: list[Frame] = []
        all_tries: dict[tuple[str, ...], dict[int, int]] = {}
        all_steps: dict[tuple[str, ...], int] = {}
        script, args = self.target, self.args
        for depth, seg in enumerate(segs[1:], start=1):
            m = _SEGMENT.match(seg)
            if m is None:
                raise ValueError(f"cannot read the step '{seg}' of path '{path}'")
            pc, attempt = int(m.group(1)) - 1, int(m.group(3) or 1)
            if not 0 <= pc < len(script.body):
                raise ValueError(f"'{script.name}' has no entry {pc + 1}: '{path}'")
            step = script.body[pc]
            if not isinstance(step, Call):
                raise ValueError(f"entry {pc + 1} of '{script.name}' is no call: '{path}'")
            prefix = tuple(segs[:depth])
            tries = all_tries[prefix] = dict(self._tries.get(prefix, {}))
            steps = self._steps.get(prefix, 0)
            if tries.get(pc, 0) < attempt:
                # A new entry of this activation: one more step of the frame's budget.
                tries[pc] = attempt
                steps += 1
            all_steps[prefix] = steps
            frames.append(Frame(script, args, pc, steps, tuple(sorted(tries.items()))))
            b = binding_of(script.params, args)
            inner = tuple(b.get(a, a) for a in step.args)
            sub = self.problem.domain.scripts.get(step.name)
            if sub is None:
                break
            script, args = sub, inner
        self._tries.update(all_tries)
        self._steps.update(all_steps)
        return tuple(frames)

    # --- simulating the rest ----------------------------------------------------------------
    def _rest(self, frames: tuple[Frame, ...]) -> Outlook:
        if self.failed:
            return Outlook(0.0, (0.0, 0.0), 0.0, (0.0, 0.0), None, 0.0, 0)
        if not frames:  # the task was one primitive, and it succeeded
            return Outlook(1.0, (1.0, 1.0), 0.0, (0.0, 0.0), None, 0.0, 0)
        cont = continuation(self.problem.domain, frames)
        view = self.model.for_domain(cont.domain)
        return self._simulate(cont.script, cont.args, view, cont)

    def _simulate(self, target: Target, args: tuple[str, ...], model: LearnedModel,
                  cont: Continuation | None) -> Outlook:
        sim = simulate_vector(model, target, args, self.state, runs=self.runs,
                              seed=self.seed + self.steps, mode=self.mode, ground=self._ground)
        v = sim.vector
        n = len(v.success)
        k = int(v.success.sum())
        lo, hi = wilson(k, n)
        q5, q95 = (float(x) for x in np.quantile(v.duration, [0.05, 0.95]))
        likely, p_likely = None, 0.0
        if k < n:
            stops = np.bincount(v.stop[~v.success], minlength=len(v.paths))
            pid = int(stops.argmax())
            path = v.paths[pid]
            likely = location(original_path(cont, path) if cont is not None else path)
            p_likely = float(stops[pid]) / n
        return Outlook(k / n, (lo, hi), float(v.duration.mean()), (q5, q95), likely,
                       p_likely, n)

    def _run_alerts(self, outlook: Outlook) -> list[Deviation]:
        a, start = self.alerts, self.start.outlook
        p = outlook.success_probability
        out = []
        if a.below is not None and p < a.below:
            out.append(Deviation("below", f"P(success) {p:.2f} is below {a.below:g}"))
        if a.drop is not None and start.success_probability - p > a.drop:
            out.append(Deviation("drop", f"P(success) fell from {start.success_probability:.2f}"
                                         f" at the start to {p:.2f}, by more than {a.drop:g}"))
        finish = self.elapsed + outlook.remaining_mean
        if a.deadline is not None and finish > a.deadline:
            out.append(Deviation("deadline", f"expected to finish at {finish:.0f} s, after "
                                             f"the deadline of {a.deadline:g} s"))
        return out

