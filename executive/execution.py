"""Executing a task or a plan file for a number of episodes (``selfassess execute``,
:func:`selfassess.execute`): in this process or in workers, each observation recorded as it
finishes, re-assessed when asked, recovered by replanning when asked."""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from selfassess.domains.errors import ExperienceError, TaskError
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Domain
from selfassess.domains.tasks import Task
from selfassess.executive.episodes import (
    SET_SCHEMA,
    Episodes,
    ExecuteSpec,
    Finished,
    Replay,
    append_run,
    episode,
    init_worker,
    recovery_and_events,
    work,
)
from selfassess.executive.loading import load, task_of
from selfassess.executive.options import Backend, Recover

if TYPE_CHECKING:
    from selfassess.assess.engines.interpreter import Mode
    from selfassess.assess.model.pooling import Pooling



@dataclass(frozen=True)
class Executions:
    """The episodes executed: each one's ``selfassess.execution/1`` document, in order."""

    label: str
    docs: list[dict[str, Any]]

    @property
    def successes(self) -> int:
        """How many episodes succeeded."""
        return sum(bool(d["success"]) for d in self.docs)

    def to_json(self) -> dict[str, Any]:
        """One episode's document, or ``selfassess.executions/1`` holding every one."""
        return self.docs[0] if len(self.docs) == 1 else {"schema": SET_SCHEMA,
                                                         "episodes": self.docs}


def execute(task: str | None = None, *, plan: str | os.PathLike[str] | None = None,
            backend: Backend = "drake", seed: int = 0, episodes: int = 1, workers: int = 1,
            ray: str | None = None, mode: Mode = "strict",
            db: str | os.PathLike[str] | None = None, tag: str = "train",
            save_runs: str | os.PathLike[str] | None = None,
            replay: str | os.PathLike[str] | None = None,
            events: str | os.PathLike[str] | None = None,
            experience: str | os.PathLike[str] | None = None, monitor_runs: int = 10_000,
            surprise: float = 0.01, duration_percentile: float = 99.0,
            alert_below: float | None = None, alert_drop: float = 0.2,
            deadline: float | None = None, recover: Recover = "none",
            replan_below: float | None = None, max_replans: int = 3,
            domain: str | os.PathLike[str] | None = None,
            problem: str | os.PathLike[str] | None = None, pooling: Pooling = "partial",
            live: Callable[[str], None] | None = None,
            lines: Callable[[str], None] | None = None,
            finished: Callable[[Finished], None] | None = None) -> Executions:
    """Execute ``task`` ("fetch(robot, largegear, caddy)") or the ``plan`` file
    ``episodes`` times in ``backend``'s world; episode i is seeded by (``seed``, i), so the
    same options give the same episodes. Each observation is recorded into ``db`` (None:
    nowhere) as it finishes, tagged ``tag``; ``save_runs`` appends each run for
    ``compare`` and ``explain``; ``replay`` writes one Drake episode's Meshcat replay.
    ``events`` re-assesses the rest after every action (learning from ``experience``, else
    ``db``) and writes the events there ('-': standard output), ``live`` hearing a line
    for each; ``recover="replan"`` plans again from the observed state when a step fails
    (or the rest falls below ``replan_below``). ``workers`` processes (or Ray actors at
    ``ray``) run episodes at once. ``lines`` hears each switch to another plan,
    ``finished`` each episode as it ends."""
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.loading import EMBEDDED

    parallel = workers > 1 or ray is not None
    _check(parallel=parallel, events=events, replay=replay, episodes=episodes,
           backend=backend, recover=recover, replan_below=replan_below)
    paths = [os.fspath(p) if p is not None else None
             for p in (plan, db, save_runs, replay, events, experience, domain, problem)]
    plan_path, db_path, runs_path, replay_path, events_path, exp_path, dom, prob = paths
    the_domain, the_problem = load(dom, prob, task=None if plan_path else task)
    parsed = task_of(None if plan_path else task, plan_path, the_problem)
    _check_world(backend, the_domain, parsed)
    spec = ExecuteSpec(_absolute(dom), _absolute(prob), None if plan_path else task,
                       _absolute(plan_path), f"plan {plan_path}" if plan_path else str(parsed),
                       backend, mode, tag, seed,
                       f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}",
                       db_path, exp_path or db_path, recover, replan_below, max_replans,
                       monitor_runs, surprise, duration_percentile, alert_below, alert_drop,
                       deadline, runs_path is not None, pooling)
    # In parallel too: a refused option or experience is one line here, not every worker's.
    recovery, monitor = recovery_and_events(spec, the_problem, parsed, events_path, live)
    runner = None if parallel else Episodes(
        the_domain, the_problem, parsed, backend=backend, mode=mode, tag=tag,
        replay=Replay() if replay_path else None, recovery=recovery)
    if db_path in EMBEDDED:
        raise ExperienceError(f"the embedded experience '{db_path}' is read-only: give a file "
                              "to record into")
    store = open_store(db_path, domain=domain_tag(the_domain)) if db_path else None
    try:
        docs = _run(spec, parsed, runner, monitor, store, episodes=episodes, workers=workers,
                    ray=ray, runs_path=runs_path, replay_path=replay_path, lines=lines,
                    finished=finished)
    finally:
        if store is not None:
            store.close()
        if monitor is not None:
            monitor.close()
    return Executions(spec.label, docs)


def _run(spec: ExecuteSpec, parsed: Task, runner: Episodes | None, monitor: Any, store: Any,
         *, episodes: int, workers: int, ray: str | None, runs_path: str | None,
         replay_path: str | None, lines: Callable[[str], None] | None,
         finished: Callable[[Finished], None] | None) -> list[dict[str, Any]]:
    """The episodes, in this process (``runner``) or in workers; their documents in order."""
    docs: list[dict[str, Any]] = [{} for _ in range(episodes)]

    def done(one: Finished) -> None:
        if runs_path and one.line is not None:
            append_run(runs_path, one.line)
        docs[one.index] = one.doc
        if finished is not None:
            finished(one)

    def commit(one: Finished) -> None:
        # A worker's episode: its observations in one transaction, then as one process.
        if store is not None:
            store.add_many(one.observations)
        if lines is not None:
            for line in one.switches:
                lines(line)
        done(one)

    if runner is None:
        from selfassess.assess.training.parallel import run_parallel

        run_parallel(range(episodes), work, commit, init=init_worker, initargs=(spec,),
                     workers=workers, ray=ray)
        return docs
    for i in range(episodes):
        done(episode(spec, parsed, runner, monitor, i,
                     record=store.add if store is not None else None, say=lines,
                     replay_path=replay_path))
    return docs


def _absolute(path: str | None) -> str | None:
    return path and os.path.abspath(path)


def _check_world(backend: str, domain: Domain, parsed: Task) -> None:
    """The world can execute the task: the arena has an executor for each action it may run,
    the stand-in model a documented behaviour."""
    if backend == "drake":
        from selfassess.drake_arena.world import Arenas

        Arenas.check(domain, parsed.target, parsed.call.args)
    else:
        from selfassess.assess.training.standin import check_task

        check_task(domain, parsed.target, parsed.call.args)


def _check(*, parallel: bool, events: Any, replay: Any, episodes: int, backend: str,
           recover: str, replan_below: float | None) -> None:
    """The combinations of options that cannot be honoured."""
    if parallel and events is not None:
        raise TaskError("the events are one live sequence: they cannot be written from "
                        "workers")
    if replay is not None and (parallel or episodes > 1):
        raise TaskError("a replay records one episode in this process")
    if replay is not None and backend != "drake":
        raise TaskError("a replay needs the Drake arena (the stand-in model has nothing to "
                        "show)")
    if recover == "none" and replan_below is not None:
        raise TaskError("replanning below a probability needs recovery by replanning")
