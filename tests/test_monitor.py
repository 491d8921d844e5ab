"""Re-assessment during execution: every executed action gives an event (the rest of the
task assessed again from where the robot is, and the deviations it raised); the events
validate against their schema; from the last step of a success the rest is certain, and
after a failure under strict semantics nothing is left to succeed."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from selfassess.assess import assess
from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.deviation import Thresholds
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.monitor import Alerts, Monitor
from selfassess.assess.training.standin import StandinWorld
from selfassess.cli.main import cli
from selfassess.domains.model import Problem
from selfassess.domains.tasks import parse_task

from conftest import document

TASK = "fetch(robot, largegear, caddy)"
# Episodes of the stand-in world (seed S, episode 0) for that task: 0 succeeds; 1 fails
# at its pickup, after four steps that succeeded.
SUCCESS, FAILURE = 0, 1


def execute_with_events(tmp_path: Path, seed: int, *extra: str) -> tuple[list[Any], str]:
    events = tmp_path / f"events-{seed}.jsonl"
    result = CliRunner().invoke(cli, ["execute", TASK, "--backend", "standin", "--seed",
                                      str(seed), "--experience", "standin", "--events",
                                      str(events), "--monitor-runs", "2000", *extra])
    assert result.exit_code == 0, result.output
    return [document(line) for line in events.read_text().splitlines()], result.stderr


def test_a_success_ends_certain(tmp_path: Path) -> None:
    events, err = execute_with_events(tmp_path, SUCCESS)
    assert [e["step"] for e in events] == list(range(8))  # the start, then 7 actions
    assert events[0]["observation"] is None and events[0]["score"] is None
    assert all(e["episode"] == events[0]["episode"] for e in events)
    last = events[-1]["reassessment"]
    assert last["success_probability"] == 1.0 and last["remaining_mean"] == 0.0
    assert last["likely_failure"] is None
    # The clock adds up the actions' durations; the expected finish is that plus what is left.
    elapsed = np.cumsum([0.0] + [e["observation"]["duration"] for e in events[1:]])
    assert [e["elapsed"] for e in events] == pytest.approx(elapsed.tolist())
    for e in events:
        assert e["expected_finish"] == pytest.approx(e["elapsed"] +
                                                     e["reassessment"]["remaining_mean"])
    # The live line: one per event, on standard error.
    assert err.count("P(success)") == 8 and "[7] 7:place(robot, largegear, caddy)" in err


def test_after_a_strict_failure_nothing_is_left(tmp_path: Path) -> None:
    events, _ = execute_with_events(tmp_path, FAILURE)
    failed = events[-1]
    assert failed["observation"]["action"] == "pickup"
    assert failed["score"]["outcome"] != "success"
    assert failed["reassessment"]["success_probability"] == 0.0
    assert all(e["reassessment"]["success_probability"] > 0 for e in events[:-1])


def test_the_start_is_the_assessment(fetchit_problem: Problem,
                                     standin_experience: Experience) -> None:
    task = parse_task(TASK, fetchit_problem)
    model = LearnedModel(fetchit_problem.domain, standin_experience.observations,
                         fetchit_problem.objects)
    m = Monitor(fetchit_problem, task.target, task.call.args, model, runs=3000, seed=5)
    a = assess(fetchit_problem, task.target, task.call.args, standin_experience, runs=3000,
               seed=5, model=model).assessment
    assert m.start.outlook.success_probability == a.success_probability
    assert m.start.outlook.remaining_mean == pytest.approx(a.duration.mean
                                                           if a.duration else 0.0)
    mlf = a.most_likely_failure
    assert mlf is not None and m.start.outlook.likely_failure == mlf.path
    # Of all runs, as the assessment says it (not of the failed ones alone).
    assert m.start.outlook.likely_failure_probability == pytest.approx(mlf.probability,
                                                                        rel=1e-12)


def test_a_step_of_a_script_without_its_path_is_refused(fetchit_problem: Problem,
                                                        standin_experience: Experience
                                                        ) -> None:
    """Without its path a script's step would read as the whole task done (P = 1): the
    monitor refuses it rather than answer that."""
    from dataclasses import replace

    task = parse_task(TASK, fetchit_problem)
    model = LearnedModel(fetchit_problem.domain, standin_experience.observations,
                         fetchit_problem.objects)
    first = _episode(fetchit_problem, 3)[0]
    m = Monitor(fetchit_problem, task.target, task.call.args, model, runs=200, seed=5)
    with pytest.raises(ValueError, match="needs its path in the task"):
        m.observe(replace(first, path=""))
    # A path that cannot be read is refused the same way, after nothing was folded in.
    for bad in (f"{first.path.split(' / ')[0]} / 99:pickup(robot, largegear)",
                f"{first.path.split(' / ')[0]} / x:pickup(robot, largegear)"):
        with pytest.raises(ValueError, match=r"no entry 99|cannot read the step"):
            m.observe(replace(first, path=bad))
    assert (m.steps, m.elapsed, m.state) == (0, 0.0, fetchit_problem.init)  # as it was
    assert m.observe(first).outlook.success_probability < 1.0


def _episode(problem: Problem, seed: int) -> list[Observation]:
    from selfassess.assess.engines.interpreter import Interpreter

    seen: list[Observation] = []
    task = parse_task(TASK, problem)
    Interpreter(problem.domain, StandinWorld(problem.domain, np.random.default_rng([seed, 0])),
                record=seen.append).run(task.target, task.call.args, problem.init)
    return seen


def test_every_kind_of_alert(fetchit_problem: Problem,
                             standin_experience: Experience) -> None:
    task = parse_task(TASK, fetchit_problem)
    model = LearnedModel(fetchit_problem.domain, standin_experience.observations,
                         fetchit_problem.objects)
    # Thresholds that any step of this episode crosses: each alert's rule, not its level.
    alerts = Alerts(Thresholds(surprise=0.999, duration_percentile=0.0), below=0.999,
                    drop=0.0, deadline=1.0)
    m = Monitor(fetchit_problem, task.target, task.call.args, model, runs=1000,
                alerts=alerts)
    obs = _episode(fetchit_problem, FAILURE)
    first = m.observe(obs[0])
    assert {"duration", "below", "deadline"} <= {d.kind for d in first.deviations}
    assert "ALERT" in first.line()
    *_, failed = [m.observe(o) for o in obs[1:]]
    assert {"outcome", "below", "drop"} <= {d.kind for d in failed.deviations}
    # With the defaults, the failed pickup (P(success) from 0.6 to 0) is a drop of more
    # than 0.2, and nothing before it is an alert.
    default = Monitor(fetchit_problem, task.target, task.call.args, model, runs=1000)
    said = [default.observe(o).deviations for o in obs]
    assert "drop" in {d.kind for d in said[-1]}
    assert not any(said[:-1])


def test_events_to_standard_output_and_json_conflict(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["execute", TASK, "--backend", "standin", "--events",
                                      "-", "--json", "--experience", "standin"])
    assert result.exit_code == 2
    assert "--events - and --json both write to standard output" in result.stderr


def test_a_late_step_names_whose_durations_it_was_measured_against() -> None:
    # A pooled key's durations include its parents': their number is not the key's own.
    import numpy as np

    from selfassess.assess.model.deviation import _late
    from selfassess.assess.model.durations import Durations

    own = Durations(np.array([10.0, 12.0, 14.0]), 12.0, 1.6)
    pooled = Durations(np.array([10.0, 12.0, 14.0, 30.0]), 15.0, 8.0,
                       np.array([0.3, 0.3, 0.3, 0.1]))
    assert "the longest of 3 seen took 14.0 s" in _late("goto(robot, screw1)", 40.0,
                                                         "success", 100.0, own, 99)
    said = _late("goto(robot, screw1)", 40.0, "success", 100.0, pooled, 99)
    assert "the 4 durations it pools with its parents' took 30.0 s" in said
