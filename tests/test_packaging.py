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
