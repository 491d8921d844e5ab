"""The README's quickstart: its two commands stay what CI runs, and the main job runs."""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def quickstart() -> list[str]:
    with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
        text = f.read()
    section = text.split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```sh\n(.*?)\n```", section, re.S)


def test_two_commands() -> None:
    cmds = quickstart()
    assert len(cmds) == 2
    assert cmds[0].startswith("python3 -m venv .venv") and "selfassess report" in cmds[0]
    assert cmds[1].endswith("python -m pytest")


def test_ci_runs_the_readme_test_command() -> None:
    with open(os.path.join(ROOT, ".ci", "run"), encoding="utf-8") as f:
        assert quickstart()[1] in f.read().splitlines()


def test_main_job_runs(tmp_path) -> None:  # type: ignore[no-untyped-def]
    # The part of the first command that runs the main job, with this environment's
    # installed entry point (setting up a fresh venv is what CI's own install exercises).
    main_job = quickstart()[0].split("&&")[-1].strip()
    argv = shlex.split(main_job)
    assert argv[0].endswith("selfassess")
    exe = os.path.join(os.path.dirname(sys.executable), "selfassess")
    # A new user has no experience database yet: the main job uses the embedded default.
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    env["XDG_DATA_HOME"] = str(tmp_path)
    out = subprocess.run([exe, *argv[1:], "--runs", "200"], capture_output=True, text=True,
                         check=True, env=env).stdout
    assert "Task            fetch(robot, largegear, caddy)" in out
    assert "Task            assemble(robot, caddy)" in out
    assert "stand-in stochastic model" in out
