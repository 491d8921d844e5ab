"""Plan files: the common format, read, written, checked against the deterministic model."""

from __future__ import annotations

from pathlib import Path

import pytest

from selfassess.domains.errors import TaskError
from selfassess.domains.model import Problem
from selfassess.planner import check_plan, read_plan, write_plan

FETCH = ["(goto robot largegear caddy)", "(find robot largegear)", "(opengripper robot)",
         "(grasp robot largegear)", "(pickup robot largegear)",
         "(carry robot largegear caddy)", "(place robot largegear caddy)"]


def test_roundtrip_and_check(tmp_path: Path, fetchit_problem: Problem) -> None:
    f = tmp_path / "a.plan"
    f.write_text("\n".join(FETCH) + "\n; cost = 7 (unit cost)\n")
    plan = read_plan(str(f), fetchit_problem)
    assert [s.name for s in plan.steps][:2] == ["goto", "find"]
    out = tmp_path / "b.plan"
    write_plan(plan, str(out))
    assert out.read_text().splitlines() == [*FETCH, "; cost = 7 (unit cost)"]
    write_plan(plan, str(out), cost=42)  # under the domain's own action costs
    assert out.read_text().splitlines()[-1] == "; cost = 42"
    assert [(s.name, s.args) for s in read_plan(str(out), fetchit_problem).steps] == \
        [(s.name, s.args) for s in plan.steps]


def test_numbered_plans_are_read(tmp_path: Path, fetchit_problem: Problem) -> None:
    """unified-planning's and the IPC validators' plans number their steps."""
    f = tmp_path / "numbered.plan"
    f.write_text("".join(f"{i}: {step}\n" for i, step in enumerate(FETCH)) + "; cost = 7\n")
    plan = read_plan(str(f), fetchit_problem)
    assert [f"({' '.join((s.name, *s.args))})" for s in plan.steps] == FETCH
    assert plan.steps[3].pos.line == 4 and plan.steps[3].pos.col == 4  # after "3: "
    f.write_text("0.000: (goto robot largegear caddy)\n1: fly\n")
    with pytest.raises(TaskError, match=r"a plan step is '\(action arg ...\)', found 'fly'"):
        read_plan(str(f), fetchit_problem)


def test_first_inapplicable_step_is_named(tmp_path: Path, fetchit_problem: Problem) -> None:
    f = tmp_path / "bad.plan"
    f.write_text("\n".join([FETCH[0], FETCH[4], *FETCH[5:]]) + "\n")
    plan = read_plan(str(f), fetchit_problem)
    with pytest.raises(TaskError, match=r"step 2 pickup\(robot, largegear\) is not "
                       r"applicable: its pre-condition .* does not hold") as err:
        check_plan(plan, fetchit_problem)
    assert err.value.position is not None and err.value.position.line == 2


def test_goal_must_be_reached(tmp_path: Path, fetchit_problem: Problem) -> None:
    f = tmp_path / "short.plan"
    f.write_text("\n".join(FETCH) + "\n")
    with pytest.raises(TaskError, match="the plan ends without reaching the goal"):
        check_plan(read_plan(str(f), fetchit_problem), fetchit_problem)  # the goal is the kit
