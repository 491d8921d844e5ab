"""``selfassess ask`` in ordinary wording: the task found by the names the domain and the
problem have, named in every answer, and an error that points at the word it cannot place.
The forms understood before stay pinned by tests/test_cli.py's ``test_ask``."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from selfassess.cli.main import cli
from selfassess.domains.errors import TaskError
from selfassess.domains.model import Problem
from selfassess.executive.ask import parse_question

QUESTIONS = [
    ("How likely am I to succeed at assembling?", "success", "assemble(robot, caddy)"),
    ("What is my most likely failure when fetching the small gear?", "failures",
     "fetch(robot, smallgear, caddy)"),
    ("How long will fetching the gearbox top take?", "duration",
     "fetch(robot, gearboxtop, caddy)"),
    ("How likely am I to fetch a large gear?", "success", "fetch(robot, largegear, caddy)"),
    ("How long will it take to fetch screw 2?", "duration", "fetch(robot, screw2, caddy)"),
    ("What is my chance of completing the assembly?", "success", "assemble(robot, caddy)"),
    ("Where will I fail delivering the caddy?", "failures", "deliver(robot, caddy)"),
    ("How long will it take to pick up the large gear?", "duration",
     "pickup(robot, largegear)"),
    ("How long does fetch-top take for the gearbox bottom?", "duration",
     "fetch-top(robot, gearboxbottom, caddy)"),
]


@pytest.mark.parametrize("question,kind,task", QUESTIONS, ids=[q for q, _, _ in QUESTIONS])
def test_the_task_of_a_question(question: str, kind: str, task: str,
                                fetchit_problem: Problem) -> None:
    q = parse_question(question, fetchit_problem)
    assert (q.kind, str(q.task)) == (kind, task)


def test_another_domain_by_its_own_names(shuttle_problem: Problem) -> None:
    q = parse_question("How likely is the robot to succeed at shuttling the caddy to the "
                       "assembly?", shuttle_problem)
    assert str(q.task) == "shuttle(bot, caddy, assembly)"
    with pytest.raises(TaskError, match=r"^<question>:1:15: which place for \?p of "
                                        r"'shuttle'\? name one of: assembly, desk$"):
        parse_question("How long will shuttling the caddy take?", shuttle_problem)


ERRORS = [
    ("How likely am I to fetch the huge gear?",
     "<question>:1:30: cannot place 'huge' in a question about 'fetch' (?a - agent, "
     "?p - part, ?c - container); objects: caddy, gearboxbottom, gearboxtop, largegear, "
     "robot, screw1, screw2, smallgear"),
    ("How likely am I to succeed at assmbling?",
     "<question>:1:31: no task named in the question: 'assmbling' is no action or script of "
     "domain 'fetchit' (did you mean 'assemble'?); name one of: assemble, "),
    ("How long to fetch a gear?",
     "<question>:1:21: which gear for ?p of 'fetch'? 'gear' could be any of: largegear, "
     "smallgear"),
    ("How likely am I to fetch the small gear and the large gear?",
     "<question>:1:49: 'large gear' has no place in fetch(robot, smallgear, caddy)"),
    ("How likely are you to complete fetch(robot, hugegear, caddy)?",
     "<question>:1:32: unknown object 'hugegear'; objects of type part: "),
    ("How are you today?", "<question>:1:13: no task named in the question: 'today' is no "
     "action or script of domain 'fetchit'; name one of: "),
]


@pytest.mark.parametrize("question,message", ERRORS, ids=[q for q, _ in ERRORS])
def test_the_error_points_at_the_word(question: str, message: str) -> None:
    result = CliRunner().invoke(cli, ["ask", question, "--db", "standin", "--runs", "10"])
    assert result.exit_code == 2
    assert result.stderr.startswith(f"selfassess: {message}"), result.stderr
    assert len(result.stderr.splitlines()) == 1


@pytest.mark.parametrize("question,kind,task", QUESTIONS[:3],
                         ids=[q for q, _, _ in QUESTIONS[:3]])
def test_every_answer_names_the_task(question: str, kind: str, task: str) -> None:
    result = CliRunner().invoke(cli, ["ask", question, "--db", "standin", "--runs", "200",
                                      "--posterior", "0", "--json"])
    assert result.exit_code == 0, result.stderr
    data = json.loads(result.stdout)
    assert (data["kind"], data["task"]) == (kind, task)
    assert task in data["answer"]
    opening = {"success": f"I expect to complete {task} with probability",
               "failures": f"In {task}, I am most likely to fail at",
               "duration": f"{task} should take",
               "all": f"I expect to complete {task} with probability"}[kind]
    assert data["answer"].startswith(opening), data["answer"]
