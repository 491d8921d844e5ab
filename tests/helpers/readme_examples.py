"""The README's example outputs, made by running their commands (tests/test_readme.py checks
that they still print what the README shows).

    python tests/helpers/readme_examples.py

runs every command the README marks with ``<!-- example: COMMAND -->`` as a new user would
(no experience database of their own: the embedded training; the ``run`` example in a fresh
directory) and rewrites the text block below each marker with what it printed. The ``run``
example leaves out step 3's line for each action and its trace, and is followed by a line
naming the machine and its load, which its wall times depend on.
"""

from __future__ import annotations

import os
import platform
import re
import shlex
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
README = os.path.join(os.path.dirname(os.path.dirname(HERE)), "README.md")
COMMAND = "python tests/helpers/readme_examples.py"
# A marker, the text block it heads, and for the run example the line about the machine.
EXAMPLE = re.compile(r"<!-- example: (?P<command>.+?) -->\n```text\n(?P<block>.*?)```\n"
                     r"(?P<note>\*Printed by .*?\*\n)?", re.S)
FRESH_DB = "$(mktemp -d)/experience.db"  # as the README's command says it
TMP_SHOWN = "/tmp/tmp.XXXXXXXXXX"  # how the README shows that directory


def examples(text: str) -> list[tuple[str, str]]:
    """The (command, block) of every example the README marks."""
    return [(m.group("command"), m.group("block")) for m in EXAMPLE.finditer(text)]


def readme() -> str:
    """The README's text."""
    with open(README, encoding="utf-8") as f:
        return f.read()


def execute(command: str, workdir: str) -> str:
    """What ``command`` prints, run in ``workdir`` as a new user would: no database named
    and none in the user data directory; a ``$(mktemp -d)`` database made fresh, and shown
    as mktemp names it."""
    argv = shlex.split(command)
    exe = os.path.join(os.path.dirname(sys.executable), argv[0])
    fresh = tempfile.mkdtemp(prefix="tmp.", dir=workdir)
    argv = [os.path.join(fresh, "experience.db") if a == FRESH_DB else a for a in argv[1:]]
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    env["XDG_DATA_HOME"] = os.path.join(workdir, "data")
    out = subprocess.run([exe, *argv], capture_output=True, text=True, check=True, env=env,
                         cwd=workdir).stdout
    return f"$ {command}\n" + shown(out.replace(fresh, TMP_SHOWN))


# In step 3: an action's line ('  7/32 place(...)', '123/140 ...') and the trace's lines
# (indented further than the step's own).
PER_ACTION = re.compile(r"^ {6}(?: *\d+/\d+ | {2})")


def shown(out: str) -> str:
    """The output as the README shows it: without step 3's line for each action and its
    trace."""
    lines, in_step3 = [], False
    for line in out.splitlines():
        if line.startswith("["):
            in_step3 = line.startswith("[3/")
        if not (in_step3 and PER_ACTION.match(line)):
            lines.append(line)
    return "\n".join(lines) + "\n"


# Wall-clock times: the planning's and the arena's. Nothing else in the examples varies
# between machines; the rest repeats with its seed.
WALL = (re.compile(r"(plan\(s\) in )[\d.]+( s)"), re.compile(r"(simulated in )[\d.]+( s)"))


def masked(block: str) -> str:
    """``block`` with its wall-clock times masked, for comparing two runs."""
    for pattern in WALL:
        block = pattern.sub(r"\1…\2", block)
    return block


def machine(load: float) -> str:
    """The line after the run example: where it was printed, and under what load (the
    one-minute load average as it started)."""
    return (f"*Printed by `{COMMAND}` on {time.strftime('%Y-%m-%d')}, on a "
            f"{os.cpu_count()}-core {platform.machine()} {platform.system()} machine at load "
            f"average {load:.1f}; the wall times vary with the load.*\n")


def rewrite(text: str, outputs: dict[str, tuple[str, float]]) -> str:
    """The README with each example's block replaced by its output (and the load it was
    printed under)."""
    def block(m: re.Match[str]) -> str:
        command = m.group("command")
        note = machine(outputs[command][1]) if shlex.split(command)[1] == "run" else ""
        return f"<!-- example: {command} -->\n```text\n{outputs[command][0]}```\n{note}"

    return EXAMPLE.sub(block, text)


def main() -> None:
    text = readme()
    outputs = {}
    for command, _ in examples(text):
        with tempfile.TemporaryDirectory() as workdir:
            print(f"running {command}", file=sys.stderr)
            load = os.getloadavg()[0]
            outputs[command] = (execute(command, workdir), load)
    with open(README, "w", encoding="utf-8") as f:
        f.write(rewrite(text, outputs))


if __name__ == "__main__":
    main()
