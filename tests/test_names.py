"""The quick scan of a task's names (domains/names.py) against the full reading."""

from __future__ import annotations

import glob
import os
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_errors import TASKS

from selfassess.cli.main import cli
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.errors import TaskError
from selfassess.domains.names import check_task, scan
from selfassess.domains.tasks import Names, parse_task

from conftest import HERE

DOMAINS = [bundled_domain_dir(), *sorted(glob.glob(os.path.join(HERE, "domains", "*")))]
PAIRS = [(d, p) for d in DOMAINS for p in sorted(glob.glob(os.path.join(d, "**", "*.pddl"),
                                                           recursive=True))
         if os.path.basename(p) != "domain.pddl"]


@pytest.mark.parametrize("domain_dir,problem", PAIRS,
                         ids=[os.path.relpath(p, os.path.dirname(d)) for d, p in PAIRS])
def test_the_scan_finds_the_names_the_full_reading_does(domain_dir: str, problem: str) -> None:
    full = Names.of(load_problem(load_domain(domain_dir), problem))
    assert scan(domain_dir, problem) == Names(dict(full.callables), dict(full.objects),
                                              dict(full.types))


def test_the_default_problem_is_the_companions() -> None:
    fetchit = bundled_domain_dir()
    assert scan(fetchit, None) == scan(fetchit, os.path.join(fetchit, "problems",
                                                             "assemble.pddl"))


@pytest.mark.parametrize("task,message", TASKS, ids=[t for t, _ in TASKS])
def test_the_scan_and_the_full_check_give_the_same_error(task: str, message: str) -> None:
    problem = load_problem(load_domain(bundled_domain_dir()),
                           os.path.join(bundled_domain_dir(), "problems", "assemble.pddl"))
    with pytest.raises(TaskError) as full:
        parse_task(task, problem)
    with pytest.raises(TaskError) as quick:
        check_task(task, bundled_domain_dir(), None)
    assert str(quick.value) == str(full.value) == message


def test_a_good_task_passes_the_scan() -> None:
    check_task("fetch(robot, largegear, caddy)", bundled_domain_dir(), None)


def test_what_the_scan_cannot_read_is_left_to_the_full_reading(tmp_path: Path) -> None:
    """A domain the scan cannot read: no answer from it, and the command reports the
    domain's own mistake rather than one about the task."""
    d = tmp_path / "broken"
    shutil.copytree(bundled_domain_dir(), d)
    pddl = d / "domain.pddl"
    pddl.write_text(pddl.read_text(encoding="utf-8").replace(
        "gearbox - part)", "gearbox - )"), encoding="utf-8")
    assert scan(str(d), None) is None
    assert scan(bundled_domain_dir(), str(tmp_path / "missing.pddl")) is None
    result = CliRunner().invoke(cli, ["assess", "fetch(robot, bolt, caddy)", "--domain",
                                      str(d), "--db", "default"])
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert line.startswith(f"selfassess: {pddl}:") and "bolt" not in line
