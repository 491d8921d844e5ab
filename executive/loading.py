"""The domain, the problem and the task a job runs on, read from their files."""

from __future__ import annotations

from typing import TYPE_CHECKING

from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.errors import DomainError
from selfassess.domains.model import Domain, Problem
from selfassess.domains.names import check_task
from selfassess.domains.tasks import Task, parse_task, script_task

if TYPE_CHECKING:
    from selfassess.planner.planfile import Plan


def load_domain_checked(domain_path: str | None, task: str | None = None,
                        problem_path: str | None = None) -> Domain:
    """The domain at ``domain_path`` (the bundled FetchIt! domain by default). With
    ``task``, its names are first checked against a quick scan of the files, so that a
    misspelt object is reported before unified-planning is loaded (seconds), in the words
    of the full check."""
    if task is not None:
        check_task(task, domain_path or bundled_domain_dir(), problem_path)
    return load_domain(domain_path or bundled_domain_dir())


def load(domain_path: str | None, problem_path: str | None, *,
         task: str | None = None) -> tuple[Domain, Problem]:
    """The domain and the problem chosen, or the defaults: the bundled domain, the problem
    its companion names."""
    domain = load_domain_checked(domain_path, task, problem_path)
    path = problem_path or domain.default_problem
    if path is None:
        raise DomainError(f"domain '{domain.name}' names no default problem: give a problem "
                          "file")
    return domain, load_problem(domain, path)


def task_of(task: str | None, plan_path: str | None, problem: Problem) -> Task:
    """The task named (``"fetch(robot, largegear, caddy)"``), or a plan file's steps as an
    anonymous script, checked to apply and to reach the goal."""
    from selfassess.planner import check_plan, plan_script, read_plan

    if plan_path is not None:
        plan = read_plan(plan_path, problem)
        check_plan(plan, problem)
        return script_task(plan_script(plan, problem))
    if task is None:
        raise DomainError("give a task or a plan file")
    return parse_task(task, problem)


def read_plan_file(path: str, problem: Problem) -> Plan:
    """A plan file (one ``(action arg ...)`` a line) of ``problem``."""
    from selfassess.planner import read_plan

    return read_plan(path, problem)
