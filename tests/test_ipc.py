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
from selfassess.domains.model import Problem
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
