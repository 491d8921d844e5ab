"""The public Python API (docs/guides/api.md): its example runs as written, unified-planning's
problems and plans come in, and the package installs and runs as ``python -m selfassess``."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

import selfassess
from selfassess import Domain, Problem, TaskError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, "docs", "guides", "api.md")


def example(which: int = 0) -> str:
    with open(DOC, encoding="utf-8") as f:
        blocks = re.findall(r"```python\n(.*?)```", f.read(), re.S)
    assert len(blocks) == 2  # the assessments, and the monitor
    return str(blocks[which])


def test_the_documented_example_runs(capsys: pytest.CaptureFixture[str]) -> None:
    exec(compile(example(), DOC, "exec"), {"__name__": "__doc_example__"})
    out = capsys.readouterr().out
    assert re.search(r"^fetch: P\(success\) 0\.\d\d, 95% 0\.\d\d-0\.\d\d$", out, re.M)
    assert "most likely failure: " in out
    assert "1 observation(s) in " in out
    assert re.search(r"^plan <SequentialPlan> \(\d+ steps\): P\(success\) 0\.\d\d", out, re.M)


def test_the_documented_monitor_runs(capsys: pytest.CaptureFixture[str]) -> None:
    exec(compile(example(1), DOC, "exec"), {"__name__": "__doc_example__"})
    out = capsys.readouterr().out
    assert re.search(r"^start: P\(success\) 0\.\d\d ", out, re.M)
    steps = re.findall(r"^(\d+): (\w+) took", out, re.M)
    assert [int(s) for s, _ in steps] == list(range(1, len(steps) + 1))
    assert steps[-1][1] == "pickup"  # the episode fails there, under strict semantics
    assert "after the last step: P(success) 0.0" in out and "'drop'" in out


def test_every_public_name_is_there_and_documented() -> None:
    with open(DOC, encoding="utf-8") as f:
        doc = f.read()
    for name in selfassess.__all__:
        obj = getattr(selfassess, name)
        if callable(obj) and not isinstance(obj, type):
            assert obj.__doc__, name
            assert f"`{name}(" in doc, f"docs/guides/api.md does not document {name}"


def test_import_is_light() -> None:
    # The simulation and planning modules load on first use, not with the package.
    code = ("import sys, selfassess; "
            "print(any(m.startswith(('numpy', 'selfassess.assess', 'selfassess.executive.rank'))"
            " for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "False"


def test_a_misspelt_object_is_refused_before_numpy_loads() -> None:
    # The refusal's time is the interpreter's and the check's (docs/measured/performance.md): the
    # store, numpy and unified-planning load only where a command goes on.
    code = ("import sys\n"
            "from selfassess.cli.main import main\n"
            "sys.argv = ['selfassess', 'assess', 'fetch(robot, bolt, caddy)']\n"
            "try:\n    main()\n"
            "except SystemExit as e:\n"
            "    print(e.code, sorted(m for m in ('numpy', 'selfassess.assess.experience.store',"
            " 'unified_planning') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.stdout.strip() == "2 []", (done.stdout, done.stderr)
    assert "unknown object 'bolt'" in done.stderr


def test_python_m_selfassess_runs_the_command() -> None:
    done = subprocess.run([sys.executable, "-m", "selfassess", "--version"],
                          capture_output=True, text=True, check=True)
    assert done.stdout.strip().endswith(f"version {selfassess.__version__}")
    assert re.fullmatch(r"\d+\.\d+\.\d+.*", selfassess.__version__)
    bad = subprocess.run([sys.executable, "-m", "selfassess", "assess", "fetc(robot)",
                          "--db", "standin"], capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.startswith("selfassess: <task>:1:1: unknown action or script 'fetc'")


def _up_fetch(fetchit: Domain, part: str) -> Any:
    from unified_planning.io import PDDLReader

    path = os.path.join(os.path.dirname(fetchit.domain_path), "problems", f"fetch-{part}.pddl")
    return PDDLReader().parse_problem(fetchit.domain_path, path)


def test_a_up_problem_of_a_domain_reads_as_its_file_does(fetchit: Domain,
                                                          tmp_path: Path) -> None:
    up = _up_fetch(fetchit, "smallgear")
    from_up = selfassess.problem_from_up(up, fetchit, directory=tmp_path)
    from_file = selfassess.load_problem(
        fetchit, os.path.join(os.path.dirname(fetchit.domain_path), "problems",
                              "fetch-smallgear.pddl"))
    assert from_up.domain is fetchit and from_up.path == str(tmp_path / "problem.pddl")
    assert (from_up.objects, from_up.init, from_up.goal) == \
        (from_file.objects, from_file.init, from_file.goal)
    # A changed goal and state come through: a robot's own problem, not a copy of a file.
    from unified_planning.shortcuts import Not

    up.clear_goals()
    up.add_goal(Not(up.fluent("hand-empty")(up.object("robot"))))
    changed = selfassess.problem_from_up(up, fetchit, directory=tmp_path / "2")
    assert [[str(lit) for lit in conj] for conj in changed.goal] == [["¬hand-empty(robot)"]]


def test_a_up_problem_with_its_own_domain(fetchit: Domain) -> None:
    up = _up_fetch(fetchit, "largegear")
    problem = selfassess.problem_from_up(up)
    assert problem.domain.companion_path is None
    assert set(problem.domain.actions) == set(fetchit.actions)
    # No companion: an action's one success group is all its effects.
    assert [g.name for g in problem.domain.actions["pickup"].groups] == ["success"]
    # Another domain (its own name, no failure modes): the FetchIt! experience is not its.
    with pytest.raises(selfassess.ModelError, match=r"no experience of 7 action\(s\) .*"
                       r"nothing of domain fetch-largegear-domain \("):
        selfassess.assess_plan(problem, _up_plan(up), experience="standin", runs=300)


def test_a_numeric_up_problem_is_refused_by_name(fetchit: Domain, tmp_path: Path) -> None:
    from unified_planning.shortcuts import GE, Fluent, InstantaneousAction, IntType
    from unified_planning.shortcuts import Problem as UpProblem

    up = UpProblem("counter")
    x = Fluent("x", IntType())
    up.add_fluent(x, default_initial_value=0)
    inc = InstantaneousAction("inc")
    inc.add_effect(x, x + 1)
    up.add_action(inc)
    up.add_goal(GE(x, 2))
    with pytest.raises(selfassess.DomainError, match=r"^fluent 'x' of problem 'counter' is "
                                                     r"not Boolean"):
        selfassess.problem_from_up(up, fetchit)
    # Unified-planning reads numeric fluents; the assessor holds literals only.
    with pytest.raises(selfassess.DomainError, match=r"problem\.pddl:\d+:\d+: '<=' in the goal: "
                                                     r"numeric comparisons are not supported"):
        selfassess.problem_from_up(up, directory=tmp_path)


def _up_plan(up: Any) -> Any:
    from unified_planning.plans import ActionInstance, SequentialPlan

    steps = [("goTo", "robot", "largegear", "caddy"), ("find", "robot", "largegear"),
             ("openGripper", "robot"), ("grasp", "robot", "largegear"),
             ("pickup", "robot", "largegear"), ("carry", "robot", "largegear", "caddy"),
             ("place", "robot", "largegear", "caddy")]
    return SequentialPlan([ActionInstance(up.action(name.lower()),
                                          tuple(up.object(o) for o in objs))
                           for name, *objs in steps])


def test_a_sequential_plan_is_the_script_it_spells(fetchit: Domain,
                                                   fetchit_problem: Problem) -> None:
    # The paper's fetch script and the same seven actions as a unified-planning plan: the
    # same distribution of outcomes (the plan also needs the goal, here fetch's effects).
    problem = selfassess.problem_from_up(_up_fetch(fetchit, "largegear"), fetchit)
    plan = selfassess.assess_plan(problem, _up_plan(problem.up_problem), experience="standin",
                                  runs=4000, seed=3)
    script = selfassess.assess_task(problem, "fetch(robot, largegear, caddy)",
                                    experience="standin", runs=4000, seed=4)
    assert plan.task == "plan <SequentialPlan> (7 steps)"
    # Two independent estimates of one probability: within 4 standard errors of n = 4000.
    p = script.success_probability
    assert abs(plan.success_probability - p) < 4 * (2 * p * (1 - p) / 4000) ** 0.5


def test_a_bad_sequential_plan_names_its_step(fetchit: Domain) -> None:
    from unified_planning.plans import ActionInstance, SequentialPlan

    problem = selfassess.problem_from_up(_up_fetch(fetchit, "largegear"), fetchit)
    up = problem.up_problem
    late = SequentialPlan([ActionInstance(up.action("find"), (up.object("robot"),
                                                              up.object("largegear")))])
    with pytest.raises(TaskError, match=r"^<SequentialPlan>:1:1: step 1 find\(robot, "
                                        r"largegear\) is not applicable"):
        selfassess.assess_plan(problem, late, experience="standin", runs=10)
    with pytest.raises(TaskError, match="is a unified-planning SequentialPlan, not a list"):
        selfassess.assess_plan(problem, [], experience="standin", runs=10)


def test_a_recorded_observation_is_checked_and_learned_from(fetchit: Domain,
                                                            tmp_path: Path) -> None:
    db = tmp_path / "x.db"
    with selfassess.open_store(db) as store:
        with pytest.raises(selfassess.ExperienceError, match="unknown action 'fly'"):
            selfassess.record(store, fetchit, "fly", ["robot"], before=[], after=[],
                              duration=1.0)
        obs = selfassess.record(store, fetchit, "openGripper", ["robot"],
                                before=["hand-empty(robot)"],
                                after=["hand-empty(robot)", "gripper-open(robot)"],
                                duration=1.5)
        assert store.count() == 1
    assert obs.action == "opengripper" and obs.uid
    (stored,) = selfassess.load_experience(db, fetchit).observations
    assert stored == obs


def test_a_normal_install_imports_the_package_and_its_stages(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path / "wheel"), ROOT], check=True, capture_output=True)
    (wheel,) = (tmp_path / "wheel").glob("selfassess-*.whl")
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target",
                    str(target), str(wheel)], check=True, capture_output=True)
    code = ("import selfassess, selfassess.assess, selfassess.cli.main, selfassess.up; "
            "print(selfassess.__file__); print(selfassess.assess.__file__); "
            "print(selfassess.__version__)")
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=env, cwd=tmp_path).stdout.split()
    assert out[0] == str(target / "selfassess" / "__init__.py")
    assert out[1] == str(target / "selfassess" / "assess" / "__init__.py")
    assert (target / "selfassess" / "py.typed").is_file()
