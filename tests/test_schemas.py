"""The JSON Schemas: each is a valid schema, every command's --json output fits its own,
and an output with a key missing, renamed or not finite does not."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from jsonschema import Draft202012Validator

from selfassess import schemas
from selfassess.cli.common import json_text
from selfassess.cli.main import cli

from conftest import document

TASK = "fetch(robot, largegear, caddy)"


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
    documented = {"answer", "assessment", "check", "comparison", "evaluation", "execution",
                  "executions", "experience-record", "experience-summary", "export",
                  "import", "init", "plans", "race", "ranking", "report", "run", "run-report",
                  "training"}
    assert set(schemas.names()) == {f"selfassess.{n}/1" for n in documented}
    docs = Path(__file__).parent.parent / "docs" / "json.md"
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
    # built here from a real comparison the way cli/evaluate.py builds it.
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
