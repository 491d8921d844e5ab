"""The main job, end to end (``selfassess run``, :func:`selfassess.run_job`).

1. plan: k candidate plans for the problem's goal (the FetchIt! assemble goal by default),
   with only the actions the Drake arena can execute;
2. rank: each candidate assessed from the robot's experience and ranked;
3. execute: the chosen plan in the Drake arena, every primitive recorded as it finishes,
   with a replay written;
4. update: the chosen plan assessed again from the experience that now holds this run;
5. compare: how the run sits in what was expected of it.

The experience lives in a database that grows with every run (``--db``, else
``$SELFASSESS_DB``, else the user data directory's); a new one starts from the embedded
training, so the first run already knows what the training taught.

Each run draws a fresh seed unless ``--seed`` repeats one. An episode is named by what
determines it physically (:func:`episode_id`), so a repeat is recognised: it is executed,
but its observations are not recorded again, and the experience counts each physical
episode once. Each run's outputs go to a directory of their own under ``--out``, with
``latest`` pointing at the last one finished.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import json
import os
import secrets
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Literal, TypeAlias

from selfassess.domains.errors import ExperienceError, TaskError
from selfassess.domains.files import claim_dir, json_text, write_text
from selfassess.domains.identity import DomainTag, domain_tag
from selfassess.domains.model import Atom, Domain, Problem
from selfassess.domains.tasks import Task, script_task
from selfassess.executive.loading import load
from selfassess.executive.options import Recover

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import Mode, Run
    from selfassess.assess.model.pooling import Pooling
    from selfassess.assess.registry import EngineName
    from selfassess.executive.rank import Ranking


SCHEMA = "selfassess.run-report/1"
By: TypeAlias = Literal["success", "time", "reward"]


class Progress:
    """What the job says as it goes; this one says nothing. The CLI's prints each step as
    ``[N/5] text`` and each line below it indented, with a bar while the plans are
    assessed."""

    def step(self, number: int, text: str) -> None:
        """Step ``number`` of five begins."""

    def line(self, text: str) -> None:
        """A line of the current step."""

    def note(self, text: str) -> None:
        """Something done differently from the usual (a grounder that failed)."""

    @contextlib.contextmanager
    def assessing(self, total: int) -> Iterator[Callable[[int], None]]:
        """Around the ranking's assessments: called with how many plans are done."""
        yield lambda _done: None


@dataclass(frozen=True)
class RunReport:
    """What the main job did: ``report`` (``report.json``'s document,
    ``selfassess.run-report/1``, docs/reference/json.md), the ranking it chose from, the
    executed run, its directory and the ``latest`` link that points there."""

    report: dict[str, Any]
    ranking: Ranking
    run: Run
    directory: str
    latest: str

    @property
    def success(self) -> bool:
        """Whether the executed plan succeeded."""
        return bool(self.run.success)

    def to_json(self) -> dict[str, Any]:
        """``report.json``'s document."""
        return self.report


def _atomic(path: str, text: str) -> None:
    write_text(path, text, os.path.basename(path))


def episode_id(seed: int, steps: list[str], *, mode: str, recovery: tuple[Any, ...],
               start: frozenset[Atom], domain: DomainTag) -> str:
    """The id of the physical episode a run executes: ``run-s<seed>-<12 hex>``, the hex a
    SHA-256 digest of what else determines it (the plan's steps, the semantics, the
    recovery settings, the initial state, the domain). With ``--recover replan`` the plans
    after a switch are chosen from the experience as it then stands, so a repeat can go
    otherwise after its first switch; everything up to it is the same episode."""
    what = {"steps": steps, "mode": mode, "recovery": list(recovery),
            "start": sorted(map(str, start)), "domain": [domain.name, domain.fingerprint]}
    digest = hashlib.sha256(json.dumps(what, sort_keys=True).encode()).hexdigest()[:12]
    return f"run-s{seed}-{digest}"


def claim_run_dir(parent: str, name: str) -> str:
    """A new directory for one run's outputs, ``PARENT/NAME`` (``NAME-2``, ``NAME-3``, ...
    when taken, as by a repeat): ``os.mkdir`` either creates it or fails, so no two runs
    ever write into one, and nothing earlier is overwritten."""
    os.makedirs(parent, exist_ok=True)
    for i in itertools.count(1):
        path = os.path.join(parent, name if i == 1 else f"{name}-{i}")
        try:
            os.mkdir(path)
            return path
        except FileExistsError:
            continue
    raise AssertionError("unreachable")  # itertools.count never ends


def point_latest(parent: str, run_dir: str) -> str:
    """Point ``PARENT/latest`` at ``run_dir`` (a relative symbolic link), replaced in one
    step: a reader sees the old link or the new one, never none."""
    latest = os.path.join(parent, "latest")
    tmp = os.path.join(parent, f".latest-{os.getpid()}-{uuid.uuid4().hex[:8]}")
    os.symlink(os.path.relpath(run_dir, parent), tmp)
    os.replace(tmp, latest)
    return latest


def seeded_store(path: str, domain: Domain) -> tuple[Any, int]:
    """The experience database at ``path``, recording for ``domain``; when it holds nothing
    yet, it is first filled with the embedded training (if that is this domain's). Returns
    the store and how many observations were seeded."""
    from selfassess.assess.experience.databases import open_store as opened
    from selfassess.assess.experience.loading import embedded

    store = opened(path, domain=domain_tag(domain))
    seeded = 0
    if store.count() == 0:
        seeded, _ = store.add_many(embedded("default", domain).observations)
    return store, seeded


def run_job(*, out_dir: str = "selfassess-run", db: str | os.PathLike[str] | None = None,
            k: int = 5, planner: str = "pyperplan", by: By = "success", runs: int = 10_000,
            seed: int | None = None, mode: Mode = "strict", replay: bool = True,
            engine: EngineName = "vector", recover: Recover = "none",
            replan_below: float | None = None, max_replans: int = 3,
            domain: str | os.PathLike[str] | None = None,
            problem: str | os.PathLike[str] | None = None,
            pooling: Pooling = "partial", progress: Progress | None = None) -> RunReport:
    """The main job: ``k`` candidate plans for the problem's goal with only the actions the
    Drake arena can execute, ranked ``by`` from the experience in ``db`` (``runs``
    Monte-Carlo runs each), the chosen plan executed in the arena with every observation
    recorded into ``db`` as it finishes and the rest re-assessed after each, the plan
    assessed again from the experience that now holds the run, and the run compared with
    what was expected. ``db`` (default ``$SELFASSESS_DB``, else the user data directory's
    database) starts from the embedded training when new; ``seed`` None draws one. The
    files go to ``out_dir``/EPISODE/ (``ranking.html``, ``plan.plan``, ``replay.html``,
    ``events.jsonl``, ``run.html``, ``report.json``); ``progress`` hears each step.
    ``domain`` and ``problem`` are files (the bundled FetchIt! domain and its problem by
    default); ``pooling`` is how every model of the run is learned."""
    from selfassess.assess.experience.loading import EMBEDDED, default_db_path
    from selfassess.drake_arena.executors import check_registry

    if recover == "none" and replan_below is not None:
        raise TaskError("replanning below a probability (--replan-below) needs recovery by "
                        "replanning (--recover replan)")
    the_domain, the_problem = load(os.fspath(domain) if domain is not None else None,
                                   os.fspath(problem) if problem is not None else None)
    check_registry(the_domain)
    path = os.fspath(db) if db is not None else (os.environ.get("SELFASSESS_DB")
                                                 or default_db_path())
    if path in EMBEDDED:
        raise ExperienceError(f"the embedded experience '{path}' is read-only and the run "
                              "records into its database: give a file (a new one starts "
                              "from the embedded training)")
    job = _Job(the_domain, the_problem, path, out_dir, k=k, planner=planner, by=by, runs=runs,
               seed=secrets.randbelow(2**31) if seed is None else seed, drawn=seed is None,
               mode=mode, replay=replay, engine=engine,
               recovery=(recover, replan_below, max_replans), pooling=pooling,
               say=progress or Progress())
    # OUT is this run's until it ends: two runs into one --out at once could claim one
    # episode twice (a repeated seed) before either has recorded it.
    with claim_dir(out_dir, "the run's files"):
        store, seeded = seeded_store(path, the_domain)
        with contextlib.closing(store):
            return job.run(store, seeded)


@dataclass
class _Job:
    """One run of the main job: its settings, then what each step found."""

    domain: Domain
    problem: Problem
    path: str  # the experience database it learns from and records into
    out_dir: str
    k: int
    planner: str
    by: By
    runs: int
    seed: int
    drawn: bool
    mode: Mode
    replay: bool
    engine: EngineName
    recovery: tuple[str, float | None, int]
    pooling: Pooling
    say: Progress

    def run(self, store: Any, seeded: int) -> RunReport:
        """Plan and rank, execute the chosen plan, learn and compare; write the report."""
        from selfassess.assess.experience.rows import redact

        ranking, before_n = self._rank(seeded)
        chosen = ranking.entries[0]
        recover = self.recovery[0]
        episode = episode_id(self.seed, chosen.steps, mode=self.mode,
                             recovery=self.recovery if recover != "none" else (recover,),
                             start=self.problem.init, domain=domain_tag(self.domain))
        # A repeat of an episode the experience holds is executed (the user asked for it)
        # but not recorded: one physical episode counted twice would bias what is learned.
        recording = not store.has_episode(episode)
        run_dir = claim_run_dir(self.out_dir, episode)
        self._write_ranking(ranking, run_dir)
        ex = self._execute(chosen, store, episode, recording, run_dir)
        update, cmp = self._learn(chosen, ex, episode, recording, before_n)
        report = {
            "schema": SCHEMA, "goal": self.goal, "problem": os.path.abspath(self.problem.path),
            "database": redact(self.path), "seeded": seeded, "seed": self.seed,
            "recorded": recording, "directory": run_dir,
            "ranking": _ranking_json(ranking), "chosen": chosen.number,
            "plan_file": ex.plan_path, "episode": episode, "replay": ex.replay_path,
            "events": ex.events_path, "timeline": ex.run_page,
            "execution": ex.to_json(self.mode), "update": update, "comparison": cmp,
        }
        _atomic(os.path.join(run_dir, "report.json"), json_text(report))
        latest = point_latest(self.out_dir, run_dir)
        self.say.line(f"      wrote {os.path.join(run_dir, 'report.json')}; {latest} points "
                      "there")
        return RunReport(report, ranking, ex.run, run_dir, latest)

    @property
    def goal(self) -> str:
        return f"the goal of {os.path.basename(self.problem.path)}"

    @property
    def cannot(self) -> frozenset[str]:
        """The domain's actions the arena cannot execute."""
        from selfassess.drake_arena.executors import REGISTRY

        return frozenset(a for a in self.domain.actions if a not in REGISTRY)

    def _rank(self, seeded: int) -> tuple[Ranking, int]:
        """Steps 1 and 2: the candidates, and their ranking from the experience."""
        from selfassess.assess import load_experience
        from selfassess.executive.candidates import plan_candidates
        from selfassess.executive.rank import Options, rank

        say, cannot = self.say, self.cannot
        say.step(1, f"planning: {self.k} candidate plans for {self.goal} ({self.planner}"
                 + (f"; without {', '.join(sorted(cannot))}, which the arena cannot "
                    "execute" if cannot else "") + ")")
        planned = plan_candidates(self.problem, k=self.k, planner=self.planner,
                                  without=cannot, notes=say.note).found(self.problem)
        found, info = planned.candidates, planned.account
        say.line(f"      {len(found.plans)} plan(s) in {found.seconds:.1f} s "
                 f"({found.searches} search(es))")
        experience = load_experience(self.path, self.domain)
        say.step(2, f"ranking them by {self.by}, {self.runs} simulated runs each, from "
                 f"{experience.description}"
                 + (f"; {seeded} of them seeded from the embedded training" if seeded
                    else ""))
        with say.assessing(len(found.plans)) as step:
            ranking = rank(self.problem, list(found.plans), experience,
                           opts=Options(self.by), runs=self.runs, seed=self.seed,
                           mode=self.mode, task=self.goal, planner=info, progress=step,
                           engine=self.engine, pooling=self.pooling)
        return ranking, len(experience.observations)

    def _write_ranking(self, ranking: Ranking, run_dir: str) -> None:
        from selfassess.executive import ranking_report as render

        _atomic(os.path.join(run_dir, "ranking.html"), render.page(ranking))
        # The table and the reason for the choice; the plans' steps are in ranking.html.
        for line in render.text(ranking).split("\n\nplan ")[0].splitlines():
            self.say.line(f"      {line}" if line else "")
        self.say.line(f"      wrote {os.path.join(run_dir, 'ranking.html')}")

    def _execute(self, chosen: Any, store: Any, episode: str, recording: bool,
                 run_dir: str) -> _Executed:
        """Step 3: the chosen plan in the Drake arena, recorded and re-assessed as it goes."""
        from selfassess.assess.monitor import Alerts
        from selfassess.executive.episodes import Episodes, Events, Replay, recovery_of
        from selfassess.executive.replan import Replanner
        from selfassess.planner import write_plan
        from selfassess.planner.engines import to_plan
        from selfassess.planner.planfile import plan_script

        say = self.say
        plan = to_plan(chosen.candidate.steps, f"candidate {chosen.number}")
        plan_path = os.path.join(run_dir, "plan.plan")
        write_plan(plan, plan_path)
        parsed = script_task(plan_script(plan, self.problem))
        replay_path = os.path.join(run_dir, "replay.html") if self.replay else None
        say.step(3, f"executing plan {chosen.number} ({len(chosen.candidate.steps)} steps, "
                 f"written to {plan_path}) in the Drake arena, seed {self.seed}"
                 + (f" (drawn; '--seed {self.seed}' repeats this run)" if self.drawn
                    else ""))
        if not recording:
            say.line(f"      {_repeat(episode)}")
        recover, below, most = self.recovery
        # Replans plan as step 1 did, and rank from the experience as it grows.
        recovery = recovery_of(recover, below, most,
                               Replanner(self.path, self.planner, self.k, self.cannot,
                                         self.runs, self.seed, self.mode,
                                         pooling=self.pooling))
        runner = Episodes(self.domain, self.problem, parsed, backend="drake", mode=self.mode,
                          tag="train", replay=Replay() if self.replay else None,
                          recovery=recovery)
        # After every action, the rest of the plan re-assessed from where the robot is.
        events_path = os.path.join(run_dir, "events.jsonl")
        events = Events(events_path, self.problem, parsed, self.path, mode=self.mode,
                        runs=self.runs, seed=self.seed, alerts=Alerts(),
                        pooling=self.pooling)
        ex = _Executed(parsed, plan_path, replay_path, events_path, runner)
        ex.execute(self.seed, episode, store if recording else None, events, say,
                   len(chosen.candidate.steps))
        ex.run_page = _timeline(events_path, run_dir)
        ex.tell(chosen.number, say)
        return ex

    def _learn(self, chosen: Any, ex: _Executed, episode: str, recording: bool,
               before_n: int) -> tuple[dict[str, Any], dict[str, Any]]:
        """Steps 4 and 5: the plan assessed again from the experience that now holds the
        run, and the run against what was expected of it."""
        from selfassess.assess import assess, load_experience
        from selfassess.assess.experience.rows import redact
        from selfassess.assess.reports.compare import one_run

        say, seen = self.say, ex.seen
        after = load_experience(self.path, self.domain)
        again = assess(self.problem, ex.parsed.target, (), after, runs=self.runs,
                       seed=self.seed, mode=self.mode, label=f"plan {chosen.number}",
                       engine=self.engine, pooling=self.pooling,
                       common_random_numbers=True)  # as the ranking drew: only learning differs
        p0 = chosen.scored.assessment.success_probability
        p1 = again.assessment.success_probability
        say.step(4, f"learning: {len(seen)} observation(s) recorded into {redact(self.path)} "
                 f"(episode {episode}); {before_n} → {before_n + len(seen)} observations"
                 if recording else f"learning: nothing recorded into {redact(self.path)}, "
                 f"{len(after.observations)} observations: {_repeat(episode)}")
        say.line(f"      plan {chosen.number}'s P(success), same random numbers: "
                 f"{p0:.4f} → {p1:.4f}")
        expected = chosen.scored.simulation.records(f"plan {chosen.number}")
        cmp = one_run(expected, ex.actual(chosen.number))
        say.step(5, "expected against actual for this run")
        for line in _one_run_lines(cmp):
            say.line(f"      {line}")
        update = {"observations_before": before_n,
                  # This run's own records: another run's are not this one's doing.
                  "observations_after": before_n + len(seen),
                  "success_probability_before": p0, "success_probability_after": p1}
        return update, cmp


@dataclass
class _Executed:
    """Step 3's episode: the plan as a task, its files, the runner, and what it did."""

    parsed: Task
    plan_path: str
    replay_path: str | None
    events_path: str
    runner: Any
    seen: list[Any] = field(default_factory=list)
    run: Any = None
    wall: float = 0.0
    notes: list[tuple[str, str]] = field(default_factory=list)
    run_page: str = ""

    def execute(self, seed: int, episode: str, store: Any, events: Any, say: Progress,
                total: int) -> None:
        """Run the episode: each observation recorded into ``store`` (None: not recorded)
        before the next action starts, so that a crash loses none, and re-assessed."""
        import numpy as np

        runner, seen = self.runner, self.seen
        steps = [total]

        def record(obs: Any) -> Any:
            if store is not None:
                store.add(obs)
            if not seen:
                events.begin(runner.start, episode)
            seen.append(obs)
            r = events.observe(obs)
            say.line(f"      {len(seen):>3}/{steps[0]} {obs.action}({', '.join(obs.args)})  "
                     f"{obs.duration:.1f} s   {r.line()}")
            return r

        def switched(sw: Any) -> None:
            if not seen:
                events.begin(runner.start, episode)
            events.switch(sw)
            steps[0] = len(seen) + len(sw.choice.steps)
            say.line(f"      {sw.line()}")

        try:
            self.run, self.wall, self.notes = runner.run(
                np.random.default_rng([seed, 0]), record=record, episode=episode,
                replay_path=self.replay_path, switched=switched)
            if not seen:
                events.begin(runner.start, episode)
        finally:
            events.close()

    def actual(self, number: int) -> Any:
        """The run as a record to compare with the expected runs."""
        from selfassess.assess.engines.interpreter import RunRecord

        return RunRecord.of(f"plan {number}", self.run)

    def tell(self, number: int, say: Progress) -> None:
        """The outcome, the trace and the files written."""
        from selfassess.executive.episodes import trace_lines

        done = self.run
        verdict = "success" if done.success else \
            f"failure at {self.actual(number).failure_location}: {done.reason}"
        say.line(f"      {verdict}; {done.duration:.1f} s simulated in {self.wall:.1f} s")
        for line in trace_lines(done.trace)[1:]:
            say.line(f"      {line}")
        if self.replay_path:
            say.line(f"      wrote {self.replay_path} (opens offline in a browser)")
        say.line(f"      wrote {self.run_page} (P(success) and the expected finish over the "
                 "run)")

    def to_json(self, mode: str) -> dict[str, Any]:
        """The report's ``execution``."""
        from selfassess.executive.episodes import plan_of

        done = self.run
        return {"success": done.success, "duration": done.duration,
                "wall_seconds": self.wall,
                "failure_location": self.actual(0).failure_location,
                "reason": done.reason, "observations": len(self.seen),
                "skill_errors": [{"location": a, "message": b} for a, b in self.notes],
                # What 'selfassess explain' scores the run's steps with.
                "mode": mode, "plan": plan_of(self.parsed),
                "initial_state": sorted(map(str, self.runner.start)),
                "steps": [o.to_json() for o in self.seen],
                "switches": [sw.to_json() for sw in self.runner.switches]}


def _ranking_json(ranking: Ranking) -> dict[str, Any]:
    from selfassess.executive.rank import to_json

    return to_json(ranking)


def _timeline(events_path: str, run_dir: str) -> str:
    from selfassess.executive.timeline import write_page

    return write_page(events_path, run_dir)


def _repeat(episode: str) -> str:
    return (f"episode {episode} is already in the experience: this repeat is executed but "
            "not recorded, so one physical episode is not counted twice")


def _one_run_lines(cmp: dict[str, Any]) -> list[str]:
    exp = cmp["expected"]
    lo, hi = exp["success_interval"]
    act = cmp["actual"]
    lines = [f"expected: success {exp['success_probability']:.3f} (95% {lo:.3f}–{hi:.3f}), "
             f"{exp['duration']['mean']:.1f} ± {exp['duration']['std']:.1f} s",
             "actual:   " + ("success" if act["success"] else
                             f"failure at {act['failure_location']}")
             + f", {act['duration']:.1f} s"]
    p = cmp["outcome_probability"]
    rank = cmp["outcome_rank"]
    if rank is None:
        lines.append("no simulated run ended this way: the experience had not seen it coming")
    else:
        lines.append(f"the expected runs gave this outcome probability {p:.3f} "
                     f"({_ordinal(rank)} most likely of {cmp['outcomes']} outcomes)")
    among = "expected runs with this outcome" if cmp["duration_compared_with"] == \
        "runs with the same outcome" else "all expected runs"
    lines.append(f"its duration is at the {_ordinal(round(100 * cmp['duration_percentile']))} "
                 f"percentile of {among}")
    return lines


def _ordinal(n: int) -> str:
    suffix = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{suffix}"
