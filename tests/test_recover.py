"""Recovery (--recover replan): planning from an observed state gives plans valid from there;
an episode whose plan fails goes on with a plan from where it stands, on the same world, and
every switch is an event; a state with no plan, and replans used up, end the run clearly."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from selfassess.assess.engines.interpreter import Interpreter
from selfassess.assess.training.standin import StandinWorld
from selfassess.cli.common import load
from selfassess.cli.execute import task_or_plan
from selfassess.cli.main import cli
from selfassess.domains.errors import PlanningError
from selfassess.domains.model import Atom, Problem, dnf_holds
from selfassess.executive.candidates import plan_candidates
from selfassess.executive.episodes import Episodes, Recovery
from selfassess.executive.replan import Replanner, problem_at
from selfassess.planner import write_plan
from selfassess.planner.engines import to_plan

from conftest import document

# The stand-in world's episode (seed 2, episode 0) of the plan below fails at its ninth
# step, pickup(robot, screw2), which slipped: the robot stands at screw2 with screw1 placed.
FAILS = 2
RUNS = "2000"


@pytest.fixture(scope="module")
def problem() -> Problem:
    return load(None, None)[1]


@pytest.fixture(scope="module")
def plan_file(problem: Problem, tmp_path_factory: pytest.TempPathFactory) -> str:
    found = plan_candidates(problem, k=1).found(problem).candidates
    path = str(tmp_path_factory.mktemp("plan") / "plan.plan")
    write_plan(to_plan(found.plans[0].steps, "candidate 1"), path)
    return path


def up_valid(problem: Problem, steps: tuple[tuple[str, tuple[str, ...]], ...]) -> bool:
    """unified-planning's validator, on the problem's own unified-planning problem."""
    from unified_planning.plans import ActionInstance, SequentialPlan
    from unified_planning.shortcuts import PlanValidator

    up = problem.up_problem
    acts = {a.name.lower(): a for a in up.actions}
    objs = {o.name.lower(): o for o in up.all_objects}
    plan = SequentialPlan([ActionInstance(acts[n], [objs[x] for x in a]) for n, a in steps])
    with PlanValidator(name="sequential_plan_validator") as v:
        v.skip_checks = True
        return bool(v.validate(up, plan))


def failed_state(problem: Problem, plan_file: str) -> frozenset[Atom]:
    parsed = task_or_plan(None, plan_file, problem)
    world = StandinWorld(problem.domain, np.random.default_rng([FAILS, 0]))
    run = Interpreter(problem.domain, world).run(parsed.target, (), problem.init)
    assert not run.success and run.stop is not None and "pickup(robot, screw2)" in run.stop[-1]
    return run.state


def test_a_plan_from_a_mid_task_state_is_valid_from_there(problem: Problem,
                                                          plan_file: str) -> None:
    state = failed_state(problem, plan_file)
    here = problem_at(problem, state)
    assert here.init == state and here.goal == problem.goal
    assert problem.up_problem is not here.up_problem
    found = plan_candidates(here, k=2).found(here).candidates
    for cand in found.plans:
        assert up_valid(here, cand.steps)
        # It starts where the robot is (at screw2), not where the task began.
        assert not up_valid(problem, cand.steps)


def test_an_atom_the_problem_cannot_hold_is_refused(problem: Problem) -> None:
    with pytest.raises(PlanningError, match="no object 'nothing'"):
        problem_at(problem, problem.init | {Atom("at", ("robot", "nothing"))})
    with pytest.raises(PlanningError, match="no predicate 'flying'"):
        problem_at(problem, problem.init | {Atom("flying", ("robot",))})


def execute(tmp_path: Path, plan_file: str, *extra: str) -> tuple[dict[str, Any], list[Any]]:
    events = tmp_path / "events.jsonl"
    result = CliRunner().invoke(cli, ["execute", "--plan", plan_file, "--backend", "standin",
                                      "--seed", str(FAILS), "--experience", "standin",
                                      "--recover", "replan", "--events", str(events),
                                      "--monitor-runs", RUNS, "--json", *extra])
    assert result.exit_code == 0, result.output
    return (document(result.stdout),
            [_event(line) for line in events.read_text().splitlines()])


def _event(line: str) -> Any:
    return document(line)  # a switch, or a re-assessment: each against its schema


def test_a_failed_step_is_recovered_by_another_plan(tmp_path: Path, problem: Problem,
                                                    plan_file: str) -> None:
    doc, events = execute(tmp_path, plan_file)
    switches = [e for e in events if e["schema"] == "selfassess.switch/1"]
    assert len(switches) == 1 == len(doc["switches"])
    sw = switches[0]
    assert sw["status"] == "found" and sw["step"] == 9 and "pickup(robot, screw2)" in sw["why"]
    assert sw["steps"] and 0 < sw["success_probability"] <= 1
    plans = [o["path"].split(" / ")[0] for o in doc["observations"]]
    first = plans.index(sw["plan"])
    assert first == 9 and plans[:first] == ["plan:plan.plan"] * 9
    assert len(plans) - first <= len(sw["steps"])
    # The new plan's steps ran in order from the state the first plan left.
    ran = [f"({o['action']} {' '.join(o['args'])})" for o in doc["observations"][first:]]
    assert ran == sw["steps"][:len(ran)]
    # Each plan's start is assessed (event 0); the result is the goal in the final state.
    assert [e["step"] for e in events if e["schema"] == "selfassess.event/1"].count(0) == 2
    final = frozenset(Atom(a.split("(")[0], tuple(x.strip() for x in
                                                 a.split("(")[1].rstrip(")").split(",")
                                                 if x.strip()))
                      for a in doc["state"])
    assert doc["success"] == dnf_holds(problem.goal, final)
    assert doc["duration"] == pytest.approx(sum(o["duration"] for o in doc["observations"]))
    # The timeline draws each plan's re-assessments as a section of its own.
    out = tmp_path / "timeline"
    result = CliRunner().invoke(cli, ["timeline", str(tmp_path / "events.jsonl"), "--out",
                                      str(out)])
    assert result.exit_code == 0, result.output
    assert (out / "run.html").read_text(encoding="utf-8").count("<table") == 2


def test_replan_below_one_switches_after_the_first_action(plan_file: str) -> None:
    # No --events: the re-assessments are made for --replan-below, and not written.
    result = CliRunner().invoke(cli, ["execute", "--plan", plan_file, "--backend", "standin",
                                      "--seed", str(FAILS), "--experience", "standin",
                                      "--recover", "replan", "--monitor-runs", RUNS,
                                      "--replan-below", "1.0", "--max-replans", "1", "--json"])
    assert result.exit_code == 0, result.output
    doc = document(result.stdout)
    switches = doc["switches"]
    assert len(switches) == 1
    assert switches[0]["step"] == 1 and "below 1" in switches[0]["why"]
    assert not doc["success"] and "the 1 replan(s) are used up" in doc["reason"]
    # Two actions ran: the first plan's first, then the new plan's first.
    assert [o["path"].split(" / ")[0] for o in doc["observations"]] == \
        ["plan:plan.plan", "plan:replan 1"]


def test_no_plan_from_the_observed_state_ends_the_run_there(problem: Problem,
                                                           plan_file: str) -> None:
    domain = problem.domain
    parsed = task_or_plan(None, plan_file, problem)
    # Without pickup no part can be fetched: no plan reaches the goal from anywhere.
    recovery = Recovery(Replanner("standin", without=frozenset({"pickup"}), runs=200))
    runner = Episodes(domain, problem, parsed, backend="standin", mode="strict", tag="test",
                      recovery=recovery)
    seen: list[Any] = []
    run, _, _ = runner.run(np.random.default_rng([FAILS, 0]), record=seen.append,
                           episode="test")
    assert not run.success and len(seen) == 9
    assert run.reason is not None and "no plan from the observed state" in run.reason
    assert [sw.choice.status for sw in runner.switches] == ["none"]


def test_replan_below_without_recovery_is_a_usage_error(plan_file: str) -> None:
    result = CliRunner().invoke(cli, ["execute", "--plan", plan_file, "--backend", "standin",
                                      "--replan-below", "0.5"])
    assert result.exit_code == 2 and "--replan-below needs --recover replan" in result.output
    assert "Traceback" not in result.output
