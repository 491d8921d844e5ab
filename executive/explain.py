"""After a run, how what happened sat in what was expected (``selfassess explain``).

For each executed step, the probability the learned model gave to the outcome seen and the
duration's percentile among that outcome's durations (:mod:`selfassess.assess.model.deviation`);
the first step that deviated; and whether the failure was foreseen: its rank and
probability among the failure locations of the task simulated from the state the run
started in, with the same experience. The experience is the robot's as it was before the
run: observations of the run's own episode are left out.

It reads a runs file written by ``selfassess execute --save-runs`` (one run a line) or the
``report.json`` of ``selfassess run``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from selfassess.assess.engines.interpreter import RunRecord
from selfassess.assess.experience.observation import json_lines, observation_from_json
from selfassess.assess.model.deviation import StepScore, Thresholds, first_deviation, score_steps
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.assess.reports.compare import read_runs
from selfassess.domains.errors import ExperienceError, Position, TaskError
from selfassess.domains.model import Call, Domain, Problem
from selfassess.domains.tasks import Task, parse_task, script_task
from selfassess.domains.whatif import read_atom

if TYPE_CHECKING:
    from selfassess.assess import Experience, Scored

SCHEMA = "selfassess.explain/1"
REPORT_SCHEMA = "selfassess.run-report/1"
OLD = ("it was written by an older selfassess, or holds simulated runs ('assess "
       "--save-runs'); record runs with 'selfassess execute --save-runs FILE' or 'selfassess "
       "run'")


@dataclass(frozen=True)
class Executed:
    """One executed run as a runs file or a report records it."""

    record: RunRecord
    reason: str | None
    mode: str
    episode: str | None
    problem: str | None
    plan: dict[str, Any] | None
    initial_state: tuple[str, ...] | None
    observations: tuple[dict[str, Any], ...]
    pos: Position


def read_executed(path: str) -> list[Executed]:
    """The executed runs of a runs file or of a ``report.json``, every field checked; a
    file without the steps' observations is an error that says where it came from."""
    report = _whole_json(path)
    if report is not None:
        return [_from_report(report, path)]
    lines = list(json_lines(path, "runs file"))
    for pos, rec in lines:  # first: is this a file explain can read at all?
        if isinstance(rec, dict) and "observations" not in rec:
            raise ExperienceError(f"this run has no step observations: {OLD}", pos)
    return [_executed(record, rec, rec["observations"], pos)
            for record, (pos, rec) in zip(read_runs(path), lines, strict=True)]


def _whole_json(path: str) -> dict[str, Any] | None:
    """The file as one JSON object with a run report's schema, else None (a runs file)."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None  # json_lines reports what is wrong with it, line by line
    return doc if isinstance(doc, dict) and doc.get("schema") == REPORT_SCHEMA else None


def _from_report(doc: dict[str, Any], path: str) -> Executed:
    pos = Position(path, 1, 1)
    ex = doc.get("execution")
    if not isinstance(ex, dict) or "steps" not in ex:
        raise ExperienceError(f"this report has no step observations: {OLD}", pos)
    duration = ex.get("duration")
    if not isinstance(ex.get("success"), bool) or isinstance(duration, bool) or \
            not isinstance(duration, int | float):
        raise ExperienceError("the report's execution has no boolean 'success' and numeric "
                              "'duration'", pos)
    actual = (doc.get("comparison") or {}).get("actual") or {}
    stop = str(ex.get("failure_location") or "success")
    record = RunRecord(str(actual.get("task", f"plan {doc.get('chosen')}")), ex["success"],
                       float(duration), stop, str(actual.get("root_cause") or stop))
    return _executed(record, {**ex, "episode": doc.get("episode"),
                              "problem": doc.get("problem")}, ex["steps"], pos)


def _executed(record: RunRecord, rec: dict[str, Any], steps: Any, pos: Position) -> Executed:
    for key in ("reason", "mode", "episode", "problem"):
        if rec.get(key) is not None and not isinstance(rec[key], str):
            raise ExperienceError(f"field '{key}' must be a string or null", pos)
    if not isinstance(steps, list) or not all(isinstance(o, dict) for o in steps):
        raise ExperienceError("the run's step observations must be a list of objects", pos)
    state = rec.get("initial_state")
    if state is not None and not _strings(state):
        raise ExperienceError("field 'initial_state' must be a list of atoms", pos)
    return Executed(record, rec.get("reason"), str(rec.get("mode") or "strict"),
                    rec.get("episode"), rec.get("problem"), _plan(rec.get("plan"), pos),
                    tuple(state) if state is not None else None, tuple(steps), pos)


def _strings(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(v, str) for v in value)


def _plan(plan: Any, pos: Position) -> dict[str, Any] | None:
    """A run's ``plan``: null, or ``{name, steps}`` with its steps as calls."""
    if plan is not None and not (isinstance(plan, dict) and isinstance(plan.get("name"), str)
                                 and _strings(plan.get("steps")) and plan["steps"]):
        raise ExperienceError("field 'plan' must be null or {name, steps} with its steps as a "
                              "list of calls", pos)
    return plan


def _problem(run: Executed, domain: Domain, problem_path: str | None,
             read: Callable[[str], Problem]) -> Problem:
    """The problem the run was of (``--problem``, else the one it recorded, else the
    domain's default), starting in the state the run started in."""
    path = problem_path or run.problem or domain.default_problem
    if path is None:
        raise TaskError("the run names no problem and the domain no default: give a "
                        "problem file (--problem FILE)")
    problem = read(path)
    if run.initial_state is None:
        return problem
    try:
        init = frozenset(read_atom(a) for a in run.initial_state)
    except TaskError as exc:
        raise ExperienceError(f"the run's initial state: {exc.message}", run.pos) from None
    return replace(problem, init=init)


def _task(run: Executed, problem: Problem) -> Task:
    """The task the run executed: its task, or its plan rebuilt as the same script."""
    from selfassess.planner import Plan, plan_script

    if run.plan is None:
        return parse_task(run.record.task, problem, source=run.pos.path)
    name = str(run.plan.get("name", "plan:plan"))
    steps = tuple(Call(t.call.name, t.call.args, run.pos) for t in
                  (parse_task(s, problem, source=run.pos.path) for s in run.plan["steps"]))
    return script_task(plan_script(Plan(steps, name.removeprefix("plan:")), problem))


def explain_run(run: Executed, domain: Domain, experience: Experience, *,
                problem_path: str | None, read: Callable[[str], Problem],
                thresholds: Thresholds, runs: int, seed: int, engine: str,
                pooling: Pooling = DEFAULT_POOLING) -> tuple[dict[str, Any], list[StepScore]]:
    """The explanation of one executed run, as its JSON ``runs`` entry (docs/reference/json.md), and
    the scores of its steps. ``read`` reads a problem file of the domain."""
    from selfassess.assess import MODES, assess
    from selfassess.assess.model.learned import LearnedModel

    if run.mode not in MODES:
        raise ExperienceError(f"unknown mode '{run.mode}'; valid: {', '.join(MODES)}", run.pos)
    problem = _problem(run, domain, problem_path, read)
    task = _task(run, problem)
    observed = [observation_from_json(o, domain, run.pos) for o in run.observations]
    before = tuple(o for o in experience.observations
                   if run.episode is None or o.episode != run.episode)
    model = LearnedModel(domain, before, problem.objects, pooling=pooling)
    scores = score_steps(model, observed, thresholds)
    first = first_deviation(scores)
    scored = assess(problem, task.target, task.call.args,
                    replace(experience, observations=before), runs=runs, seed=seed,
                    mode=run.mode, model=model, engine=engine)
    return {
        "task": run.record.task if run.plan else str(task), "episode": run.episode,
        "mode": run.mode, "success": run.record.success, "duration": run.record.duration,
        "failure_location": run.record.failure_location, "root_cause": run.record.root_cause,
        "reason": run.reason, "experience": experience.description,
        "left_out": len(experience.observations) - len(before),
        "steps": [s.to_json() for s in scores],
        "first_deviation": None if first is None else {"step": first + 1,
                                                       **scores[first].to_json()},
        "expected": _expected(scored, run.record, runs, seed),
    }, scores


def _expected(scored: Scored, actual: RunRecord, runs: int, seed: int) -> dict[str, Any]:
    """Where the simulated runs put the actual outcome: its probability, and for a failure
    its rank among the failure locations (None: no simulated run failed there)."""
    from selfassess.assess.reports.compare import one_run

    cmp = one_run(scored.simulation.records(actual.task), actual)
    locations = list(cmp["expected"]["failure_locations"])
    rank = None if actual.success or actual.failure_location not in locations else \
        locations.index(actual.failure_location) + 1
    return {"runs": runs, "seed": seed,
            "success_probability": scored.assessment.success_probability,
            "outcome": cmp["outcome"], "probability": cmp["outcome_probability"],
            "foreseen": rank is not None, "rank": rank, "failure_locations": len(locations),
            "most_likely_failure": locations[0] if locations else None,
            "duration_percentile": 100.0 * cmp["duration_percentile"]}




def explanation_text(d: dict[str, Any], scores: list[StepScore], thresholds: Thresholds,
                     number: int) -> list[str]:
    """One run's explanation as lines of text."""
    verdict = "success" if d["success"] else f"failure at {d['failure_location']}" + \
        (f": {d['reason']}" if d["reason"] else "")
    lines = [f"Run {number}: {d['task']} ({d['mode']}), {verdict}; {d['duration']:.1f} s",
             f"  experience: {d['experience']}"
             + (f", without the {d['left_out']} observation(s) of this run's episode"
                if d["left_out"] else ""),
             f"  {'step':<40} {'outcome':<22} {'P(outcome)':>10} {'duration':>9} "
             f"{'percentile':>10}"]
    for s in scores:
        pct = "-" if s.duration_percentile is None else f"{s.duration_percentile:.0f}"
        flag = "  !" if s.deviations else ""
        lines.append(f"  {s.step:<40} {s.outcome:<22} {s.probability:>10.3f} "
                     f"{s.duration:>7.1f} s {pct:>10}{flag}")
    first = d["first_deviation"]
    if first is None:
        lines.append(f"  no step deviated (no outcome under probability "
                     f"{thresholds.surprise:g}, no duration beyond the "
                     f"{thresholds.duration_percentile:g}th percentile)")
    else:
        why = "; ".join(x["reason"] for x in first["deviations"])
        lines.append(f"  first deviation: step {first['step']}, {why}")
    lines.append("  " + _foresight(d))
    return lines


def _foresight(d: dict[str, Any]) -> str:
    e = d["expected"]
    among = f"{e['runs']} runs simulated from the state the run started in"
    if d["success"]:
        return f"it succeeded, as {e['success_probability']:.1%} of {among} did"
    if not e["foreseen"]:
        return (f"the failure was not foreseen: none of {among} failed at "
                f"{d['failure_location']}" + (f" (the most likely failure: "
                                              f"{e['most_likely_failure']})"
                                              if e["most_likely_failure"] else ""))
    return (f"the failure was foreseen: ranked {e['rank']} of the {e['failure_locations']} "
            f"failure locations of {among}, probability {e['probability']:.3f}")


class NoSuchRun(TaskError):
    """A run number past the end of the runs file."""


@dataclass(frozen=True)
class Explanations:
    """The explanations of the runs of a runs file (or a report): each run's JSON entry and
    the scores of its steps, with the thresholds they were judged by."""

    source: str
    thresholds: Thresholds
    runs: list[tuple[dict[str, Any], list[StepScore]]]
    first: int = 1  # the number of the first run explained

    def to_json(self) -> dict[str, Any]:
        """``selfassess.explain/1`` (docs/reference/json.md)."""
        return {"schema": SCHEMA, "source": self.source,
                "thresholds": {"surprise": self.thresholds.surprise,
                               "duration_percentile": self.thresholds.duration_percentile},
                "runs": [d for d, _ in self.runs]}

    def text(self) -> str:
        """Every run's explanation as text, a blank line between two."""
        return "\n\n".join("\n".join(explanation_text(d, s, self.thresholds, self.first + i))
                           for i, (d, s) in enumerate(self.runs))


def explain(runs_file: str | os.PathLike[str], *, run: int | None = None,
            domain: str | os.PathLike[str] | None = None,
            problem: str | os.PathLike[str] | None = None,
            experience: str | os.PathLike[str] | None = None, surprise: float = 0.01,
            duration_percentile: float = 99.0, runs: int = 1000, seed: int = 0,
            engine: str = "vector", pooling: Pooling = DEFAULT_POOLING) -> Explanations:
    """Explain the executed runs of ``runs_file`` (``execute --save-runs``, or ``run``'s
    report.json; ``run``: only that one, numbered from 1): each step's probability and
    duration percentile under the model learned from ``experience`` as it was before the
    run, the first step that deviated (an outcome under ``surprise``, a duration past the
    ``duration_percentile``-th percentile), and whether the failure was foreseen in
    ``runs`` simulated runs from where the run started."""
    import functools

    from selfassess.assess import load_experience
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem

    path = os.fspath(runs_file)
    the_domain = load_domain(os.fspath(domain) if domain is not None
                             else bundled_domain_dir())
    executed = read_executed(path)
    if run is not None:
        if run > len(executed):
            raise NoSuchRun(f"the file holds {len(executed)} run(s), not {run}")
        executed = [executed[run - 1]]
    thresholds = Thresholds(surprise, duration_percentile)
    learned_from = load_experience(os.fspath(experience) if experience is not None else None,
                                   the_domain)
    # Runs share a problem: read each file once.
    read = functools.cache(functools.partial(load_problem, the_domain))
    explained = [explain_run(r, the_domain, learned_from,
                             problem_path=os.fspath(problem) if problem is not None else None,
                             read=read, thresholds=thresholds, runs=runs, seed=seed,
                             engine=engine, pooling=pooling)
                 for r in executed]
    return Explanations(os.path.abspath(path), thresholds, explained, run or 1)
