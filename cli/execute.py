"""``selfassess execute``: run a task or a plan in a world that really executes it (the Drake
arena, or the stand-in model), record every primitive's observation as it finishes, and
optionally write a replay of the episode."""

from __future__ import annotations

import os
import time
from typing import Any

import click
import numpy as np

from selfassess.assess.experience import ExperienceStore, Observation
from selfassess.assess.interpreter import Interpreter, Mode, Node, Run, location
from selfassess.cli.common import domain_options, emit_json, load
from selfassess.domains.model import Call, Domain, Problem
from selfassess.domains.tasks import Task, parse_task

BACKENDS = ("drake", "standin")
SCHEMA = "selfassess.execution/1"


def task_or_plan(task: str | None, plan_path: str | None, problem: Problem) -> Task:
    """The task the user named, or their plan file as an anonymous script."""
    from selfassess.planner import check_plan, plan_script, read_plan

    if (task is None) == (plan_path is None):
        raise click.UsageError("give either a TASK or --plan FILE")
    if plan_path is not None:
        plan = read_plan(plan_path, problem)
        check_plan(plan, problem)
        script = plan_script(plan, problem)
        return Task(Call(script.name, (), script.pos), script)
    return parse_task(task or "", problem)


class Replay:
    """A Meshcat recording of the arena, written as one self-contained HTML file."""

    def __init__(self) -> None:
        from pydrake.all import Meshcat

        self.meshcat = Meshcat()

    def start(self, station: Any) -> None:
        """Record from now on."""
        station.visualizer.StartRecording(set_transforms_while_recording=False)

    def write(self, station: Any, path: str) -> None:
        """Stop, and write the recording (Drake's StaticHtml: no network needed to view)."""
        station.visualizer.StopRecording()
        station.visualizer.PublishRecording()
        tmp = f"{path}.tmp-{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(self.meshcat.StaticHtml())
        os.replace(tmp, path)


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
    """The ``selfassess.execution/1`` document (docs/json.md)."""
    return {
        "schema": SCHEMA, "task": task, "backend": backend, "seed": seed, "mode": mode,
        "success": run.success, "duration": run.duration, "wall_seconds": wall,
        "stop": location(run.stop) if run.stop else None,
        "root_cause": location(run.root) if run.root else None, "reason": run.reason,
        "state": sorted(map(str, run.state)),
        "observations": [o.to_json() for o in observations],
        "recorded_into": db, "replay": replay,
        "skill_errors": [{"location": loc, "message": msg} for loc, msg in notes],
        "trace": _node_json(run.trace),
    }


def execute_once(domain: Domain, problem: Problem, parsed: Task, *, backend: str, seed: int,
                 mode: Mode, record: Any, episode: str, tag: str,
                 replay_path: str | None) -> tuple[Run, float, list[tuple[str, str]]]:
    """Run one episode; ``record`` receives each observation as it finishes."""
    rng = np.random.default_rng([seed, 0])
    replay = None
    notes: list[tuple[str, str]] = []
    t0 = time.perf_counter()
    if backend == "drake":
        from selfassess.drake_arena.world import Arenas

        replay = Replay() if replay_path else None
        arenas = Arenas(domain, meshcat=replay.meshcat if replay else None)
        ep = arenas.episode(parsed.target, parsed.call.args, problem.init, rng)
        world: Any = ep.world
        state = ep.state
        if replay is not None:
            replay.start(ep.world.arena.station)
        source = "drake"
    else:
        if replay_path:
            raise click.UsageError("--record needs --backend drake (the stand-in model has "
                                   "nothing to show)")
        from selfassess.assess.standin import StandinWorld

        world, state, source = StandinWorld(domain, rng), problem.init, "standin"
    interp = Interpreter(domain, world, mode=mode, record=record, source=source,
                         episode=episode, tag=tag)
    run = interp.run(parsed.target, parsed.call.args, state)
    wall = time.perf_counter() - t0
    if replay is not None and replay_path:
        replay.write(ep.world.arena.station, replay_path)
    if backend == "drake":
        notes = list(ep.world.errors)
    return run, wall, notes


@click.command()
@click.argument("task", required=False)
@click.option("--plan", "plan_path", type=click.Path(dir_okay=False),
              help="Execute a plan file (one '(action arg ...)' a line) instead of a task.")
@click.option("--backend", type=click.Choice(BACKENDS), default="drake", show_default=True,
              help="drake: the physical FetchIt! arena; standin: the documented stochastic "
              "model.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the episode: where the parts lie, the robot's errors.")
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True, help="Semantics of the interpreter (docs/semantics.md).")
@click.option("--db", type=click.Path(dir_okay=False),
              help="Experience database to record every observation into as it finishes "
              "(without it, nothing is recorded).")
@click.option("--tag", default="train", show_default=True,
              help="Tag of the recorded observations ('train' observations feed assessments).")
@click.option("--record", "replay_path", type=click.Path(dir_okay=False),
              help="Write a self-contained Meshcat replay of the episode (HTML).")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (docs/json.md).")
@domain_options
def execute(task: str | None, plan_path: str | None, backend: str, seed: int, mode: str,
            db: str | None, tag: str, replay_path: str | None, as_json: bool,
            domain_path: str | None, problem_path: str | None) -> None:
    """Execute TASK, e.g. "fetch(robot, largegear, caddy)", or a --plan file, and record
    what happened."""
    domain, problem = load(domain_path, problem_path)
    parsed = task_or_plan(task, plan_path, problem)
    if backend == "drake":
        from selfassess.drake_arena.world import Arenas

        Arenas.check(domain, parsed.target, parsed.call.args)
    label = f"plan {plan_path}" if plan_path else str(parsed)
    episode = f"execute-{backend}-{seed}-{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}"
    seen: list[Observation] = []
    store = ExperienceStore(db) if db else None
    try:
        def record(obs: Observation) -> None:
            if store is not None:
                store.add(obs)  # committed before the next action starts
            seen.append(obs)

        run, wall, notes = execute_once(domain, problem, parsed, backend=backend, seed=seed,
                                        mode=mode, record=record,  # type: ignore[arg-type]
                                        episode=episode, tag=tag, replay_path=replay_path)
    finally:
        if store is not None:
            store.close()
    if as_json:
        emit_json(execution_json(label, backend, seed, mode, run, wall, seen, db, replay_path,
                                 notes))
        return
    where = "the Drake arena" if backend == "drake" else "the stand-in model"
    click.echo(f"executed {label} in {where} (seed {seed}, {mode})")
    verdict = "success" if run.success else f"failure at {location(run.stop)}: {run.reason}"
    speed = f", {run.duration / wall:.1f}x real time" if wall > 0 else ""
    click.echo(f"  {verdict}")
    click.echo(f"  {run.duration:.1f} s simulated in {wall:.1f} s{speed}")
    if run.root and run.root != run.stop:
        click.echo(f"  root cause: {location(run.root)}")
    for line in trace_lines(run.trace):
        click.echo(f"  {line}")
    for loc, msg in notes:
        click.echo(f"  note: at {loc}: {msg}")
    if db:
        click.echo(f"  recorded {len(seen)} observation(s) into {db} (episode {episode}, "
                   f"tag {tag})")
    else:
        click.echo("  not recorded: give --db FILE to keep these observations")
    if replay_path:
        click.echo(f"  replay: {replay_path}")
