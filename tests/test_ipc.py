"""Standard PDDL from the International Planning Competitions (tests/data/ipc): every
problem is checked, and planned for k = 3 with pyperplan and with Fast Downward; every plan
written is read back and validated by unified-planning's own plan validator."""

from __future__ import annotations

import importlib
import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.cli.main import cli
from selfassess.domains import load_domain, load_problem
from selfassess.domains.model import Atom, Problem
from selfassess.planner import read_plan

from conftest import HERE

IPC = Path(HERE) / "data" / "ipc"
PLANNERS = {"pyperplan": "up_pyperplan", "fast-downward": "up_fast_downward"}
# tidybot's 4,591 ground actions take unified-planning's grounders half a minute or more:
# the engine grounds the lifted problem itself, in seconds.
EXTRA = {"tidybot-opt11-strips": ["--grounder", "engine"]}


def _problems() -> list[tuple[str, str]]:
    out = []
    for d in sorted(p for p in IPC.iterdir() if p.is_dir()):
        domain = next(f for f in sorted(d.glob("*.pddl")) if "domain" in f.name)
        out.extend((str(domain), str(f)) for f in sorted(d.glob("*.pddl")) if f != domain)
    return out


PROBLEMS = _problems()
IDS = [f"{Path(p).parent.name}/{Path(p).name}" for _, p in PROBLEMS]


def test_every_domain_has_a_problem() -> None:
    assert len({Path(p).parent.name for _, p in PROBLEMS}) == 10


@pytest.mark.parametrize("domain,problem", PROBLEMS, ids=IDS)
def test_check(domain: str, problem: str) -> None:
    result = CliRunner().invoke(cli, ["check", "--domain", domain, "--problem", problem])
    assert result.exit_code == 0, result.stderr
    assert result.stdout.startswith("domain ") and "  problem " in result.stdout
    alone = CliRunner().invoke(cli, ["check", "--domain", domain])
    assert alone.exit_code == 0, alone.stderr
    assert "problem" not in alone.stdout.splitlines()[0]


def up_valid(problem: Problem, path: str) -> bool:
    """unified-planning's validator on the plan file as read back."""
    from unified_planning.plans import ActionInstance, SequentialPlan
    from unified_planning.shortcuts import PlanValidator

    up = problem.up_problem
    acts = {a.name.lower(): a for a in up.actions}
    objs = {o.name.lower(): o for o in up.all_objects}
    plan = SequentialPlan([ActionInstance(acts[s.name], [objs[x] for x in s.args])
                           for s in read_plan(path, problem).steps])
    # The validator declines problems whose numeric fluents are not all given a value
    # (UNDEFINED_INITIAL_NUMERIC: elevators' travel costs between some floors only), though
    # a plan reads only the values it needs: named, and told to skip that check.
    with PlanValidator(name="sequential_plan_validator") as v:
        v.skip_checks = True
        return bool(v.validate(up, plan))


@pytest.mark.parametrize("planner", sorted(PLANNERS))
@pytest.mark.parametrize("domain,problem", PROBLEMS, ids=IDS)
def test_plan_three_valid_plans(domain: str, problem: str, planner: str,
                                tmp_path: Path) -> None:
    importlib.import_module(PLANNERS[planner])  # an engine that fails to import fails here
    p = load_problem(load_domain(domain), problem)
    out = tmp_path / "plans"
    args = ["plan", "--domain", domain, "--problem", problem, "-k", "3", "--planner",
            planner, "--db", "default", "--out-dir", str(out),
            *EXTRA.get(Path(problem).parent.name, [])]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.stderr
    files = sorted(out.glob("plan-*.plan"))
    assert files
    for f in files:
        assert up_valid(p, str(f)), f"{f}: {f.read_text()}"
        assert f.read_text().splitlines()[-1].startswith("; cost = ")
    if p.up_problem.quality_metrics:  # the domain's own costs, not the number of steps
        assert "(unit cost)" not in files[0].read_text()
    assert os.path.basename(problem) in result.stdout


EQUALITY_DOMAIN = """(define (domain hops)
  (:requirements :strips :typing :equality :action-costs)
  (:types place - object)
  (:constants home - place)
  (:predicates (at ?p - place) (visited ?p - place))
  (:functions (total-cost) - number)
  (:action hop
    :parameters (?from ?to - place)
    :precondition (and (at ?from) (not (= ?from ?to)))
    :effect (and (not (at ?from)) (at ?to) (visited ?to) (increase (total-cost) 2))))
"""
EQUALITY_PROBLEM = """(define (problem hops-1) (:domain hops)
  (:objects shop park - place)
  (:init (at home) (= (total-cost) 0))
  (:goal (and (visited shop) (visited park) (at home)))
  (:metric minimize (total-cost)))
"""


def test_equality_constants_and_costs(tmp_path: Path) -> None:
    """:equality in a pre-condition, a domain constant, action costs; a type listed twice,
    which unified-planning 1.3 refuses, is an error at the second."""
    from selfassess.domains.model import EQUALITY, Literal, dnf_holds, ground_dnf

    (tmp_path / "domain.pddl").write_text(EQUALITY_DOMAIN.replace("place - object)",
                                                                  "place place - object)"))
    bad = CliRunner().invoke(cli, ["check", "--domain", str(tmp_path / "domain.pddl")])
    assert bad.exit_code == 2
    assert bad.stderr.strip() == (f"selfassess: {tmp_path / 'domain.pddl'}:3:17: 'place' is "
                                  "declared twice in ':types'")
    (tmp_path / "domain.pddl").write_text(EQUALITY_DOMAIN)
    (tmp_path / "p.pddl").write_text(EQUALITY_PROBLEM)
    d = load_domain(str(tmp_path / "domain.pddl"))
    hop = d.actions["hop"]
    assert Literal(Atom(EQUALITY, ("?from", "?to")), False) in hop.pre[0]
    assert d.constants == {"home": "place"} and [lit.atom.pred for lit in hop.effects] == \
        ["at", "at", "visited"]  # the cost is no STRIPS literal
    p = load_problem(d, str(tmp_path / "p.pddl"))
    state = p.init
    assert not dnf_holds(ground_dnf(hop.pre, {"?from": "home", "?to": "home"}), state)
    assert dnf_holds(ground_dnf(hop.pre, {"?from": "home", "?to": "shop"}), state)
    out = tmp_path / "plans"
    result = CliRunner().invoke(cli, ["plan", "--domain", str(tmp_path / "domain.pddl"),
                                      "--problem", str(tmp_path / "p.pddl"), "-k", "2",
                                      "--db", "default", "--out-dir", str(out)])
    assert result.exit_code == 0, result.stderr
    for f in sorted(out.glob("plan-*.plan")):
        assert up_valid(p, str(f))
        steps = len(read_plan(str(f), p).steps)
        assert f.read_text().splitlines()[-1] == f"; cost = {2 * steps}"
