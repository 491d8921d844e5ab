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
    assert out.read_text().splitlines() == FETCH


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
