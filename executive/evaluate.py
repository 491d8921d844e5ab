"""Expected against actual for one task (``selfassess evaluate``, :func:`selfassess.evaluate`).

It writes the paper's figures (failure locations, time to completion) as PNG and SVG and one
self-contained ``report.html`` beside the runs.

The expected side simulates the task from the learned model; the actual side executes it in
the Drake arena. Evaluation runs are stored as they finish, in their own database with the
tag ``eval`` (kept out of what any assessment learns from) and one line a run in
``actual.jsonl``, so a long evaluation runs in parts: run it again with the same options and
it goes on where it stopped.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.domains.files import write_lines
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import Task
from selfassess.executive.episodes import Episodes
from selfassess.executive.loading import load, task_of

EVAL_TAG = "eval"
SCHEMA = "selfassess.evaluation/1"
# Where the progress of a long evaluation goes (one line each; None: nowhere).
Say = Callable[[str], None] | None


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() else "-" for c in text).strip("-")


def _read_runs(path: str) -> dict[str, dict[str, Any]]:
    """Completed runs by episode id (a line cut short by a crash is not a run)."""
    out: dict[str, dict[str, Any]] = {}
    if not os.path.exists(path):
        return out
    with open(path, encoding="utf-8") as f:
        for line in f:
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(rec, dict) and "episode" in rec:
                out[rec["episode"]] = rec
    return out


@dataclass(frozen=True)
class ExpectedSide:
    """How the expected side is simulated: the same for every task of a suite."""

    simulations: int
    db: str
    posterior_draws: int
    engine: str
    pooling: Pooling = DEFAULT_POOLING


def _write_expected(out_dir: str, expected: list[Any]) -> None:
    write_lines(os.path.join(out_dir, "expected.jsonl"),
                (json.dumps(one.to_json(), allow_nan=False) + "\n" for one in expected),
                "the expected runs")


@dataclass(frozen=True)
class EpisodeSpec:
    """What a worker process needs to execute an evaluation's episodes, by name only: the
    domain and problem files, the task or the plan file, the semantics."""

    domain_path: str
    problem_path: str
    task: str | None
    plan: str | None
    mode: str
    label: str


@dataclass(frozen=True)
class _Worker:
    """A worker's state: its episode runner, built once (its stations with it)."""

    spec: EpisodeSpec
    runner: Episodes


def _init_worker(spec: EpisodeSpec) -> _Worker:
    domain, problem = load(spec.domain_path, spec.problem_path)
    parsed = task_of(spec.task, spec.plan, problem)
    return _Worker(spec, Episodes(domain, problem, parsed, backend="drake",
                                  mode=spec.mode,  # type: ignore[arg-type]
                                  tag=EVAL_TAG))


def _work(w: _Worker, item: tuple[int, int, str]
          ) -> tuple[int, str, list[Observation], Any, float]:
    from selfassess.assess.engines.interpreter import RunRecord

    seed, i, episode = item
    out: list[Observation] = []
    run, wall, _ = w.runner.run(np.random.default_rng([seed, i]), record=out.append,
                                episode=episode)
    return i, episode, out, RunRecord.of(w.spec.label, run).to_json(), wall


def execute_runs(domain: Domain, problem: Problem, parsed: Task, label: str, *, runs: int,
             seed: int, mode: str, out_dir: str, say: Say, workers: int = 1,
             ray: str | None = None, spec: EpisodeSpec | None = None
             ) -> list[dict[str, Any]]:
    """The actual side: ``runs`` episodes in the arena, each stored as it finishes; those a
    previous call stored are not run again. Returns the runs' records, in order. With
    ``workers`` > 1 (and the ``spec`` they rebuild the task from), that many processes
    execute episodes at once, each building its stations once (``ray``: actors on that Ray
    cluster, as :func:`~selfassess.assess.training.parallel.run_parallel` says); an episode's
    observations are committed together as it ends, and the records are those of one
    process."""
    from selfassess.assess.engines.interpreter import RunRecord

    runs_path = os.path.join(out_dir, "actual.jsonl")
    done = _read_runs(runs_path)
    prefix = f"eval-{_slug(label)}-{mode}-{seed}"
    todo = [i for i in range(runs) if f"{prefix}-{i:04d}" not in done]

    def finished(i: int, episode: str, rec: dict[str, Any]) -> None:
        with open(runs_path, "a", encoding="utf-8") as f:
            f.write(json.dumps(rec, allow_nan=False) + "\n")
            f.flush()
            os.fsync(f.fileno())
        done[episode] = rec
        if say is not None:
            verdict = "success" if rec["success"] else f"failure at {rec['failure_location']}"
            say(f"actual run {i + 1}/{runs}: {verdict}, {rec['duration']:.1f} s")

    with ExperienceStore(os.path.join(out_dir, "eval.db"), domain=domain_tag(domain)) as store:
        if (workers > 1 or ray is not None) and spec is not None and len(todo) > 1:
            from selfassess.assess.training.parallel import run_parallel

            def commit(result: tuple[int, str, list[Observation], Any, float]) -> None:
                i, episode, observations, rec, wall = result
                store.add_many(observations)  # the episode's, all or none
                finished(i, episode, {**rec, "episode": episode, "wall_seconds": wall})

            run_parallel([(seed, i, f"{prefix}-{i:04d}") for i in todo], _work, commit,
                         init=_init_worker, initargs=(spec,), workers=workers, ray=ray)
            return [done[f"{prefix}-{i:04d}"] for i in range(runs)]
        runner = Episodes(domain, problem, parsed, backend="drake", mode=mode,  # type: ignore[arg-type]
                          tag=EVAL_TAG)
        for i in todo:
            episode = f"{prefix}-{i:04d}"

            def record(obs: Observation) -> None:
                store.add(obs)  # a re-run repeats what a cut-short episode stored: no twins

            run, wall, _ = runner.run(np.random.default_rng([seed, i]), record=record,
                                      episode=episode)
            finished(i, episode, {**RunRecord.of(label, run).to_json(), "episode": episode,
                                  "wall_seconds": wall})
    return [done[f"{prefix}-{i:04d}"] for i in range(runs)]


def evaluate_task(domain: Domain, problem: Problem, parsed: Task, label: str, *, runs: int,
                  seed: int, mode: str, out_dir: str, side: ExpectedSide,
                  say: Say = None, workers: int = 1, ray: str | None = None,
                  task: str | None = None, plan: str | None = None
                  ) -> tuple[dict[str, Any], str]:
    """Evaluate one task (or plan) into ``out_dir``, resuming: simulate it from experience,
    execute it ``runs`` times in the arena, compare, and write the figures and report.html.
    Returns the evaluation (``selfassess.evaluation/1``) and where its two sides came from."""
    from selfassess.assess import assess, load_experience
    from selfassess.assess.engines.interpreter import RunRecord
    from selfassess.assess.reports.compare import compare
    from selfassess.assess.reports.figures import write_report
    from selfassess.drake_arena.world import Arenas

    Arenas.check(domain, parsed.target, parsed.call.args)
    experience = load_experience(side.db, domain)
    os.makedirs(out_dir, exist_ok=True)
    scored = assess(problem, parsed.target, parsed.call.args, experience,
                    runs=side.simulations, seed=seed, mode=mode,  # type: ignore[arg-type]
                    engine=side.engine, posterior_draws=side.posterior_draws,
                    pooling=side.pooling)
    expected = scored.simulation.records(label)
    _write_expected(out_dir, expected)
    spec = EpisodeSpec(os.path.abspath(domain.domain_path), os.path.abspath(problem.path),
                       task, plan and os.path.abspath(plan), mode, label)
    mine = execute_runs(domain, problem, parsed, label, runs=runs, seed=seed, mode=mode,
                    out_dir=out_dir, say=say, workers=workers, ray=ray, spec=spec)
    actual_runs = [RunRecord(label, r["success"], float(r["duration"]), r["failure_location"],
                             r["root_cause"]) for r in mine]
    result = compare(expected, actual_runs)
    result["schema"] = SCHEMA
    result["task"] = label
    result["experience"] = experience.description
    post = scored.assessment.posterior
    if post is not None:
        # The Monte-Carlo interval says how well the runs know the model; this one, how well
        # the experience knows the robot. An actual rate outside the first but inside the
        # second is what a model learned from this much experience can be expected to miss.
        lo, hi = post.success_interval
        alo, ahi = result["actual"]["success_interval"]
        result["expected"]["posterior"] = post.to_json()
        result["actual_overlaps_posterior"] = alo <= hi and lo <= ahi
    where = (f"Expected from {experience.description}; actual runs in "
             f"{os.path.join(out_dir, 'actual.jsonl')}")
    result["files"] = write_report(result, expected, actual_runs, label, out_dir, where)
    return result, where




def evaluate(task: str | None = None, *, out_dir: str | os.PathLike[str],
             plan: str | os.PathLike[str] | None = None, runs: int = 15,
             simulations: int = 10_000, seed: int = 0, mode: str = "strict",
             experience: str | os.PathLike[str] = "arena", posterior_draws: int = 100,
             engine: str = "vector", pooling: Pooling = DEFAULT_POOLING, workers: int = 1,
             ray: str | None = None, domain: str | os.PathLike[str] | None = None,
             problem: str | os.PathLike[str] | None = None, say: Say = None
             ) -> Evaluation:
    """Simulate ``task`` (or the ``plan`` file) from ``experience`` (``simulations`` runs),
    execute it ``runs`` times in the Drake arena, and compare the two as the paper's
    Tables III and IV do, into ``out_dir`` (resuming what an earlier call there stored):
    an :class:`Evaluation` (``selfassess.evaluation/1``, with the figures and
    ``report.html`` it wrote); ``say`` hears each actual run end."""
    plan_path = os.fspath(plan) if plan is not None else None
    the_domain, the_problem = load(os.fspath(domain) if domain is not None else None,
                                   os.fspath(problem) if problem is not None else None,
                                   task=None if plan_path else task)
    parsed = task_of(None if plan_path else task, plan_path, the_problem)
    label = f"plan {plan_path}" if plan_path else str(parsed)
    side = ExpectedSide(simulations, os.fspath(experience), posterior_draws, engine, pooling)
    result, sources = evaluate_task(the_domain, the_problem, parsed, label, runs=runs,
                                    seed=seed, mode=mode, out_dir=os.fspath(out_dir),
                                    side=side, say=say, workers=workers, ray=ray,
                                    task=None if plan_path else task, plan=plan_path)
    return Evaluation(result, sources)


@dataclass(frozen=True)
class Evaluation:
    """A task's evaluation: ``result`` (``selfassess.evaluation/1``: the expected and the
    actual side, their comparison, the files written) and where its two sides came from."""

    result: dict[str, Any]
    sources: str

    def to_json(self) -> dict[str, Any]:
        """``selfassess.evaluation/1`` (docs/reference/json.md)."""
        return self.result
