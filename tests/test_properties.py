"""Property-based tests (hypothesis): the formula and script readers, the readers' errors on
mangled input, and the assessor's invariants. Every test is derandomized (the same examples
on every run) so that CI is reproducible; ``HYPOTHESIS_PROFILE=deep`` runs ten times as
many examples with fresh randomness, by hand."""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from selfassess.assess import assess
from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.observation import observation_from_json
from selfassess.assess.model.learned import LearnedModel
from selfassess.cli.main import cli
from selfassess.domains import load_domain
from selfassess.domains.errors import ExperienceError, Position, SelfAssessError
from selfassess.domains.model import Atom, Call, Domain, Goto, Problem, dnf_holds, ground_dnf
from selfassess.domains.tasks import parse_task

from conftest import SHUTTLE as _SHUTTLE

# The CI profile is sized to a budget of about half a minute for this file on a loaded
# 2-core machine: each example of a reader's test reads a domain through unified-planning
# (a tenth of a second and more), so those run tens of examples, the record reader hundreds.
settings.register_profile("ci", derandomize=True, database=None, deadline=None,
                          print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow,
                                                 HealthCheck.function_scoped_fixture])
settings.register_profile("deep", parent=settings.get_profile("ci"), derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
SCALE = 10 if os.environ.get("HYPOTHESIS_PROFILE") == "deep" else 1

SHUTTLE = Path(_SHUTTLE)
ERROR_LINE = re.compile(r"^selfassess: .+:\d+:\d+: \S.*$")

# --- the formula reader: PDDL text → unified-planning → its Dnf walker → our disjuncts ------

PREDS = ("p0", "p1", "p2", "p3")
Tree = Any  # ("atom", i) | ("and" | "or", [trees]) | ("not", tree) | ("imply", tree, tree)


def trees() -> st.SearchStrategy[Tree]:
    leaf = st.builds(lambda i: ("atom", i), st.integers(0, len(PREDS) - 1))
    return st.recursive(leaf, lambda sub: st.one_of(
        st.builds(lambda xs: ("and", xs), st.lists(sub, min_size=0, max_size=3)),
        st.builds(lambda xs: ("or", xs), st.lists(sub, min_size=1, max_size=3)),
        st.builds(lambda x: ("not", x), sub),
        st.builds(lambda x, y: ("imply", x, y), sub, sub)), max_leaves=8)


def pddl(tree: Tree) -> str:
    kind = tree[0]
    if kind == "atom":
        return f"({PREDS[tree[1]]} ?r)"
    if kind in ("and", "or"):
        return f"({kind} {' '.join(pddl(x) for x in tree[1])})"
    return f"({kind} {' '.join(pddl(x) for x in tree[1:])})"


def truth(tree: Tree, world: dict[int, bool]) -> bool:
    kind = tree[0]
    if kind == "atom":
        return world[tree[1]]
    if kind == "and":
        return all(truth(x, world) for x in tree[1])
    if kind == "or":
        return any(truth(x, world) for x in tree[1])
    if kind == "not":
        return not truth(tree[1], world)
    return not truth(tree[1], world) or truth(tree[2], world)


DOMAIN = """(define (domain prop)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions)
  (:types robot)
  (:predicates {preds} (done ?r - robot))
  (:action act
    :parameters (?r - robot)
    :precondition {formula}
    :effect (done ?r)))
"""


@given(trees())
@example(("not", ("and", [])))  # the walker once left a negated constant that crashed here
@example(("and", [("and", []), ("and", [])]))  # and made false of a conjunction of trues
@settings(max_examples=60 * SCALE)
def test_every_formula_becomes_an_equivalent_dnf(tree: Tree) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "domain.pddl"
        path.write_text(DOMAIN.format(preds=" ".join(f"({p} ?r - robot)" for p in PREDS),
                                      formula=pddl(tree)))
        try:
            domain = load_domain(str(path))
        except SelfAssessError as exc:
            # Refused only as a precondition that can never hold, and said so at its line.
            assert not any(truth(tree, dict(enumerate(bits)))
                           for bits in itertools.product([False, True], repeat=len(PREDS)))
            assert str(exc).startswith(f"{path}:")
            return
    pre = ground_dnf(domain.actions["act"].pre, {"?r": "robot"})
    for bits in itertools.product([False, True], repeat=len(PREDS)):
        world = dict(enumerate(bits))
        state = frozenset(Atom(PREDS[i], ("robot",)) for i, b in world.items() if b)
        assert dnf_holds(pre, state) == truth(tree, world), (pddl(tree), bits)


# --- the script reader ------------------------------------------------------------------------

CALLS = ("(pick-up ?r ?x)", "(move-to ?r ?p)", "(put-down ?r ?x ?p)", "(look ?r ?x)")
Step = tuple[str, int]  # ("call", index in CALLS) | ("goto", target)


def bodies() -> st.SearchStrategy[list[Step]]:
    step = st.one_of(st.builds(lambda i: ("call", i), st.integers(0, len(CALLS) - 1)),
                     st.builds(lambda n: ("goto", n), st.integers(-1, 8)))
    return st.lists(step, min_size=1, max_size=6)


def script_text(body: list[Step]) -> str:
    steps = [CALLS[x] if kind == "call" else f"(if (holding ?r ?x) (goto {x}))"
             for kind, x in body]
    return ("  (:script fuzz\n    :parameters (?r - robot ?x - thing ?p - place)\n"
            "    :effect (on ?x ?p)\n    :max-steps 20\n    :body (" + "\n           ".join(steps)
            + "))\n")


@given(bodies())
@settings(max_examples=60 * SCALE)
def test_a_script_reads_back_as_written_or_is_refused_at_its_goto(body: list[Step]) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "shuttle"
        shutil.copytree(SHUTTLE, d)
        comp = d / "domain.assess"
        text = comp.read_text()
        at = text.rindex(")")  # the companion's closing parenthesis
        comp.write_text(text[:at] + script_text(body) + text[at:])
        bad = [x for kind, x in body if kind == "goto" and not 1 <= x <= len(body)]
        try:
            domain = load_domain(str(d))
        except SelfAssessError as exc:
            assert bad, str(exc)
            # A target that is not a step number at all is found as the step is read;
            # one past the end, once the whole body is.
            low = [x for x in bad if x < 1]
            want = (f"a goto target must be a whole number of at least 1, found '{low[0]}'"
                    if low else
                    f"goto target {bad[0]} is out of range; valid steps: 1 to {len(body)}")
            assert re.fullmatch(rf"{re.escape(str(comp))}:\d+:\d+: {re.escape(want)}",
                                str(exc)), str(exc)
            return
    assert not bad
    script = domain.scripts["fuzz"]
    assert len(script.body) == len(body)
    for (kind, x), step in zip(body, script.body, strict=True):
        if kind == "goto":
            assert isinstance(step, Goto) and step.target == x
        else:
            assert isinstance(step, Call) and step.name == CALLS[x][1:].split()[0]


# --- mangled input: always a clean one-line error, never a traceback -------------------------

FILES = ("domain.pddl", "domain.assess", "problem.pddl")
TEXTS = {name: (SHUTTLE / name).read_text() for name in FILES}


@st.composite
def mangled(draw: st.DrawFn) -> tuple[str, str]:
    name = draw(st.sampled_from(FILES))
    text = TEXTS[name]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.integers(0, len(text)))
        kind = draw(st.sampled_from(("delete", "insert", "swap")))
        if kind == "delete":
            j = min(len(text), i + draw(st.integers(1, 12)))
            text = text[:i] + text[j:]
        elif kind == "insert":
            text = text[:i] + draw(st.sampled_from(["(", ")", "?", "-", " x", "\"", ";",
                                                    ":goto", "é", "\t", "99"])) + text[i:]
        else:
            j = draw(st.integers(0, len(text)))
            a, b = sorted((i, j))
            k = draw(st.integers(0, 8))
            text = text[:a] + text[b:b + k] + text[a + k:b] + text[a:a + k] + text[b + k:]
    return name, text


@given(mangled())
@settings(max_examples=75 * SCALE)
def test_mangled_domain_files_get_one_line_errors(case: tuple[str, str]) -> None:
    name, text = case
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp) / "shuttle"
        shutil.copytree(SHUTTLE, d)
        (d / name).write_text(text)
        result = CliRunner().invoke(cli, ["check", "--domain", str(d)])
    assert result.exception is None or isinstance(result.exception, SystemExit), \
        repr(result.exception)
    assert result.exit_code in (0, 2), result.output
    if result.exit_code == 2:
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and ERROR_LINE.match(lines[0]), result.stderr


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 5) | st.sampled_from(
        [0.0, -1.0, 5.5, math.inf, -math.inf, math.nan, 1e308]) |
    st.sampled_from(["", "find", "robot", "at(robot, largegear)", "at(robot", "see()", "x"]),
    lambda sub: st.lists(sub, max_size=3) | st.dictionaries(st.text(max_size=3), sub,
                                                            max_size=2), max_leaves=4)
GOOD = {"action": "find", "args": ["robot", "largegear"], "before": ["at(robot, largegear)"],
        "after": ["at(robot, largegear)", "see(robot, largegear)"], "duration": 5.0}
FIELDS = (*GOOD, "time", "source", "path", "episode", "tag", "uid", "colour")


@given(changes=st.dictionaries(st.sampled_from(FIELDS), JSON_VALUES, max_size=4),
       drop=st.sets(st.sampled_from(tuple(GOOD)), max_size=2))
@settings(max_examples=500 * SCALE)
def test_any_experience_record_is_read_or_refused_by_field(
        changes: dict[str, Any], drop: set[str], fetchit: Domain) -> None:
    record = {k: v for k, v in {**GOOD, **changes}.items() if k not in drop}
    pos = Position("log.jsonl", 3, 1)
    try:
        obs = observation_from_json(json.loads(json.dumps(record)), fetchit, pos)
    except ExperienceError as exc:
        assert str(exc).startswith("log.jsonl:3:1: ") and "\n" not in str(exc)
        return
    assert math.isfinite(obs.duration) and obs.duration >= 0
    assert obs.action in fetchit.actions and obs.uid


# --- the assessor's invariants ----------------------------------------------------------------

TASKS = ("fetch(robot, largegear, caddy)", "fetch-retry(robot, screw1, caddy)",
         "fetch(robot, gearboxtop, caddy)", "assemble(robot, caddy)", "find(robot, screw2)",
         "carry(robot, smallgear, caddy)")


@given(task=st.sampled_from(TASKS), n_obs=st.integers(0, 4000),
       mode=st.sampled_from(("strict", "monitor")),
       engine=st.sampled_from(("vector", "reference")), seed=st.integers(0, 2**31 - 1))
@settings(max_examples=30 * SCALE)
def test_assessments_are_distributions_and_repeat_with_their_seed(
        task: str, n_obs: int, mode: str, engine: str, seed: int,
        fetchit_problem: Problem, standin_experience: Experience) -> None:
    obs = standin_experience.observations[:n_obs]
    exp = Experience(obs, f"the first {n_obs} observations")
    t = parse_task(task, fetchit_problem)
    runs = 300 if engine == "vector" else 60
    try:
        model = LearnedModel(fetchit_problem.domain, exp.observations, fetchit_problem.objects)
        a = assess(fetchit_problem, t.target, t.call.args, exp, runs=runs, seed=seed,
                   mode=mode, engine=engine, model=model).assessment  # type: ignore[arg-type]
    except SelfAssessError as exc:
        # Only when nothing is left to learn from (no observations and no prior), said so.
        assert "no observations" in str(exc) or "prior" in str(exc), str(exc)
        return
    assert 0 <= a.success_probability <= 1
    assert a.successes + sum(loc.count for loc in a.failure_locations) == runs
    if mode == "monitor":
        assert sum(loc.count for loc in a.root_causes) == runs - a.successes
    assert len(a.durations) == runs
    assert all(math.isfinite(x) and x >= 0 for x in a.durations)
    lo, hi = a.success_interval
    assert 0 <= lo <= a.success_probability <= hi <= 1
    again = assess(fetchit_problem, t.target, t.call.args, exp, runs=runs, seed=seed,
                   mode=mode, engine=engine, model=model).assessment  # type: ignore[arg-type]
    assert again == a
    ex = ExactEvaluator(model, mode).evaluate(t.target, t.call.args,  # type: ignore[arg-type]
                                              fetchit_problem.init)
    assert 0 <= ex.success_probability <= 1 and ex.expected_duration >= 0
    assert math.isclose(ex.success_probability + sum(ex.failure_locations.values()), 1,
                        abs_tol=1e-9)
    assert all(0 <= p <= 1 for p in ex.failure_locations.values())


@pytest.fixture(autouse=True)
def _no_user_database(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("SELFASSESS_DB", str(tmp_path / "never.db"))
