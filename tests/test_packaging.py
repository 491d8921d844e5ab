"""A normal (non-editable) install carries everything the main job needs."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

NEEDED = [
    "selfassess/__init__.py",
    "selfassess/py.typed",
    "selfassess/assess/data/arena_experience.jsonl.gz",
    "selfassess/assess/data/arena_experience.json",
    "selfassess/assess/data/standin_experience.jsonl.gz",
    "selfassess/assess/data/standin_experience.json",
    "selfassess/assess/data/suites/calibration.json",
    "selfassess/assess/data/suites/plans/two-parts.plan",
    "selfassess/domains/fetchit/domain.pddl",
    "selfassess/domains/fetchit/domain.assess",
    "selfassess/domains/fetchit/problems/assemble.pddl",
    "selfassess/domains/fetchit/problems/fetch-largegear.pddl",
    "selfassess/domains/fetchit/problems/fetch-two.pddl",
    "selfassess/cli/main.py",
    "selfassess/executive/job.py",
    "selfassess/assess/engines/vector.py",
    "selfassess/assess/experience/sqlite.py",
    "selfassess/assess/model/learned.py",
    "selfassess/assess/reports/report.py",
    "selfassess/assess/training/standin.py",
    "selfassess/planner/planfile.py",
    "selfassess/schemas/__init__.py",
    "selfassess/schemas/common.schema.json",
    "selfassess/schemas/assessment-v1.schema.json",
    "selfassess/schemas/experience-record-v1.schema.json",
    "selfassess/schemas/suite-v1.schema.json",
]


def test_wheel_contents(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w",
                    str(tmp_path), ROOT], check=True, capture_output=True)
    (wheel,) = tmp_path.glob("selfassess-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [n for n in NEEDED if n not in names]
    assert not missing
    # Nothing generic at the top of site-packages: only the selfassess package and metadata.
    tops = {n.split("/", 1)[0] for n in names}
    assert all(t == "selfassess" or t.endswith(".dist-info") for t in tops), tops


def _lock() -> dict[str, str]:
    """requirements.lock's pins, by canonical name."""
    from packaging.utils import canonicalize_name

    pins = {}
    with open(os.path.join(ROOT, "requirements.lock"), encoding="utf-8") as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if line:
                name, version = line.split("==")
                pins[canonicalize_name(name.split("[")[0])] = version.split(";")[0].strip()
    return pins


def test_the_lock_pins_what_pyproject_allows() -> None:
    """Every requirement of the project and of its dev extra (with the extras it pulls in)
    is pinned in requirements.lock, to a version inside pyproject.toml's range; what the
    lock pins is exactly what CI installs (see .ci/run), so this catches a range changed
    without remaking the lock (.ci/lock)."""
    import tomllib

    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        project = tomllib.load(f)["project"]
    extras = project["optional-dependencies"]
    wanted, todo, done = list(project["dependencies"]), ["dev"], set()
    while todo:
        extra = todo.pop()
        done.add(extra)
        for text in extras[extra]:
            r = Requirement(text)
            if canonicalize_name(r.name) == "selfassess":
                todo += [e for e in r.extras if e not in done]
            else:
                wanted.append(text)
    pins = _lock()
    for text in wanted:
        r = Requirement(text)
        name = canonicalize_name(r.name)
        assert name in pins, f"requirements.lock does not pin {r.name} (pyproject: {text})"
        assert r.specifier.contains(pins[name], prereleases=True), \
            f"requirements.lock pins {r.name}=={pins[name]}, outside pyproject's '{text}'"


def test_ci_installs_fresh_and_from_the_lock() -> None:
    with open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8") as f:
        run = f.read()
    assert "export PIP_NO_CACHE_DIR=1" in run
    assert "pip install -c requirements.lock -e '.[dev]'" in run


# The size a module and a function may grow to before they are split (issue 28: a file a
# reader holds in mind, a function a screen or two).
MAX_FILE_LINES = 600
MAX_FUNCTION_LINES = 80


def test_no_module_or_function_of_the_package_outgrows_its_limit() -> None:
    import ast

    over = []
    for folder in ("api", "assess", "cli", "domains", "drake_arena", "executive", "planner",
                   "schemas"):
        for path in sorted(Path(ROOT, folder).rglob("*.py")):
            text = path.read_text(encoding="utf-8")
            if text.count("\n") > MAX_FILE_LINES:
                over.append(f"{path.relative_to(ROOT)}: {text.count(chr(10))} lines")
            for node in ast.walk(ast.parse(text)):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    n = (node.end_lineno or node.lineno) - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        over.append(f"{path.relative_to(ROOT)}: {node.name}() {n} lines")
    assert not over, over

