"""Episodes: a task or a plan executed in a world that really executes it (the Drake arena,
or the stand-in model), every primitive's observation given to the caller as it finishes,
re-assessed as it goes (:class:`Events`), recovered by replanning from the observed state
(:class:`Recovery`), optionally recorded as a replay; and the worker that runs them in
other processes (:class:`ExecuteSpec`)."""

from __future__ import annotations

import builtins
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from selfassess.assess.engines.interpreter import Interpreter, Mode, Node, Run, location
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.rows import redact
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.domains.errors import TaskError
from selfassess.domains.files import finite, write_text
from selfassess.domains.model import Atom, Call, Domain, Problem, Script
from selfassess.domains.tasks import Task, script_task
from selfassess.executive.loading import load, task_of
from selfassess.executive.replan import Choice, Replanner, best_from

BACKENDS = ("drake", "standin")
SCHEMA = "selfassess.execution/1"
SET_SCHEMA = "selfassess.executions/1"


class Replay:
    """A Meshcat recording of the arena, written as one self-contained HTML file."""

    def __init__(self) -> None:
        import logging

        from pydrake.all import Meshcat

        # Meshcat announces its local server; the replay is a file, the server is not used.
        logging.getLogger("drake").setLevel(logging.WARNING)
        self.meshcat = Meshcat()

    def start(self, station: Any) -> None:
        """Record from now on, the camera overlooking the arena (the replay keeps it)."""
        from selfassess.drake_arena.station import overview_camera

        self.meshcat.SetCameraPose(*overview_camera(station.scenario.arena))
        station.visualizer.StartRecording(set_transforms_while_recording=False)

    def write(self, station: Any, path: str) -> None:
        """Stop, and write the recording (Drake's StaticHtml: no network needed to view)."""
        station.visualizer.StopRecording()
        station.visualizer.PublishRecording()
        write_text(path, self.meshcat.StaticHtml(), "the replay")


def trace_lines(node: Node, depth: int = 0) -> list[str]:
    """The action trace as indented lines with durations and outcomes."""
    status = node.outcome or node.status
    if node.reason and node.status == "failure" and not node.outcome:
        status = f"failure: {node.reason}"
    lines = [f"{'  ' * depth}{node.label}  {node.duration:.1f} s  {status}"]
    for child in node.children:
        lines += trace_lines(child, depth + 1)
    return lines


def _node_json(node: Node) -> dict[str, Any]:
    return {"label": node.label, "status": node.status, "reason": node.reason,
            "duration": node.duration, "outcome": node.outcome,
            "children": [_node_json(c) for c in node.children]}


def execution_json(task: str, backend: str, seed: int, mode: str, run: Run, wall: float,
                   observations: list[Observation], db: str | None, replay: str | None,
                   notes: list[tuple[str, str]]) -> dict[str, Any]:
    """The ``selfassess.execution/1`` document (docs/reference/json.md)."""
    return {
        "schema": SCHEMA, "task": task, "backend": backend, "seed": seed, "mode": mode,
        "success": run.success, "duration": run.duration, "wall_seconds": wall,
        "stop": location(run.stop) if run.stop else None,
        "root_cause": location(run.root) if run.root else None, "reason": run.reason,
        "state": sorted(map(str, run.state)),
        "observations": [o.to_json() for o in observations],
        "recorded_into": db and redact(db), "replay": replay,
        "skill_errors": [{"location": loc, "message": msg} for loc, msg in notes],
        "trace": _node_json(run.trace),
    }


@dataclass(frozen=True)
class Recovery:
    """``--recover replan``: plan again from the observed state (with ``how``) when a step
    fails or, with ``below``, when P(success from here) falls under it; at most
    ``max_replans`` times an episode."""

    how: Replanner
    below: float | None = None
    max_replans: int = 3


@dataclass(frozen=True)
class Switch:
    """One replan: why, after which step (``elapsed`` seconds in), and the plan chosen from
    there (``choice.status`` ``"none"``: there was none, and the run ends)."""

    number: int
    why: str
    step: int
    elapsed: float
    choice: Choice
    episode: str
    state: frozenset[Atom]  # the observed state it planned from
    task: Task | None = None  # the chosen plan as the task to run next

    def line(self) -> str:
        """The account a terminal shows."""
        if self.choice.status != "found":
            return f"switch {self.number} after step {self.step}: {self.why}; no plan from " \
                   f"here ({self.choice.reason})"
        return (f"switch {self.number} after step {self.step}: {self.why}; replanned: "
                f"{len(self.choice.steps)} steps, P(success) "
                f"{self.choice.success_probability:.2f} (best of {self.choice.candidates})")

    def to_json(self) -> dict[str, Any]:
        """The events file's ``"switch"`` entry (``selfassess.switch/1``,
        docs/reference/json.md)."""
        c = self.choice
        return {"schema": "selfassess.switch/1", "switch": self.number, "episode": self.episode,
                "why": self.why, "step": self.step, "elapsed": self.elapsed,
                "status": c.status, "plan": self.task.target.name if self.task else None,
                "steps": [f"({' '.join((n, *a))})" for n, a in c.steps],
                "success_probability": c.success_probability if c.steps else None,
                "candidates": c.candidates, "reason": c.reason}


class _Interrupt(Exception):
    """Raised from ``record`` to stop a plan whose rest fell below ``--replan-below``."""

    def __init__(self, why: str) -> None:
        super().__init__(why)
        self.why = why


class Episodes:
    """Executes episodes of one task in one world, reusing the arena's stations; with a
    :class:`Recovery`, an episode replans from where it stands (the same world) and goes on."""

    def __init__(self, domain: Domain, problem: Problem, parsed: Task, *, backend: str,
                 mode: Mode, tag: str, replay: Replay | None = None,
                 recovery: Recovery | None = None) -> None:
        self.domain, self.problem, self.parsed = domain, problem, parsed
        self.backend, self.mode, self.tag = backend, mode, tag
        self.replay = replay
        self.recovery = recovery
        self.arenas: Any = None
        self.start: frozenset[Atom] = problem.init  # the state the last episode started in
        self.switches: list[Switch] = []  # the last episode's
        if backend == "drake":
            from selfassess.drake_arena.world import Arenas

            self.arenas = Arenas(domain, meshcat=replay.meshcat if replay else None)
        elif replay is not None:
            raise TaskError("a replay needs the Drake arena (the stand-in model has nothing "
                            "to show)")

    def run(self, rng: np.random.Generator, *, record: Callable[[Observation], Any],
            episode: str, replay_path: str | None = None,
            switched: Callable[[Switch], None] | None = None,
            ) -> tuple[Run, float, list[tuple[str, str]]]:
        """Run one episode; ``record`` receives each observation as it finishes (and may
        return its re-assessment, which ``--replan-below`` reads); ``switched`` each switch
        to another plan, before that plan's first step."""
        t0 = time.perf_counter()
        world, state, ep = self._world(rng)
        self.start, self.switches = state, []
        parsed, runs, steps = self.parsed, [], 0
        while True:
            run, why, n = self._attempt(world, parsed, state, record, episode)
            runs.append(run)
            steps += n
            if why is None or self.recovery is None:
                break
            if len(self.switches) >= self.recovery.max_replans:
                runs.append(_ended(run, f"{why}; the {self.recovery.max_replans} replan(s) "
                                        "are used up"))
                break
            sw = self._replan(why, run.state, steps, sum(r.duration for r in runs), episode)
            if switched is not None:
                switched(sw)
            if sw.task is None:
                runs.append(_ended(run, f"{why}; no plan from the observed state: "
                                        f"{sw.choice.reason}"))
                break
            parsed, state = sw.task, run.state
        wall = time.perf_counter() - t0
        notes: list[tuple[str, str]] = []
        if ep is not None:
            if self.replay is not None and replay_path:
                self.replay.write(ep.world.arena.station, replay_path)
            notes = list(ep.world.errors)
        return _combined(runs), wall, notes

    def _world(self, rng: np.random.Generator) -> tuple[Any, frozenset[Atom], Any]:
        if self.arenas is None:
            from selfassess.assess.training.standin import StandinWorld

            return StandinWorld(self.domain, rng), self.problem.init, None
        ep = self.arenas.episode(self.parsed.target, self.parsed.call.args, self.problem.init,
                                 rng)
        if self.replay is not None:
            self.replay.start(ep.world.arena.station)
        return ep.world, ep.state, ep

    def _attempt(self, world: Any, parsed: Task, state: frozenset[Atom],
                 record: Callable[[Observation], Any], episode: str
                 ) -> tuple[Run, str | None, int]:
        """One plan from ``state``: its run, why to replan (None: do not), its steps."""
        below = self.recovery.below if self.recovery is not None else None
        done: list[tuple[Observation, str]] = []

        def watch(obs: Observation) -> None:
            if getattr(world, "fault", None) is not None:
                # The simulator's failure, not the robot's: kept out of the experience.
                done.append((obs, "simulator-fault"))
                return
            r = record(obs)
            ok = r is None or r.score is None or r.score.outcome == "success"
            done.append((obs, r.score.outcome if r is not None and r.score else "observed"))
            if below is not None and ok and r is not None \
                    and r.outlook.success_probability < below:
                raise _Interrupt(f"P(success from here) {r.outlook.success_probability:.2f} "
                                 f"is below {below:g}")

        interp = Interpreter(self.domain, world, mode=self.mode, record=watch,
                             source="drake" if self.arenas is not None else "standin",
                             episode=episode, tag=self.tag)
        try:
            run = interp.run(parsed.target, parsed.call.args, state)
        except _Interrupt as stop:
            return _interrupted(parsed, interp.state, done, stop.why), stop.why, len(done)
        why = None if run.success else f"{location(run.stop)} failed: {run.reason}"
        return run, why, len(done)

    def _replan(self, why: str, state: frozenset[Atom], step: int, elapsed: float,
                episode: str) -> Switch:
        if self.recovery is None:
            raise ValueError("no recovery to replan with")
        number = len(self.switches) + 1
        how = replace(self.recovery.how, seed=self.recovery.how.seed + number)
        choice = best_from(self.problem, state, how, label=f"replan {number}")
        task = None
        if choice.status == "found":
            from selfassess.planner.engines import to_plan
            from selfassess.planner.planfile import plan_script

            task = script_task(plan_script(to_plan(choice.steps, f"replan {number}"),
                                           self.problem))
        sw = Switch(number, why, step, elapsed, choice, episode, state, task)
        self.switches.append(sw)
        return sw


def _interrupted(parsed: Task, state: frozenset[Atom], done: list[tuple[Observation, str]],
                 why: str) -> Run:
    """The run of a plan stopped after its last observation to replan: its trace rebuilt
    from the observations (the interpreter's was cut short)."""
    children = [Node(o.path.rsplit(" / ", 1)[-1], duration=o.duration, outcome=outcome)
                for o, outcome in done]
    duration = sum(o.duration for o, _ in done)
    trace = Node(parsed.target.name, "interrupted", why, duration, None, children)
    path = (parsed.target.name,)
    return Run(False, duration, state, trace, path, path, f"interrupted: {why}")


def _ended(run: Run, reason: str) -> Run:
    """A zero-length last run that says why the episode ended there."""
    return Run(False, 0.0, run.state, Node("recovery", "failure", reason), run.stop, run.root,
               reason)


def _combined(runs: list[Run]) -> Run:
    """One run of the episode: the only one, or every plan's in turn; it succeeds when the
    last plan does (a plan's success requires the goal), and lasts every plan's steps."""
    if len(runs) == 1:
        return runs[0]
    last = runs[-1]
    duration = sum(r.duration for r in runs)
    trace = Node("recovery", "success" if last.success else "failure", last.reason, duration,
                 None, [r.trace for r in runs])
    return Run(last.success, duration, last.state, trace, last.stop, last.root, last.reason)


def plan_of(parsed: Task) -> dict[str, Any] | None:
    """The plan a task stands for, its script's name and steps, so that a record of its run
    can rebuild it (None for a task)."""
    if not isinstance(parsed.target, Script) or not parsed.target.name.startswith("plan:"):
        return None
    return {"name": parsed.target.name,
            "steps": [str(s) for s in parsed.target.body if isinstance(s, Call)]}


def run_line(label: str, parsed: Task, run: Run, runner: Episodes, observations:
             list[Observation], *, seed: int, episode: str) -> dict[str, Any]:
    """A runs-file line for an executed run (docs/reference/json.md): what ``compare`` reads, and
    what
    ``explain`` needs to score each step: the episode, the state it started in, the plan,
    and every step's observation."""
    from selfassess.assess.engines.interpreter import RunRecord

    return {**RunRecord.of(label, run).to_json(), "reason": run.reason, "mode": runner.mode,
            "backend": runner.backend, "seed": seed, "episode": episode,
            "problem": os.path.abspath(runner.problem.path), "plan": plan_of(parsed),
            "initial_state": sorted(map(str, runner.start)),
            "observations": [o.to_json() for o in observations]}


class Events:
    """Re-assessment during execution: a :class:`~selfassess.assess.monitor.Monitor` per
    episode, its events written as JSON Lines (each on disk before the next action) and a
    live line on standard error; ``path`` None: re-assessed (for ``--replan-below``), not
    written."""

    def __init__(self, path: str | None, problem: Problem, parsed: Task, db: str | None, *,
                 mode: str, runs: int, seed: int, alerts: Any,
                 say: Callable[[str], None] | None = None,
                 pooling: Pooling = DEFAULT_POOLING) -> None:
        from selfassess.assess import LearnedModel, load_experience, require_estimates

        experience = load_experience(db, problem.domain)
        self.model = LearnedModel(problem.domain, experience.statistics, problem.objects,
                                  pooling=pooling)
        require_estimates(self.model, parsed.target, experience)
        self.problem, self.parsed = problem, parsed
        self.mode, self.runs, self.seed, self.alerts = mode, runs, seed, alerts
        self.say = say  # the live lines (None: none)
        self.live = say is not None
        self.path = path
        # Held open for the run: an event is written (and synced) as each action ends.
        self._out: Any = None
        if path == "-":
            self._out = sys.stdout
        elif path is not None:
            self._out = builtins.open(path, "a", encoding="utf-8")  # noqa: SIM115
        self.monitor: Any = None
        self.count = 0

    def begin(self, start: frozenset[Atom], episode: str, parsed: Task | None = None) -> None:
        """A new episode that starts in ``start`` (or, with ``parsed``, the plan a switch
        continues it with): its assessment is event 0."""
        from selfassess.assess.monitor import Monitor

        task = parsed or self.parsed
        self.monitor = Monitor(self.problem, task.target, task.call.args,
                               self.model, mode=self.mode,  # type: ignore[arg-type]
                               runs=self.runs, seed=self.seed, alerts=self.alerts,
                               episode=episode, start=start)
        self._emit(self.monitor.start)

    def observe(self, obs: Observation) -> Any:
        """One executed action: re-assess, write the event, show the line; returns the
        :class:`~selfassess.assess.monitor.Reassessment`."""
        r = self.monitor.observe(obs)
        self._emit(r)
        return r

    def switch(self, sw: Switch) -> None:
        """A switch to another plan: its ``"switch"`` entry, then (when there
        is a plan) the new plan's assessment from there, monitored from now on."""
        self._write(sw.to_json())
        if self.say is not None:
            self.say(f"  {sw.line()}")
        if sw.task is not None:
            self.begin(sw.state, sw.episode, sw.task)

    def _write(self, doc: dict[str, Any]) -> None:
        if self._out is None:
            return
        self._out.write(json.dumps(finite(doc), allow_nan=False) + "\n")
        self._out.flush()
        if self.path != "-":
            os.fsync(self._out.fileno())

    def _emit(self, r: Any) -> None:
        self._write(r.to_json())
        self.count += 1
        if self.say is not None:
            where = r.observation.path.rsplit(" / ", 1)[-1] if r.observation else "start"
            self.say(f"  [{r.step}] {where}: {r.line()}")

    def close(self) -> None:
        """Close the events file."""
        if self._out is not None and self.path != "-":
            self._out.close()


def recovery_of(recover: str, below: float | None, max_replans: int, how: Replanner
                ) -> Recovery | None:
    """The :class:`Recovery` the options ask for (None: --recover none)."""
    if recover == "none":
        if below is not None:
            raise TaskError("replanning below a probability (--replan-below) needs "
                            "recovery by replanning (--recover replan)")
        return None
    return Recovery(how, below, max_replans)


def append_run(path: str, record: dict[str, Any]) -> None:
    # One line a run, on disk before the next episode starts.
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record, allow_nan=False) + "\n")
        f.flush()
        os.fsync(f.fileno())


@dataclass(frozen=True)
class ExecuteSpec:
    """What builds ``execute``'s episodes, by name only, so that a worker process (or a Ray
    actor) builds them again as this process does: the domain and problem files, the task
    or the plan file, the world and the semantics, the seed and the ``stamp`` that names
    the episodes, where observations are recorded (``db``) and what re-assessments and
    replans learn from (``experience``), the recovery, the monitor's runs and alerts, and
    the model's pooling."""

    domain_path: str | None
    problem_path: str | None
    task: str | None
    plan: str | None
    label: str
    backend: str
    mode: Mode
    tag: str
    seed: int
    stamp: str
    db: str | None
    experience: str | None
    recover: str
    replan_below: float | None
    max_replans: int
    monitor_runs: int
    surprise: float
    duration_percentile: float
    alert_below: float | None
    alert_drop: float
    deadline: float | None
    save_runs: bool
    pooling: Pooling

    def episode(self, i: int) -> str:
        """The name of episode ``i``."""
        return f"execute-{self.backend}-{self.seed}-{i}-{self.stamp}"


def recovery_and_events(spec: ExecuteSpec, problem: Problem, parsed: Task,
                        events_path: str | None, say: Callable[[str], None] | None = None
                        ) -> tuple[Recovery | None, Events | None]:
    """The recovery the options ask for, and the re-assessment (None: neither --events nor
    --replan-below asks for one)."""
    cannot: frozenset[str] = frozenset()
    if spec.backend == "drake":
        from selfassess.drake_arena.executors import REGISTRY

        cannot = frozenset(a for a in problem.domain.actions if a not in REGISTRY)
    recovery = recovery_of(spec.recover, spec.replan_below, spec.max_replans,
                           Replanner(spec.experience, without=cannot, runs=spec.monitor_runs,
                                     seed=spec.seed, mode=spec.mode, pooling=spec.pooling))
    if events_path is None and spec.replan_below is None:
        return recovery, None
    from selfassess.assess.model.deviation import Thresholds
    from selfassess.assess.monitor import Alerts

    alerts = Alerts(Thresholds(spec.surprise, spec.duration_percentile), spec.alert_below,
                    spec.alert_drop, spec.deadline)
    return recovery, Events(events_path, problem, parsed, spec.experience, mode=spec.mode,
                            runs=spec.monitor_runs, seed=spec.seed, alerts=alerts,
                            say=say if events_path is not None else None,
                            pooling=spec.pooling)


@dataclass(frozen=True)
class Finished:
    """An executed episode, as the process that records it needs it: its run, its
    observations, its document (``selfassess.execution/1`` with its episode and
    switches), its ``--save-runs`` line (None: not asked for) and its switches' lines."""

    index: int
    run: Run
    observations: list[Observation]
    doc: dict[str, Any]
    line: dict[str, Any] | None
    switches: list[str]
    label: str = ""  # the task's or the plan file's, as the episode's lines name it


def episode(spec: ExecuteSpec, parsed: Task, runner: Episodes, events: Events | None,
             i: int, *, record: Callable[[Observation], Any] | None = None,
             say: Callable[[str], None] | None = None,
             replay_path: str | None = None) -> Finished:
    """Execute episode ``i``, seeded by (seed, i); ``record`` gets each observation as it
    finishes, ``say`` each switch's line as it happens (unless a live event line says it)."""
    episode = spec.episode(i)
    seen: list[Observation] = []

    def observed(obs: Observation) -> Any:
        if record is not None:
            record(obs)  # committed before the next action starts
        r = None
        if events is not None:
            if not seen:  # the episode's start state is known once it runs
                events.begin(runner.start, episode)
            r = events.observe(obs)
        seen.append(obs)
        return r

    def switched(sw: Switch) -> None:
        if events is not None:
            if not seen:
                events.begin(runner.start, episode)
            events.switch(sw)
        if say is not None and (events is None or not events.live):
            say(f"  {sw.line()}")  # else the live line said it

    run, wall, notes = runner.run(np.random.default_rng([spec.seed, i]), record=observed,
                                  episode=episode, replay_path=replay_path,
                                  switched=switched)
    if events is not None and not seen:  # nothing ran: the start is all there is
        events.begin(runner.start, episode)
    line = run_line(spec.label, parsed, run, runner, seen, seed=spec.seed,
                    episode=episode) if spec.save_runs else None
    doc = execution_json(spec.label, spec.backend, spec.seed, spec.mode, run, wall, seen,
                         spec.db, replay_path, notes)
    doc["episode"] = episode
    doc["switches"] = [sw.to_json() for sw in runner.switches]
    return Finished(i, run, seen, doc, line, [f"  {sw.line()}" for sw in runner.switches],
                    spec.label)


@dataclass(frozen=True)
class Worker:
    """A worker's state, built once: its runner (a Drake arena's stations with it) and
    its re-assessment."""

    spec: ExecuteSpec
    parsed: Task
    runner: Episodes
    events: Events | None


def init_worker(spec: ExecuteSpec) -> Worker:
    """A worker's runner and re-assessment, built once from the spec."""
    _, problem = load(spec.domain_path, spec.problem_path)
    parsed = task_of(spec.task, spec.plan, problem)
    recovery, events = recovery_and_events(spec, problem, parsed, None)
    return Worker(spec, parsed, Episodes(problem.domain, problem, parsed,
                                          backend=spec.backend, mode=spec.mode, tag=spec.tag,
                                          recovery=recovery), events)


def work(w: Worker, i: int) -> Finished:
    return episode(w.spec, w.parsed, w.runner, w.events, i)


