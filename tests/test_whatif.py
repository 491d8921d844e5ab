"""What-if assessments: a problem's starting state changed (domains/whatif.py), on the
command line (``assess --set/--unset/--without``, ``ask "What if ..."``) and in the API.

The paper's example, fetching the large gear in an arena without small gears, must give the
estimate the unchanged arena gives: the learned statistics are conditioned on the
pre-condition disjuncts that hold, not on the whole state."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

import selfassess
from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains import load_problem
from selfassess.domains.errors import ModelError, TaskError
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Atom, Domain, Problem
from selfassess.domains.whatif import what_if
from selfassess.executive.ask import parse_question

from conftest import SHUTTLE, document, fetch_plan, shuttle_experience

FETCH = "fetch(robot, largegear, caddy)"


def _run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture(scope="module")
def cluttered(fetchit: Domain, tmp_path_factory: pytest.TempPathFactory) -> Problem:
    """The FetchIt! arena with a small gear lying about: atoms no large-gear action reads
    (not in the caddy: what the caddy holds, place reads)."""
    path = tmp_path_factory.mktemp("cluttered") / "cluttered.pddl"
    path.write_text("(define (problem cluttered) (:domain fetchit)\n"
                    "  (:objects robot - agent caddy - container)\n"
                    "  (:init (at robot caddy) (hand-empty robot) (knocked-over smallgear)\n"
                    "         (dropped smallgear))\n"
                    "  (:goal (and (in largegear caddy) (in smallgear caddy))))\n")
    return load_problem(fetchit, str(path))


# --- the paper's example ---------------------------------------------------------------------

def test_no_small_gears_same_estimate(cluttered: Problem) -> None:
    changed = selfassess.what_if(cluttered, without=["smallgear"])
    assert changed.changes == ("without smallgear (removed 2 atoms and 1 goal literal)",)
    assert changed.problem.init == frozenset({Atom("at", ("robot", "caddy")),
                                              Atom("hand-empty", ("robot",))})
    assert "smallgear" not in changed.problem.objects
    before = selfassess.assess_task(cluttered, FETCH, experience="default", runs=4000,
                                    seed=7, exact=True)
    after = selfassess.assess_task(changed, FETCH, experience="default", runs=4000, seed=7,
                                   exact=True)
    assert after.what_if == changed.changes and before.what_if == ()
    assert after.exact == before.exact  # exact evaluator: equal, not merely close
    assert (after.successes, after.durations) == (before.successes, before.durations)
    assert after.failure_locations == before.failure_locations
    # What an action does read changes the estimate: the same task with the gear knocked over.
    worse = selfassess.assess_task(selfassess.what_if(cluttered, set=["knocked-over(largegear)"]),
                                   FETCH, experience="default", runs=200, exact=True)
    assert worse.exact is not None and before.exact is not None
    assert worse.exact.success_probability < before.exact.success_probability - 0.5


def test_no_small_gears_on_the_command_line() -> None:
    args = ("assess", FETCH, "--runs", "2000", "--seed", "3", "--exact", "--posterior", "0",
            "--json")
    code, plain, _ = _run(*args)
    code2, changed, err = _run(*args, "--without", "smallgear")
    assert (code, code2, err) == (0, 0, "")
    a, b = document(plain), document(changed)
    assert b.pop("what_if") == ["without smallgear (removed 0 atoms and 1 goal literal)"]
    assert "what_if" not in a
    assert a == b
    code, text, _ = _run("assess", FETCH, "--runs", "100", "--posterior", "0", "--without",
                         "smallgear")
    assert code == 0
    assert "What if         without smallgear (removed 0 atoms and 1 goal literal)" in text


# --- set and unset, against a hand computation (tests/conftest.py's shuttle statistics) -------

@pytest.fixture(scope="module")
def shuttle_exp(shuttle: Domain, shuttle_problem: Problem) -> Experience:
    return shuttle_experience(shuttle, shuttle_problem)


def _exact(problem: Problem | selfassess.WhatIf, task: str, exp: Experience) -> float:
    a = selfassess.assess_task(problem, task, experience=exp, runs=200, exact=True)
    assert a.exact is not None
    return a.exact.success_probability


def test_set_makes_an_action_startable(shuttle_problem: Problem, shuttle_exp: Experience
                                       ) -> None:
    task = "put-down(bot, caddy, assembly)"
    assert _exact(shuttle_problem, task, shuttle_exp) == 0.0  # not holding the caddy
    held = what_if(shuttle_problem, set=["holding(bot, caddy)", "(near-desk bot)"],
                   unset=["hand-empty(bot)"])
    assert held.changes == ("set holding(bot, caddy)", "set near-desk(bot)",
                            "unset hand-empty(bot)")
    # put-down: 5 of 6 succeeded; Beta(1, 1) prior: (5 + 1) / (6 + 2).
    assert _exact(held, task, shuttle_exp) == pytest.approx(6 / 8)


def test_irrelevant_atoms_change_nothing_relevant_ones_do(shuttle_problem: Problem,
                                                          shuttle_exp: Experience) -> None:
    task = "shuttle(bot, caddy, assembly)"
    # grip 7/10, arm 8/10, move-to 7/8, put-down 5/6, each (k + 1) / (n + 2).
    hand = (8 / 12) * (9 / 12) * (8 / 10) * (6 / 8)
    assert _exact(shuttle_problem, task, shuttle_exp) == pytest.approx(hand)
    assert _exact(what_if(shuttle_problem, set=["looked(bot)", "arm-up(bot)"]), task,
                  shuttle_exp) == pytest.approx(hand)
    assert _exact(what_if(shuttle_problem, unset=["reachable(bot, caddy)"]), task,
                  shuttle_exp) == 0.0


def test_statistics_are_kept_per_disjunct_set(shuttle_problem: Problem,
                                              shuttle_exp: Experience) -> None:
    task = "move-to(bot, assembly)"
    assert _exact(shuttle_problem, task, shuttle_exp) == pytest.approx(8 / 10)  # Π_1+Π_2
    near = what_if(shuttle_problem, set=["near-desk(bot)"])  # only Π_1 holds now
    with pytest.raises(ModelError, match=r"^no experience of move-to\(bot, assembly\) with "
                                         r"pre-condition Π_1 "):
        _exact(near, task, shuttle_exp)


def test_set_on_the_command_line(shuttle: Domain, shuttle_problem: Problem,
                                 shuttle_exp: Experience, tmp_path: Path) -> None:
    db = str(tmp_path / "shuttle.db")
    with ExperienceStore(db, domain=domain_tag(shuttle)) as store:
        store.add_many(shuttle_exp.observations)
    code, out, err = _run("assess", "put-down(bot, caddy, assembly)", "--domain", SHUTTLE,
                          "--db", db, "--exact", "--runs", "100", "--posterior", "0",
                          "--set", "holding(bot, caddy)", "--set", "near-desk(bot)", "--json")
    assert (code, err) == (0, "")
    data = document(out)
    assert data["what_if"] == ["set holding(bot, caddy)", "set near-desk(bot)"]
    assert data["exact"]["success_probability"] == pytest.approx(0.75)


# --- mistakes: one line each, exit status 2 ------------------------------------------------------

ERRORS = [
    (["--set", "opn(robot)"],
     "cannot set 'opn(robot)': unknown predicate 'opn'; predicates of domain 'fetchit': at, "
     "caddy-loaded, dropped, grasp-from-top, grasping, gripper-open, hand-empty, holding, in, "
     "knocked-over, on, see, spilled"),
    (["--set", "at(robot, kitchen)"],
     "cannot set 'at(robot, kitchen)': unknown object 'kitchen'; objects of type location: "
     "caddy, gearboxbottom, gearboxtop, inspection, largegear, screw1, screw2, smallgear"),
    (["--unset", "(hand-empty robot caddy)"],
     "cannot unset 'hand-empty(robot, caddy)': 'hand-empty' takes 1 argument(s) "
     "(?a - agent), given 2"),
    (["--set", "holding(robot, caddy)"],
     "cannot set 'holding(robot, caddy)': 'caddy' is a container, but argument ?p of "
     "'holding' must be a part; valid: gearboxbottom, gearboxtop, largegear, screw1, screw2, "
     "smallgear"),
    (["--set", "at(robot"], "cannot read atom 'at(robot'; write it as pred(arg, ...) or "
                            "(pred arg ...)"),
    (["--without", "kitchen"],
     "cannot take away 'kitchen': no object or type of that name; objects: caddy, "
     "gearboxbottom, gearboxtop, inspection, largegear, robot, screw1, screw2, smallgear; "
     "types: agent, container, gear, gearbox, location, part, screw, station"),
    (["--without", "gear"],
     "fetch(robot, largegear, caddy) needs largegear, which 'without gear' takes away; "
     "assess a task that does not use it"),
    (["--without", "smallgear", "--set", "see(robot, smallgear)"],
     "cannot set 'see(robot, smallgear)': unknown object 'smallgear' (taken away by 'without "
     "smallgear'); objects of type part: gearboxbottom, gearboxtop, largegear, screw1, "
     "screw2"),
    (["--set", "see(robot, largegear)", "--unset", "see(robot, largegear)"],
     "cannot both set and unset 'see(robot, largegear)'"),
]


@pytest.mark.parametrize("args,message", ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_bad_changes_are_one_line(args: list[str], message: str) -> None:
    code, out, err = _run("assess", FETCH, "--runs", "10", *args)
    assert (code, out, err) == (2, "", f"selfassess: {message}\n")


def test_a_plan_without_what_it_needs(fetchit: Domain, tmp_path: Path) -> None:
    plan, problem = fetch_plan(fetchit, tmp_path)
    base = ("assess", "--plan", str(plan), "--problem", problem, "--runs", "500", "--json",
            "--posterior", "0")
    code, plain, _ = _run(*base)
    code2, changed, _ = _run(*base, "--without", "screw")
    assert (code, code2) == (0, 0)
    a, b = document(plain), document(changed)
    assert b.pop("what_if") == ["without screw (screw1, screw2) (removed 0 atoms)"]
    assert a == b
    # The API says the same.
    gear = load_problem(fetchit, problem)
    changed_api = selfassess.assess_plan(selfassess.what_if(gear, without=["screw"]), str(plan),
                                         experience=None, runs=500)
    assert changed_api.to_json() == document(changed)
    code, _, err = _run(*base, "--without", "largegear")
    assert code == 2
    assert err == (f"selfassess: plan {plan} (7 steps) needs largegear, which 'without "
                   "largegear' takes away; assess a task that does not use it\n")


# --- ask "what if ..." ---------------------------------------------------------------------------

WHAT_IFS = [
    ("What if there were no small gear, how likely am I to fetch the large gear?",
     "success", FETCH, (), (), ("smallgear",)),
    ("What if there were no screws, how long will fetching the large gear take?",
     "duration", FETCH, (), (), ("screw",)),
    ("What if the gripper were open, how likely am I to fetch the large gear?",
     "success", FETCH, ("gripper-open(robot)",), (), ()),
    ("What if the hand were not empty and the large gear were dropped, where will I fail "
     "fetching the large gear?", "failures", FETCH, ("dropped(largegear)",),
     ("hand-empty(robot)",), ()),
    ("Suppose see(robot, largegear), how likely am I to grasp the large gear?",
     "success", "grasp(robot, largegear)", ("see(robot, largegear)",), (), ()),
    ("What if the robot were at the large gear, how likely am I to find the large gear?",
     "success", "find(robot, largegear)", ("at(robot, largegear)",), (), ()),
]


@pytest.mark.parametrize("question,kind,task,sets,unsets,without", WHAT_IFS,
                         ids=[w[0] for w in WHAT_IFS])
def test_what_if_questions(question: str, kind: str, task: str, sets: tuple[str, ...],
                           unsets: tuple[str, ...], without: tuple[str, ...],
                           fetchit_problem: Problem) -> None:
    q = parse_question(question, fetchit_problem)
    assert (q.kind, str(q.task)) == (kind, task)
    assert tuple(map(str, q.set_atoms)) == sets and tuple(map(str, q.unset_atoms)) == unsets
    assert q.without == without


WHAT_IF_ERRORS = [
    ("What if the gripper were open?",
     "<question>:1:31: a what-if needs a question about a task after a comma, e.g. 'What if "
     "the gripper were open, how likely am I to fetch the large gear?'"),
    ("What if the robot were happy, how likely am I to fetch the large gear?",
     "<question>:1:24: cannot read the what-if condition at 'happy': name a predicate and its "
     "objects ('the gripper were open'), an atom ('gripper-open(robot)'), or what is not there "
     "('there were no small gear'); predicates: at, caddy-loaded, dropped, grasp-from-top, "
     "grasping, gripper-open, hand-empty, holding, in, knocked-over, on, see, spilled"),
    ("What if holding(robot, caddy), how likely am I to fetch the large gear?",
     "<question>:1:9: cannot set 'holding(robot, caddy)': 'caddy' is a container, but "
     "argument ?p of 'holding' must be a part; valid: gearboxbottom, gearboxtop, largegear, "
     "screw1, screw2, smallgear"),
    ("What if the robot were holding, how likely am I to fetch the large gear?",
     "<question>:1:24: which part for ?p of 'holding'? name one of: gearboxbottom, "
     "gearboxtop, largegear, screw1, screw2, smallgear"),
]


@pytest.mark.parametrize("question,message", WHAT_IF_ERRORS, ids=[e[0] for e in WHAT_IF_ERRORS])
def test_what_if_question_errors(question: str, message: str, fetchit_problem: Problem
                                 ) -> None:
    with pytest.raises(TaskError) as err:
        parse_question(question, fetchit_problem)
    assert str(err.value) == message


def test_ask_what_if_answers_in_the_changed_state() -> None:
    question = "What if there were no small gear, how likely am I to fetch the large gear?"
    code, out, err = _run("ask", question, "--runs", "1000", "--posterior", "0", "--json")
    assert (code, err) == (0, "")
    data = document(out)
    assert data["what_if"] == ["without smallgear (removed 0 atoms and 1 goal literal)"]
    assert data["answer"].startswith("What if: without smallgear (removed 0 atoms and 1 goal "
                                     "literal). I expect to complete " + FETCH)
    code, plain, _ = _run("ask", "How likely am I to fetch the large gear?", "--runs",
                          "1000", "--posterior", "0", "--json")
    same = document(plain)["assessment"]
    assert {**data["assessment"], "what_if": None} == {**same, "what_if": None}
    # A question's changes and the options' add up.
    code, out, _ = _run("ask", question, "--runs", "10", "--posterior", "0", "--json",
                        "--set", "gripper-open(robot)")
    assert document(out)["what_if"] == [
        "without smallgear (removed 0 atoms and 1 goal literal)", "set gripper-open(robot)"]
    code, _, err = _run("ask", "What if there were no large gear, how likely am I to fetch "
                        "the large gear?", "--runs", "10")
    assert (code, err) == (2, "selfassess: fetch(robot, largegear, caddy) needs largegear, "
                              "which 'without largegear' takes away; assess a task that "
                              "does not use it\n")
