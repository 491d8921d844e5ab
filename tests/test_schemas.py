"""The JSON Schemas: each is a valid schema, every command's --json output fits its own,
and an output with a key missing, renamed or not finite does not."""

from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from jsonschema import Draft202012Validator

from selfassess import schemas
from selfassess.assess.experience.loading import embedded
from selfassess.assess.reports.compare import one_run, read_runs
from selfassess.cli.common import json_text
from selfassess.cli.main import cli
from selfassess.domains import bundled_domain_dir

from conftest import document

TASK = "fetch(robot, largegear, caddy)"
GEAR = os.path.join(bundled_domain_dir(), "problems", "fetch-largegear.pddl")


def invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output + result.stderr
    return result.stdout


def _shipped() -> dict[str, Any]:
    return {f.name: json.loads(f.read_text(encoding="utf-8"))
            for f in resources.files("selfassess.schemas").iterdir()
            if f.name.endswith(".schema.json")}


@pytest.mark.parametrize("file", sorted(_shipped()))
def test_each_schema_is_a_valid_draft_2020_12_schema(file: str) -> None:
    body = _shipped()[file]
    Draft202012Validator.check_schema(body)
    assert body["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert body["$id"] == file  # relative references resolve beside the file, anywhere


@pytest.mark.parametrize("name", schemas.names())
def test_each_name_is_its_schema_and_its_documents_say_so(name: str) -> None:
    body = schemas.schema(name)
    assert body["title"] == name and schemas.file_name(name) == body["$id"]
    if name != schemas.EXPERIENCE_RECORD:  # records carry no "schema" key
        assert body["properties"]["schema"] == {"const": name}
        errors = {e.message for e in schemas.validator(name).iter_errors({})}
        assert "'schema' is a required property" in errors


def test_every_documented_output_has_a_schema() -> None:
    documented = {"answer", "assessment", "check", "comparison", "diagnosis", "evaluation",
                  "execution",
                  "event", "executions", "experience-record", "experience-summary", "explain",
                  "switch",
                  "export", "import", "init", "plans", "race", "ranking", "report", "run",
                  "run-report", "suite", "suite-evaluation", "training"}
    assert set(schemas.names()) == {f"selfassess.{n}/1" for n in documented}
    docs = Path(__file__).parent.parent / "docs" / "reference" / "json.md"
    text = docs.read_text(encoding="utf-8")
    assert all(f"`{name}`" in text for name in schemas.names())


def test_an_unknown_schema_is_named_with_the_valid_ones() -> None:
    with pytest.raises(schemas.SchemaError, match=r"no schema 'selfassess.nothing/1'; "
                       r"schemas: selfassess.answer/1, "):
        schemas.validate_document({"schema": "selfassess.nothing/1"})
    with pytest.raises(schemas.SchemaError, match="not a selfassess schema name"):
        schemas.schema("assessment")
    with pytest.raises(schemas.SchemaError, match="has no 'schema' key"):
        schemas.validate_document([1, 2])


@pytest.fixture(scope="module")
def assessment() -> dict[str, Any]:
    data: dict[str, Any] = document(invoke("assess", TASK, "--runs", "200", "--exact",
                                           "--json", "--db", "standin"))
    return data


def _drop(*path: str | int) -> Callable[[Any], None]:
    def mangle(doc: Any) -> None:
        for key in path[:-1]:
            doc = doc[key]
        del doc[path[-1]]
    return mangle


def _rename(old: str, new: str) -> Callable[[Any], None]:
    def mangle(doc: Any) -> None:
        doc[new] = doc.pop(old)
    return mangle


def _set(value: Any, *path: str | int) -> Callable[[Any], None]:
    def mangle(doc: Any) -> None:
        for key in path[:-1]:
            doc = doc[key]
        doc[path[-1]] = value
    return mangle


@pytest.mark.parametrize("mangle,why", [
    (_drop("success_interval"), "'success_interval' is a required property"),
    (_drop("schema"), "'schema' is a required property"),
    (_rename("task", "tasks"), "'task' is a required property"),
    (_drop("duration", "quantiles", "50"), r"at \$.duration.quantiles: '50' is a required"),
    (_drop("failure_locations", 0, "step"), r"at \$.failure_locations\[0\]: 'step'"),
    (_set(1, "extra"), "Additional properties are not allowed"),
    (_set(math.nan, "success_probability"), r"at \$.success_probability: nan is not of "),
    (_set(math.inf, "exact", "expected_duration"), r"inf is not of type 'number'"),
    (_set(1.5, "success_probability"), "1.5 is greater than the maximum of 1"),
    (_set("selfassess.ranking/1", "schema"), "'selfassess.assessment/1' was expected"),
])
def test_a_mangled_output_fails(assessment: dict[str, Any], mangle: Callable[[Any], None],
                                why: str) -> None:
    doc = copy.deepcopy(assessment)
    mangle(doc)
    with pytest.raises(schemas.SchemaError, match=why):
        schemas.validate("selfassess.assessment/1", doc)


def test_json_has_no_nan_and_a_parse_of_one_fails() -> None:
    assert json.loads(json_text({"a": [1.0, math.nan], "b": {"c": -math.inf}})) == \
        {"a": [1.0, None], "b": {"c": None}}
    with pytest.raises(ValueError, match="NaN is not JSON"):
        schemas.loads('{"mean": NaN}')


def test_a_race_of_one_plan_has_no_mean() -> None:
    # One candidate wins without a rollout: its mean is undefined, null rather than NaN.
    data = document(invoke("rank", "-k", "1", "--race", "--json"))
    assert data["winner"] == 1 and data["rounds"] == 0
    assert data["plans"][0]["mean"] is None


def test_plan_and_execute_json() -> None:
    plans = document(invoke("plan", "-k", "2", "--json"))
    assert len(plans["plans"]) == 2
    one = document(invoke("execute", TASK, "--backend", "standin", "--seed", "3", "--json"))
    assert one["schema"] == "selfassess.execution/1" and one["observations"]
    two = document(invoke("execute", TASK, "--backend", "standin", "--episodes", "2",
                          "--json"))
    assert [e["schema"] for e in two["episodes"]] == ["selfassess.execution/1"] * 2


def test_check_json_is_what_check_shows() -> None:
    data = document(invoke("check", "--json"))
    text = invoke("check")
    pickup = next(a for a in data["actions"] if a["name"] == "pickup")
    assert [p["name"] for p in pickup["params"]] == ["?a", "?p"]
    assert f"Π_2: {pickup['pre'][1]}" in text
    assert all(f"script {s['name']}(" in text for s in data["scripts"])
    assert data["problem"]["objects"] == int(text.split(" objects")[0].rsplit(" ", 1)[1])


def test_train_export_import_summary_json(tmp_path: Path) -> None:
    db, out, copy_db = (str(tmp_path / n) for n in ("t.db", "t.jsonl", "copy.db"))
    args = ("train", "--backend", "standin", "--fetches", "1", "--assembles", "0", "--db",
            db, "--json")
    trained = document(invoke(*args))
    assert trained["ran"] == trained["episodes"] == 6 and trained["already_recorded"] == 0
    assert document(invoke(*args))["already_recorded"] == 6
    exported = document(invoke("experience", "export", "--db", db, "--out", out, "--json"))
    assert exported["observations"] == trained["observations"] and exported["tag"] is None
    lines = Path(out).read_text(encoding="utf-8").splitlines()
    for line in lines:
        schemas.validate(schemas.EXPERIENCE_RECORD, schemas.loads(line))
    imported = document(invoke("experience", "import", out, "--db", copy_db, "--json"))
    assert imported["records"] == imported["imported"] == len(lines)
    assert imported["format"] == "jsonl" and imported["already_present"] == 0
    summary = document(invoke("experience", "summary", "--db", copy_db, "--json"))
    assert summary["observations"] == len(lines)


def test_export_json_needs_a_file() -> None:
    result = CliRunner().invoke(cli, ["experience", "export", "--db", "standin", "--json"])
    assert result.exit_code == 2
    assert "--json needs --out FILE" in result.stderr and not result.stdout


def test_a_record_with_a_domain_fits() -> None:
    record = {"action": "find", "args": ["robot", "screw1"], "before": [], "after": [],
              "duration": 1.0, "domain": {"name": "fetchit", "fingerprint": "ab12"}}
    schemas.validate(schemas.EXPERIENCE_RECORD, record)
    schemas.validate(schemas.EXPERIENCE_RECORD, {**record, "domain": None})
    with pytest.raises(schemas.SchemaError, match="'fingerprint' is a required"):
        schemas.validate(schemas.EXPERIENCE_RECORD, {**record, "domain": {"name": "x"}})
    with pytest.raises(schemas.SchemaError, match=r"-1\.0 is less than the minimum of 0"):
        schemas.validate(schemas.EXPERIENCE_RECORD, {**record, "duration": -1.0})


def test_an_evaluation_is_a_comparison_with_more(tmp_path: Path,
                                                  assessment: dict[str, Any]) -> None:
    # evaluate itself needs the Drake arena (tests/test_arena_exec.py): its document is
    # built here from a real comparison the way executive/evaluate.py builds it.
    exp, act = tmp_path / "exp.jsonl", tmp_path / "act.jsonl"
    invoke("assess", TASK, "--runs", "100", "--db", "standin", "--save-runs", str(exp))
    invoke("assess", TASK, "--runs", "10", "--seed", "1", "--db", "standin", "--save-runs",
           str(act))
    comparison = document(invoke("compare", str(exp), str(act), "--json"))
    evaluation = {**copy.deepcopy(comparison), "schema": "selfassess.evaluation/1",
                  "task": TASK, "experience": assessment["experience"], "files": []}
    evaluation["expected"]["posterior"] = assessment["posterior"]
    evaluation["actual_overlaps_posterior"] = True
    schemas.validate_document(evaluation)
    for key in ("files", "actual_overlaps_posterior"):
        bad = {k: v for k, v in evaluation.items() if k != key}
        with pytest.raises(schemas.SchemaError, match=f"'{key}' is a required"):
            schemas.validate_document(bad)
    with pytest.raises(schemas.SchemaError, match="'posterior' was unexpected"):
        schemas.validate_document({**comparison, "expected": evaluation["expected"]})


def _fails(doc: dict[str, Any], mangles: list[tuple[Callable[[Any], None], str]]) -> None:
    schemas.validate_document(doc)
    for mangle, why in mangles:
        bad = copy.deepcopy(doc)
        mangle(bad)
        with pytest.raises(schemas.SchemaError, match=why):
            schemas.validate_document(bad)


@pytest.fixture(scope="module")
def ranked() -> dict[str, Any]:
    data: dict[str, Any] = document(invoke("rank", "--problem", GEAR, "-k", "1", "--runs",
                                           "100", "--db", "standin", "--json"))
    return data


@pytest.fixture(scope="module")
def executed(ranked: dict[str, Any], tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[Path, dict[str, Any], dict[str, Any]]:
    """The ranked plan executed in the stand-in world: its runs file, the file's line and
    the execution document."""
    tmp = tmp_path_factory.mktemp("executed")
    plan, runs = tmp / "chosen.plan", tmp / "runs.jsonl"
    plan.write_text("".join(f"({a.replace('(', ' ').replace(',', '').rstrip(')')})\n"
                            for a in ranked["plans"][0]["actions"]))
    execution = document(invoke("execute", "--plan", str(plan), "--problem", GEAR,
                                "--backend", "standin", "--seed", "1", "--save-runs", str(runs),
                                "--json"))
    return runs, document(runs.read_text(encoding="utf-8")), execution


def test_an_executed_run_line(executed: tuple[Path, dict[str, Any], dict[str, Any]]) -> None:
    _, line, execution = executed
    assert line["plan"]["name"] == "plan:chosen.plan"
    assert line["observations"] == execution["observations"]
    _fails(line, [
        (_drop("plan", "steps"), r"at \$.plan: 'steps' is a required property"),
        (_drop("observations", 0, "action"), r"at \$.observations\[0\]: 'action' is a requ"),
        (_set(["at(robot"], "initial_state"), r"at \$.initial_state\[0\]: 'at\(robot'"),
        (_set("arena", "backend"), r"at \$.backend: 'arena' is not one of"),
    ])


def test_an_explanation(executed: tuple[Path, dict[str, Any], dict[str, Any]]) -> None:
    runs, line, _ = executed
    doc = document(invoke("explain", str(runs), "--db", "standin", "--runs", "100",
                          "--surprise", "1", "--json"))  # every step deviates
    run = doc["runs"][0]
    assert len(run["steps"]) == len(line["observations"]) and run["first_deviation"]["step"] == 1
    _fails(doc, [
        (_drop("runs", 0, "expected", "rank"), r"at \$.runs\[0\].expected: 'rank' is a req"),
        (_drop("runs", 0, "steps", 0, "outcome"), r"\.steps\[0\]: 'outcome' is a required"),
        (_drop("runs", 0, "first_deviation", "step"), r"deviation: 'step' is a required"),
        (_set(1, "runs", 0, "steps", 0, "step"), r"\.steps\[0\]: Unevaluated properties are "),
        (_drop("thresholds", "surprise"), r"at \$.thresholds: 'surprise' is a required"),
    ])


def test_an_answer_to_a_what_if() -> None:
    doc = document(invoke("ask", "What if the gripper were open, how likely am I to fetch "
                          "the large gear?", "--runs", "100", "--posterior", "0", "--json"))
    assert doc["what_if"] == doc["assessment"]["what_if"] == ["set gripper-open(robot)"]
    _fails(doc, [
        (_drop("what_if"), "'what_if' is a required property"),
        # jsonschema's own words: "should be non-empty", before 4.21 "is too short"
        (_set([], "assessment", "what_if"),
         r"at \$.assessment.what_if: \[\] (should be non-|is too short)"),
    ])


def test_a_run_report(ranked: dict[str, Any],
                      executed: tuple[Path, dict[str, Any], dict[str, Any]],
                      tmp_path: Path) -> None:
    # run itself needs the Drake arena (tests/test_readme.py checks its report.json): this
    # report is built from a stand-in execution of the ranked plan the way executive/job.py
    # builds it. The run was recorded nowhere, so the update leaves the experience as it was.
    runs, line, ex = executed
    expected = tmp_path / "expected.jsonl"
    invoke("assess", "--plan", str(runs.parent / "chosen.plan"), "--problem", GEAR, "--runs",
           "100", "--db", "standin", "--save-runs", str(expected))
    n = len(embedded("standin").observations)
    p = ranked["plans"][0]["assessment"]["success_probability"]
    report = {
        "schema": "selfassess.run-report/1", "goal": ranked["task"], "problem": line["problem"],
        "database": "standin", "seeded": 0, "seed": line["seed"], "recorded": False,
        "directory": str(runs.parent), "ranking": ranked, "chosen": 1,
        "plan_file": str(runs.parent / "chosen.plan"), "episode": line["episode"],
        "replay": None, "events": str(runs.parent / "events.jsonl"),
        "timeline": str(runs.parent / "run.html"),
        "execution": {"success": ex["success"], "duration": ex["duration"],
                      "wall_seconds": ex["wall_seconds"],
                      "failure_location": line["failure_location"], "reason": ex["reason"],
                      "observations": len(ex["observations"]),
                      "skill_errors": ex["skill_errors"], "mode": ex["mode"],
                      "plan": line["plan"], "initial_state": line["initial_state"],
                      "steps": ex["observations"], "switches": []},
        "update": {"observations_before": n, "observations_after": n,
                   "success_probability_before": p, "success_probability_after": p},
        "comparison": one_run(read_runs(str(expected)), read_runs(str(runs))[0]),
    }
    _fails(schemas.loads(json_text(report)), [  # the report as run writes it
        (_drop("problem"), "'problem' is a required property"),
        (_drop("seed"), "'seed' is a required property"),
        (_set("no", "recorded"), r"at \$.recorded: 'no' is not of type 'boolean'"),
        (_drop("execution", "steps"), r"at \$.execution: 'steps' is a required property"),
        (_set(None, "execution", "plan"), r"at \$.execution.plan: None is not of type 'obj"),
        (_drop("execution", "steps", 0, "after"), r"steps\[0\]: 'after' is a required"),
    ])


def test_a_step_scored_at_the_action_level_fits(fetchit_problem: Any) -> None:
    """A drive between two part stations of types the arena's training never drove between
    (its onboard assemblies go from the screws to the gears to the gearbox parts, never from
    a gearbox part back to a screw) is estimated from goto on arguments of other types: its
    score, as the run's events and explain carry it, fits the schema."""
    from selfassess.assess.experience.observation import Observation
    from selfassess.assess.model.deviation import score_step
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.domains.model import Atom

    model = LearnedModel(fetchit_problem.domain, embedded("default").observations,
                         fetchit_problem.objects)
    before = frozenset({Atom("at", ("robot", "gearboxbottom")), Atom("hand-empty", ("robot",))})
    after = frozenset({Atom("at", ("robot", "screw1")), Atom("hand-empty", ("robot",))})
    step = score_step(model, Observation("goto", ("robot", "screw1", "gearboxbottom"), before,
                                         after, 9.7,
                                         path="plan / 7:goto(robot, screw1, gearboxbottom)"))
    assert step.level == "action"
    fragment = Draft202012Validator({"$ref": "explain-v1.schema.json#/$defs/step"},
                                    registry=schemas._registry()[0])
    assert not list(fragment.iter_errors(json.loads(json.dumps(step.to_json()))))
