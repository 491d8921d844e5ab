"""``selfassess run``: the main job, end to end.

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
from typing import Any, cast

import click
import numpy as np

from selfassess.cli.common import (
    RUNS_HELP,
    SEED,
    domain_options,
    emit_json,
    engine_option,
    json_text,
    load,
    pooling_option,
    progress,
    runs_type,
)
from selfassess.cli.execute import recover_options
from selfassess.domains.files import claim_dir, write_text
from selfassess.domains.identity import DomainTag, domain_tag
from selfassess.domains.model import Atom, Domain

SCHEMA = "selfassess.run-report/1"


def _say(step: int, text: str) -> None:
    click.echo(f"[{step}/5] {text}", err=False)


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


def open_store(path: str, domain: Domain) -> tuple[Any, int]:
    """The experience database at ``path``, recording for ``domain``; when it holds nothing
    yet, it is first filled with the embedded training (if that is this domain's). Returns
    the store and how many observations were seeded."""
    from selfassess.assess.experience import embedded
    from selfassess.assess.store import open_store as opened

    store = opened(path, domain=domain_tag(domain))
    seeded = 0
    if store.count() == 0:
        seeded, _ = store.add_many(embedded("default", domain).observations)
    return store, seeded


@click.command("run", short_help="The main job: plan, rank, execute, learn, compare.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default="selfassess-run",
              show_default=True,
              help="Directory of the runs: each writes ranking.html, plan.plan, replay.html, "
              "events.jsonl, run.html and report.json into OUT/EPISODE/ (EPISODE-2, ... for "
              "a repeat), and OUT/latest points at the last one; OUT is held by the run "
              "while it runs (a second run into it is refused).")
@click.option("--db", type=click.Path(dir_okay=False),
              help="Experience database the run learns from and records into (default: "
              "$SELFASSESS_DB, else the user data directory's); a new one starts from the "
              "embedded training.")
@click.option("-k", "k", type=click.IntRange(min=1), default=5, show_default=True,
              help="How many candidate plans.")
@click.option("--planner", default="pyperplan", show_default=True,
              help="unified-planning engine (see 'selfassess plan --help').")
@click.option("--by", type=click.Choice(["success", "time", "reward"]), default="success",
              show_default=True, help="What the ranking maximises.")
@click.option("--runs", type=runs_type(2), default=10_000, show_default=True,
              help="Monte-Carlo runs per plan (10,000, not the 1,000 of 'rank' and "
              "'assess': the robot acts on the ranking, which has to separate plans a few "
              "points apart; the vectorized engine makes that cheap)." + RUNS_HELP)
@click.option("--seed", type=SEED,
              help="Seed of the simulations and of the arena episode (default: a fresh one "
              "each run, printed; give it to repeat a run exactly, which records nothing "
              "the experience already holds).")
@click.option("--mode", type=click.Choice(["strict", "monitor"]), default="strict",
              show_default=True)
@click.option("--no-replay", is_flag=True, help="Do not write the Meshcat replay.")
@engine_option
@pooling_option
@click.option("--json", "as_json", is_flag=True,
              help="Print the report as JSON (docs/reference/json.md) instead of text.")
@recover_options
@domain_options
def run(out_dir: str, db: str | None, k: int, planner: str, by: str, runs: int,
        seed: int | None,
        mode: str, no_replay: bool, engine: str, as_json: bool, recover: str,
        replan_below: float | None, max_replans: int, domain_path: str | None,
        problem_path: str | None) -> None:
    """The main job: plan, rank, execute the chosen plan in the Drake arena, learn from it,
    and compare what happened with what was expected."""
    from selfassess.assess import Mode, assess, load_experience
    from selfassess.assess.compare import RunRecord, one_run
    from selfassess.assess.experience import EMBEDDED, Observation, default_db_path
    from selfassess.assess.monitor import Alerts
    from selfassess.cli import ranking as render
    from selfassess.cli.execute import (
        Episodes,
        Events,
        Replay,
        Switch,
        plan_of,
        recovery_of,
        trace_lines,
    )
    from selfassess.cli.planning import candidates_for
    from selfassess.cli.timeline import write_page
    from selfassess.domains.model import Call
    from selfassess.domains.tasks import Task
    from selfassess.drake_arena.executors import REGISTRY, check_registry
    from selfassess.executive.rank import Options
    from selfassess.executive.rank import rank as do_rank
    from selfassess.executive.rank import to_json as ranking_json
    from selfassess.executive.replan import Replanner
    from selfassess.planner import write_plan
    from selfassess.planner.engines import to_plan
    from selfassess.planner.planfile import plan_script

    echo = (lambda _text: None) if as_json else click.echo
    drawn = seed is None
    seed = secrets.randbelow(2**31) if seed is None else seed
    domain, problem = load(domain_path, problem_path)
    check_registry(domain)
    path = db or os.environ.get("SELFASSESS_DB") or default_db_path()
    if path in EMBEDDED:
        raise click.BadParameter(f"the embedded experience '{path}' is read-only and the run "
                                 "records into its database: give a file (a new one starts "
                                 "from the embedded training)", param_hint="'--db'")
    # OUT is this run's until it ends: two runs into one --out at once could claim one
    # episode twice (a repeated seed) before either has recorded it.
    claimed = contextlib.ExitStack()
    claimed.enter_context(claim_dir(out_dir, "the run's files"))
    try:
        store, seeded = open_store(path, domain)
    except BaseException:
        claimed.close()
        raise
    claimed.callback(store.close)
    try:
        goal = f"the goal of {os.path.basename(problem.path)}"
        cannot = frozenset(a for a in domain.actions if a not in REGISTRY)
        if not as_json:
            _say(1, f"planning: {k} candidate plans for {goal} ({planner}"
                 + (f"; without {', '.join(sorted(cannot))}, which the arena cannot "
                    "execute" if cannot else "") + ")")
        found, info, _ = candidates_for(problem, path, k, planner, "eliminate", "none", 60.0,
                                        cannot)
        echo(f"      {len(found.plans)} plan(s) in {found.seconds:.1f} s "
             f"({found.searches} search(es))")

        experience = load_experience(path, domain)
        before_n = len(experience.observations)
        if not as_json:
            _say(2, f"ranking them by {by}, {runs} simulated runs each, from "
                 f"{experience.description}"
                 + (f"; {seeded} of them seeded from the embedded training" if seeded
                    else ""))
        with progress(len(found.plans), "      assessing", minimum=1) as step:
            ranking = do_rank(problem, list(found.plans), experience,
                              opts=Options(by), runs=runs, seed=seed,
                              mode=cast(Mode, mode), task=goal, planner=info,
                              progress=step, engine=engine)
        chosen = ranking.entries[0]
        episode = episode_id(seed, chosen.steps, mode=mode,
                             recovery=(recover, replan_below, max_replans)
                             if recover != "none" else (recover,),
                             start=problem.init, domain=domain_tag(domain))
        # A repeat of an episode the experience holds is executed (the user asked for it)
        # but not recorded: one physical episode counted twice would bias what is learned.
        recording = not store.has_episode(episode)
        run_dir = claim_run_dir(out_dir, episode)
        _atomic(os.path.join(run_dir, "ranking.html"), render.page(ranking))
        if not as_json:
            # The table and the reason for the choice; the plans' steps are in ranking.html.
            for line in render.text(ranking).split("\n\nplan ")[0].splitlines():
                echo(f"      {line}" if line else "")
            echo(f"      wrote {os.path.join(run_dir, 'ranking.html')}")

        plan = to_plan(chosen.candidate.steps, f"candidate {chosen.number}")
        plan_path = os.path.join(run_dir, "plan.plan")
        write_plan(plan, plan_path)
        script = plan_script(plan, problem)
        parsed = Task(Call(script.name, (), script.pos), script)
        replay_path = None if no_replay else os.path.join(run_dir, "replay.html")
        if not as_json:
            _say(3, f"executing plan {chosen.number} ({len(chosen.candidate.steps)} steps, "
                 f"written to {plan_path}) in the Drake arena, seed {seed}"
                 + (f" (drawn; '--seed {seed}' repeats this run)" if drawn else ""))
            if not recording:
                echo(f"      {_repeat(episode)}")
        # Replans plan as step 1 did, and rank from the experience as it grows.
        recovery = recovery_of(recover, replan_below, max_replans,
                               Replanner(path, planner, k, cannot, runs, seed, mode))
        runner = Episodes(domain, problem, parsed, backend="drake", mode=cast(Mode, mode),
                          tag="train", replay=None if no_replay else Replay(),
                          recovery=recovery)
        seen: list[Observation] = []
        total = len(chosen.candidate.steps)
        # After every action, the rest of the plan re-assessed from where the robot is.
        events_path = os.path.join(run_dir, "events.jsonl")
        events = Events(events_path, problem, parsed, path, mode=mode, runs=runs, seed=seed,
                        alerts=Alerts(), live=False)

        def record(obs: Observation) -> Any:
            if recording:
                store.add(obs)  # committed before the next action starts: a crash loses none
            if not seen:
                events.begin(runner.start, episode)
            seen.append(obs)
            r = events.observe(obs)
            echo(f"      {len(seen):>3}/{total} {obs.action}({', '.join(obs.args)})  "
                 f"{obs.duration:.1f} s   {r.line()}")
            return r

        def switched(sw: Switch) -> None:
            nonlocal total
            if not seen:
                events.begin(runner.start, episode)
            events.switch(sw)
            total = len(seen) + len(sw.choice.steps)
            echo(f"      {sw.line()}")

        try:
            done, wall, notes = runner.run(np.random.default_rng([seed, 0]), record=record,
                                           episode=episode, replay_path=replay_path,
                                           switched=switched)
            if not seen:
                events.begin(runner.start, episode)
        finally:
            events.close()
        run_page = write_page(events_path, run_dir)
        actual = RunRecord.of(f"plan {chosen.number}", done)
        if not as_json:
            verdict = "success" if done.success else \
                f"failure at {actual.failure_location}: {done.reason}"
            echo(f"      {verdict}; {done.duration:.1f} s simulated in {wall:.1f} s")
            for line in trace_lines(done.trace)[1:]:
                echo(f"      {line}")
            if replay_path:
                echo(f"      wrote {replay_path} (opens offline in a browser)")
            echo(f"      wrote {run_page} (P(success) and the expected finish over the run)")

        after = load_experience(path, domain)
        again = assess(problem, script, (), after, runs=runs, seed=seed,
                       mode=cast(Mode, mode), label=f"plan {chosen.number}", engine=engine,
                       common_random_numbers=True)  # as the ranking drew: only learning differs
        p0 = chosen.scored.assessment.success_probability
        p1 = again.assessment.success_probability
        if not as_json:
            _say(4, f"learning: {len(seen)} observation(s) recorded into {path} "
                 f"(episode {episode}); {before_n} → {before_n + len(seen)} observations"
                 if recording else f"learning: nothing recorded into {path}, "
                 f"{len(after.observations)} observations: {_repeat(episode)}")
            echo(f"      plan {chosen.number}'s P(success), same random numbers: "
                 f"{p0:.4f} → {p1:.4f}")

        expected = chosen.scored.simulation.records(f"plan {chosen.number}")
        cmp = one_run(expected, actual)
        if not as_json:
            _say(5, "expected against actual for this run")
            for line in _one_run_lines(cmp):
                echo(f"      {line}")
        report = {
            "schema": SCHEMA, "goal": goal, "problem": os.path.abspath(problem.path),
            "database": path, "seeded": seeded, "seed": seed, "recorded": recording,
            "directory": run_dir,
            "ranking": ranking_json(ranking), "chosen": chosen.number,
            "plan_file": plan_path, "episode": episode, "replay": replay_path,
            "events": events_path, "timeline": run_page,
            "execution": {"success": done.success, "duration": done.duration,
                          "wall_seconds": wall, "failure_location": actual.failure_location,
                          "reason": done.reason, "observations": len(seen),
                          "skill_errors": [{"location": a, "message": b} for a, b in notes],
                          # What 'selfassess explain' scores the run's steps with.
                          "mode": mode, "plan": plan_of(parsed),
                          "initial_state": sorted(map(str, runner.start)),
                          "steps": [o.to_json() for o in seen],
                          "switches": [sw.to_json() for sw in runner.switches]},
            "update": {"observations_before": before_n,
                       # This run's own records: another run's are not this one's doing.
                       "observations_after": before_n + len(seen),
                       "success_probability_before": p0, "success_probability_after": p1},
            "comparison": cmp,
        }
        _atomic(os.path.join(run_dir, "report.json"), json_text(report))
        latest = point_latest(out_dir, run_dir)
        if as_json:
            emit_json(report)
        else:
            echo(f"      wrote {os.path.join(run_dir, 'report.json')}; {latest} points there")
    finally:
        claimed.close()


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
