"""Every bad input is one line, ``file:line:col: message`` naming the offender and the valid
choices, exit status 2, and nothing written."""

from __future__ import annotations

import json
import os
import shutil
import sqlite3
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.cli.main import cli

from conftest import SHUTTLE


@dataclass(frozen=True)
class Case:
    """A mutation of the shuttle domain and the error it must give."""

    id: str
    file: str
    old: str
    new: str
    message: str
    token: str  # the error points at the first occurrence of this from the mutation on


CASES = [
    Case("unknown-predicate", "domain.pddl", "(reachable ?r ?x))\n    :effect",
         "(reachabel ?r ?x))\n    :effect",
         "unknown predicate 'reachabel'; valid predicates: arm-up, at, hand-empty, holding, "
         "looked, near-desk, on, reachable", "reachabel"),
    Case("wrong-arity", "domain.pddl", "(and (hand-empty ?r) (reachable",
         "(and (hand-empty ?r ?x) (reachable",
         "predicate 'hand-empty' takes 1 argument(s) (?r - robot), given 2", "hand-empty"),
    Case("type-mismatch", "domain.pddl", "(arm-up ?r)))\n  (:action move-to",
         "(arm-up ?x)))\n  (:action move-to",
         "type mismatch: '?x' is a thing, but argument ?r of 'arm-up' must be a robot", "?x"),
    Case("unknown-type", "domain.pddl", ":parameters (?r - robot ?p - place)",
         ":parameters (?r - robto ?p - place)",
         "unknown type 'robto'; valid types: object, place, robot, thing", "robto"),
    Case("unknown-variable", "domain.pddl", ":effect (and (at ?r ?p)",
         ":effect (and (at ?r ?q)", "unknown variable '?q'; variables in scope: ?p, ?r", "?q"),
    Case("unsupported-quantifier", "domain.pddl",
         "(or (not (at ?r ?p)) (not (near-desk ?r)))", "(exists (?q - place) (at ?r ?q))",
         "'exists' is not supported here; valid connectives: and, or, not, imply", "exists"),
    Case("unbalanced", "domain.pddl", "(define (domain shuttle)", "(define (domain shuttle",
         "unbalanced '(': this list is never closed", "(define"),
    Case("unknown-requirement", "domain.pddl", ":disjunctive-preconditions)",
         ":disjunctive-preconditions :fluentz)",
         "unsupported requirement ':fluentz'; supported: :strips, :typing, "
         ":negative-preconditions, :disjunctive-preconditions, :equality, "
         ":existential-preconditions, :universal-preconditions, :quantified-preconditions, "
         ":conditional-effects, :fluents, :numeric-fluents, :adl, :durative-actions, "
         ":duration-inequalities, :timed-initial-literals, :timed-initial-effects, "
         ":action-costs, :hierarchy, :method-preconditions, :constraints, :contingent, "
         ":preferences, :time, :continuous-effects", ":fluentz"),
    Case("companion-unknown-action", "domain.assess", "(:action look", "(:action lok",
         "unknown action 'lok'; actions of the domain: look, move-to, pick-up, put-down",
         "lok"),
    Case("goto-out-of-range", "domain.assess", "(goto 1))", "(goto 9))",
         "goto target 9 is out of range; valid steps: 1 to 4", "9"),
    Case("unbounded-recursion", "domain.assess", "    :max-depth 3\n", "",
         "script 'retry-pick' calls itself (retry-pick -> retry-pick) without a bound; add "
         "':max-depth N' to 'retry-pick'", "retry-pick ?r ?x)\n"),
    Case("mutual-recursion", "domain.assess", "  ; The same call twice",
         "  (:script ping\n    :parameters (?r - robot ?x - thing)\n    :effect (looked ?r)\n"
         "    :body ((look ?r ?x) (pong ?r ?x)))\n  (:script pong\n"
         "    :parameters (?r - robot ?x - thing)\n    :effect (looked ?r)\n"
         "    :body ((ping ?r ?x)))\n  ; The same call twice",
         "script 'ping' calls itself (ping -> pong -> ping) without a bound; add "
         "':max-depth N' to 'ping'", "ping ?r ?x)))"),
    Case("unknown-call", "domain.assess", "(move-to ?r ?p)\n           (put-down",
         "(move-too ?r ?p)\n           (put-down",
         "unknown action or script 'move-too'; valid: look, look-twice, move-to, pick-up, "
         "put-down, retry-pick, shuttle, shuttle-retry", "move-too"),
    Case("call-arity", "domain.assess", "((pick-up ?r ?x)\n           (move-to",
         "((pick-up ?r)\n           (move-to",
         "'pick-up' takes 2 argument(s) (?r - robot ?x - thing), given 1", "pick-up"),
    Case("call-unknown-object", "domain.assess", "((look ?r ?x)", "((look ?r box)",
         "unknown object 'box'; a script names its parameters or domain constants: ?r, ?x, "
         "desk", "box"),
    Case("call-type-mismatch", "domain.assess", "((look ?r ?x)", "((look ?x ?x)",
         "type mismatch: '?x' is a thing, but argument ?r of 'look' must be a robot", "?x"),
    Case("group-leaves-out-effect", "domain.assess", "\n             (arm (arm-up ?r)))",
         ")", "the groups of 'pick-up' leave out effect(s) arm-up(?r): every effect belongs "
         "to one group", "((grip"),
    Case("group-not-an-effect", "domain.assess", "(arm (arm-up ?r))", "(arm (looked ?r))",
         "'looked(?r)' is not an effect of 'pick-up'; its effects: arm-up(?r), "
         "holding(?r, ?x), ¬hand-empty(?r)", "(looked"),
    Case("unknown-keyword", "domain.assess", ":max-steps 8", ":max-stepz 8",
         "unknown keyword ':max-stepz'; valid keywords: :body, :effect, :failures, "
         ":max-depth, :max-steps, :operating, :parameters, :precondition", ":max-stepz"),
    Case("unknown-group", "domain.assess", "(slipped grip", "(slipped grap",
         "unknown group 'grap'; groups: arm, grip", "grap"),
    Case("prior-out-of-range", "domain.assess", ":success 0.9", ":success 1.9",
         ":success must lie in [0, 1], found 1.9", "1.9"),
    Case("bad-goto-target", "domain.assess", "(goto 1))", "(goto one))",
         "a goto target must be a whole number of at least 1, found 'one'", "one"),
    Case("problem-unknown-object", "problem.pddl", "(reachable bot caddy))",
         "(reachable bot cady))",
         "unknown object 'cady'; valid objects: assembly, bot, caddy, desk", "cady"),
    Case("problem-unknown-predicate", "problem.pddl", "(reachable bot caddy))",
         "(reachabl bot caddy))", "unknown predicate 'reachabl'; valid predicates: arm-up, "
         "at, hand-empty, holding, looked, near-desk, on, reachable", "reachabl"),
]


def _position(text: str, start: int, token: str) -> tuple[int, int]:
    at = text.find(token, max(0, start - len(token)))
    if at < 0:  # the offender stands before the mutation (e.g. the list it left incomplete)
        at = text.rindex(token, 0, start)
    line = text.count("\n", 0, at) + 1
    col = at - (text.rfind("\n", 0, at) + 1) + 1
    return line, col


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_domain_input(case: Case, tmp_path: Path) -> None:
    d = tmp_path / "shuttle"
    shutil.copytree(SHUTTLE, d)
    path = d / case.file
    text = path.read_text()
    assert case.old in text, case.id
    start = text.index(case.old)
    mutated = text.replace(case.old, case.new, 1)
    path.write_text(mutated)
    line, col = _position(mutated, start, case.token)
    result = CliRunner().invoke(cli, ["check", "--domain", str(d)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0] == f"selfassess: {path}:{line}:{col}: {case.message}"


TASKS = [
    ("fetc(robot, largegear, caddy)", "<task>:1:1: unknown action or script 'fetc'; valid: "
     "assemble, assemble-onboard, carry, carry-perimeter, closegripper, deliver, "
     "deliver-onboard, fetch, fetch-direct, fetch-long, fetch-onboard, fetch-retry, fetch-top, "
     "find, goto, goto-perimeter, grasp, grasp-top, load-caddy, opengripper, pickup, place, "
     "place-onboard, release"),
    ("fetch(robot, largegear)", "<task>:1:1: 'fetch' takes 3 argument(s) (?a - agent, "
     "?p - part, ?c - container), given 2"),
    ("fetch(robot, hugegear, caddy)", "<task>:1:1: unknown object 'hugegear'; objects of type "
     "part: gearboxbottom, gearboxtop, largegear, screw1, screw2, smallgear"),
    ("fetch(robot, caddy, caddy)", "<task>:1:1: type mismatch: 'caddy' is a container, but "
     "argument ?p of 'fetch' must be a part; valid: gearboxbottom, gearboxtop, largegear, "
     "screw1, screw2, smallgear"),
    ("fetch robot", "<task>:1:1: cannot read task 'fetch robot'; write it as name(arg, ...), "
     "e.g. fetch(robot, largegear, caddy)"),
]


@pytest.mark.parametrize("task,message", TASKS, ids=[t for t, _ in TASKS])
def test_bad_task(task: str, message: str) -> None:
    result = CliRunner().invoke(cli, ["assess", task, "--runs", "5", "--db", "default"])
    assert result.exit_code == 2
    assert result.stderr.strip() == f"selfassess: {message}"


def test_bad_plan_step(tmp_path: Path) -> None:
    plan = tmp_path / "p.plan"
    plan.write_text("; cost = 2\n(goto robot largegear caddy)\n  (fly robot caddy)\n")
    result = CliRunner().invoke(cli, ["assess", "--plan", str(plan), "--db", "default"])
    assert result.exit_code == 2
    assert result.stderr.strip().startswith(
        f"selfassess: {plan}:3:4: unknown action or script 'fly'; valid: assemble, "
        "assemble-onboard, carry")


def test_plan_listing_a_script(tmp_path: Path) -> None:
    plan = tmp_path / "p.plan"
    plan.write_text("(fetch robot largegear caddy)\n")
    result = CliRunner().invoke(cli, ["assess", "--plan", str(plan), "--db", "default"])
    assert result.exit_code == 2
    assert "'fetch' is a script; a plan lists primitive actions" in result.stderr


GOOD = {"action": "find", "args": ["robot", "largegear"], "before": ["at(robot, largegear)"],
        "after": ["at(robot, largegear)", "see(robot, largegear)"], "duration": 5.0}
JSONL = [
    ({k: v for k, v in GOOD.items() if k != "duration"},
     "missing field(s) duration; required: action, args, before, after, duration"),
    ({**GOOD, "action": "teleport"}, "unknown action 'teleport'; actions of domain 'fetchit': "
     "carry, carry-perimeter, closegripper, deliver, deliver-onboard, find, goto, "
     "goto-perimeter, grasp, grasp-top, load-caddy, opengripper, pickup, place, place-onboard, "
     "release"),
    ({**GOOD, "duration": -1.0}, "field 'duration' must be finite and non-negative, found -1.0"),
    ({**GOOD, "duration": "5 s"}, "field 'duration' must be a number of seconds, found '5 s'"),
    ({**GOOD, "args": ["robot"]}, "arity mismatch: 'find' takes 2 argument(s), the record "
     "gives 1"),
    ({**GOOD, "before": ["at(robot)"]}, "arity mismatch in atom 'at(robot)': 'at' takes 2 "
     "argument(s)"),
    ({**GOOD, "color": "red"}, "unknown field(s) color; valid: action, args, before, after, "
     "duration, time, source, path, episode, tag, uid, domain"),
]


@pytest.mark.parametrize("record,message", JSONL, ids=[m.split(";")[0] for _, m in JSONL])
def test_bad_experience_record(record: dict[str, object], message: str,
                               tmp_path: Path) -> None:
    f = tmp_path / "log.jsonl"
    f.write_text(json.dumps(GOOD) + "\n" + json.dumps(GOOD | {"duration": 6.0}) + "\n"
                 + json.dumps(record) + "\n")
    db = tmp_path / "x.db"
    result = CliRunner().invoke(cli, ["experience", "import", str(f), "--db", str(db)])
    assert result.exit_code == 2
    assert result.stderr.strip() == f"selfassess: {f}:3:1: {message}"
    assert not db.exists()  # all or nothing: the two good records were not imported either


def test_nan_duration(tmp_path: Path) -> None:
    f = tmp_path / "log.jsonl"
    f.write_text(json.dumps(GOOD).replace("5.0", "NaN") + "\n")
    result = CliRunner().invoke(cli, ["experience", "import", str(f), "--db",
                                      str(tmp_path / "x.db")])
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"selfassess: {f}:1:1: field 'duration' must be finite "
                                     "and non-negative, found nan")
    assert not (tmp_path / "x.db").exists()


def test_truncated_last_line(tmp_path: Path) -> None:
    f = tmp_path / "log.jsonl"
    f.write_text(json.dumps(GOOD) + "\n" + json.dumps(GOOD)[:40])
    result = CliRunner().invoke(cli, ["experience", "import", str(f), "--db",
                                      str(tmp_path / "x.db")])
    assert result.exit_code == 2
    assert result.stderr.strip() == (f"selfassess: {f}:2:38: not valid JSON: Unterminated "
                                     "string (the last line is cut short: was the log "
                                     "truncated?)")
    assert not (tmp_path / "x.db").exists()


def test_not_a_database(tmp_path: Path) -> None:
    db = tmp_path / "notes.db"
    db.write_text("these are my notes, not a database\n" * 20)
    result = CliRunner().invoke(cli, ["assess", "fetch(robot, largegear, caddy)", "--db",
                                      str(db), "--runs", "5"])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"selfassess: {db}:1:1: not a selfassess experience "
                                    "database")
    assert db.read_text().startswith("these are my notes")


def test_newer_schema_is_refused(tmp_path: Path) -> None:
    db = tmp_path / "future.db"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE observations (id INTEGER)")
    con.execute("PRAGMA user_version = 99")
    con.commit()
    con.close()
    result = CliRunner().invoke(cli, ["experience", "summary", "--db", str(db)])
    assert result.exit_code == 2
    assert result.stderr.strip() == (
        f"selfassess: {db}:1:1: database schema version 99 is newer than this selfassess "
        "supports (version 4); upgrade selfassess")


def test_read_only_database(tmp_path: Path) -> None:
    """A database file the process may not write: one line, exit status 2, nothing added.
    Root ignores file modes, so as root the command runs without the capabilities that let
    it (setpriv drops CAP_DAC_OVERRIDE and CAP_FOWNER from its bounding set)."""
    db = tmp_path / "ro.db"
    f = tmp_path / "log.jsonl"
    f.write_text(json.dumps(GOOD) + "\n")
    assert CliRunner().invoke(cli, ["experience", "import", str(f), "--db", str(db)]).exit_code \
        == 0
    f.write_text(json.dumps(GOOD | {"duration": 7.0}) + "\n")
    os.chmod(db, 0o444)
    command = [sys.executable, "-c", "from selfassess.cli.main import main; main()",
               "experience", "import", str(f), "--db", str(db)]
    if os.geteuid() == 0:
        setpriv = shutil.which("setpriv")
        if setpriv is None:
            pytest.skip("running as root, and no setpriv to drop the override")
        command = [setpriv, "--bounding-set=-dac_override,-dac_read_search,-fowner",
                   *command]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip() == (f"selfassess: {db}:1:1: cannot write to the experience "
                                     "database: attempt to write a readonly database")
    with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
        assert con.execute("SELECT count(*) FROM observations").fetchone()[0] == 1


def test_click_usage_errors_are_one_line() -> None:
    result = CliRunner().invoke(cli, ["assess", "fetch(robot, largegear, caddy)", "--mode",
                                      "lazy"])
    assert result.exit_code == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert "'lazy' is not one of 'strict', 'monitor'" in result.stderr


def test_inapplicable_plan_step(tmp_path: Path) -> None:
    plan = tmp_path / "p.plan"
    plan.write_text("(goto robot largegear caddy)\n(pickup robot smallgear)\n")
    result = CliRunner().invoke(cli, ["assess", "--plan", str(plan), "--db", "default"])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"selfassess: {plan}:2:1: step 2 pickup(robot, smallgear) "
                                    "is not applicable: its pre-condition")
