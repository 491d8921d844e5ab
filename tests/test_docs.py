"""What a newcomer reads is true: the fingerprints, counts and figures the README and docs/
quote are the ones the commands print now, the prose about the README's examples says what
the examples show, and nothing committed names a path of the machine it was made on."""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner
from readme_examples import examples, readme

from selfassess.cli.main import cli

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "assess" / "data"


def pages() -> dict[str, str]:
    """Every page a reader is pointed to: the README, docs/, and the data's README."""
    files = [ROOT / "README.md", DATA / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
    return {str(f.relative_to(ROOT)): f.read_text(encoding="utf-8") for f in files}


def printed(*argv: str) -> Any:
    result = CliRunner().invoke(cli, [*argv, "--json"], env={"SELFASSESS_DB": ""})
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


@pytest.fixture(scope="module")
def fingerprints(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    """Each domain the docs name, by the fingerprint ``selfassess check`` prints for it: the
    bundled FetchIt! and the two-action gripper domain of the domain-scope tests."""
    from test_domain_scope import GRIPPER

    gripper = tmp_path_factory.mktemp("gripper")
    (gripper / "domain.pddl").write_text(GRIPPER, encoding="utf-8")
    out = {}
    for argv in ((), ("--domain", str(gripper / "domain.pddl"))):
        domain = printed("check", *argv)["domain"]
        out[domain["name"]] = domain["fingerprint"]
    return out


# The three ways the docs quote a domain's fingerprint.
QUOTED = (re.compile(r"domain (\w+)\s+\(([0-9a-f]{16})\)"),
          re.compile(r"domain (\w+) \(fingerprint ([0-9a-f]{16})\)"),
          re.compile(r'\{"name": "(\w+)", "fingerprint": "([0-9a-f]{16})"\}'))
HEX16 = re.compile(r"\b[0-9a-f]{16}\b")


def test_every_quoted_fingerprint_is_what_check_prints(fingerprints: dict[str, str]) -> None:
    seen = 0
    for page, text in pages().items():
        quoted = [(m.group(1), m.group(2), m.start(2)) for q in QUOTED for m in q.finditer(text)]
        for name, value, _ in quoted:
            assert name in fingerprints, f"{page}: a fingerprint of domain {name}, unknown"
            assert value == fingerprints[name], \
                f"{page}: domain {name} quoted as {value}; check prints {fingerprints[name]}"
        # A 16-hex-digit string not quoted as a domain's is one this test cannot hold.
        at = {pos for _, _, pos in quoted}
        loose = [m.group(0) for m in HEX16.finditer(text) if m.start() not in at]
        assert not loose, f"{page}: {loose} quoted without the domain they belong to"
        seen += len(quoted)
    assert seen >= 5  # README, experience.md: the test holds something


def _number(text: str) -> int:
    return int(text.replace(",", ""))


def test_the_embedded_training_is_quoted_as_it_is() -> None:
    """The shipped training's counts, wherever the docs give them, against what
    ``experience summary`` prints of it and its provenance."""
    summary = printed("experience", "summary", "--db", "default")
    with open(DATA / "arena_experience.json", encoding="utf-8") as f:
        provenance = json.load(f)
    assert summary["observations"] == provenance["observations"]
    n, episodes = summary["observations"], provenance["episodes"]
    text = pages()
    claims = [
        # (page, pattern, the value it must quote)
        ("assess/data/README.md", r"the embedded default: .*?; ([\d,]+) episodes, ([\d,]+) "
         r"observations", (episodes, n)),
        ("docs/guides/arena.md", r"arena version (\d+); .*?\): ([\d,]+)\s+episodes, ([\d,]+) "
         r"observations, ([\d,]+) simulated seconds",
         (provenance["arena_version"], episodes, n, round(provenance["simulated_seconds"]))),
        ("docs/guides/arena.md", r"\(seed (\d+), arena version", (provenance["seed"],)),
        ("docs/measured/evaluation.md", r"its training \(([\d,]+) episodes", (episodes,)),
        ("docs/measured/performance.md", r"arena (\d+)'s ([\d,]+) observations",
         (provenance["arena_version"], n)),
        ("docs/guides/experience.md", r"it holds ([\d,]+) observations of\s+domain fetchit", (n,)),
    ]
    for page, pattern, want in claims:
        found = re.findall(pattern, text[page], re.S)
        assert found, f"{page}: no '{pattern}'"
        for got in found:
            got = (got,) if isinstance(got, str) else got
            assert tuple(_number(g) for g in got) == want, f"{page}: {got} against {want}"
    standin = json.loads((DATA / "standin_experience.json").read_text(encoding="utf-8"))
    (got,) = re.findall(r"stand-in model, ([\d,]+) observations", text["assess/data/README.md"])
    assert _number(got) == standin["observations"]


def test_the_choice_paragraph_says_what_the_example_shows() -> None:
    text = readme()
    (block,) = [b for c, b in examples(text) if c.split()[1] == "run"]
    choice = re.search(r"Choice: plans (\d+) and (\d+) are within noise of each other .*?"
                       r"paired difference ([-\d.]+)", block)
    paragraph = text.split("The top plans' own intervals overlap", 1)[1].split("\n\n", 1)[0]
    if choice is None:  # the example's first plan is ahead beyond noise: the prose must say so
        assert "within noise (plans" not in paragraph
        assert re.search(r"Choice: plan \d+ is ahead", block), "the Choice line changed form"
    else:
        a, b, d = choice.groups()
        assert f"within noise (plans {a} and {b}, a paired\ndifference of {d})" in paragraph \
            or f"within noise (plans {a} and {b}, a paired difference of {d})" in paragraph


def test_the_suite_time_is_the_measured_one() -> None:
    """The README quotes the test suite's time from docs/measured/testing.md's measurement."""
    testing = pages()["docs/measured/testing.md"]
    section = testing.split("## How long it takes", 1)[1].split("\n## ", 1)[0]
    quickstart = readme().split("## Quickstart", 1)[1].split("\n## ", 1)[0]
    figures = re.findall(r"\b\d+ min(?: \d+ s)?\b", quickstart)
    assert figures, "the quickstart quotes no time for the suite"
    for figure in figures:
        assert re.search(rf"(?<!\d){figure}\b", section), \
            f"README quotes {figure}, docs/measured/testing.md does not"


# An absolute path of somebody's machine: a home, a work tree, a temporary directory (but
# for mktemp's placeholder the README shows), a macOS home.
ABSOLUTE = re.compile(r"(?<![\w.~-])/(?:(?:home|root|work|Users|mnt|var/folders)/[\w.-]*"
                      r"|tmp/(?!tmp\.?X{8,}/)[\w.-]+)")


def test_nothing_committed_names_a_path_of_the_machine_it_was_made_on() -> None:
    tracked = subprocess.run(["git", "ls-files", "README.md", "docs", "bench/results",
                              "assess/data", "tests/data", "domains", "schemas"],
                             cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    assert len(tracked) > 50
    bad = []
    here = str(ROOT)
    for name in tracked:
        if not name.endswith((".md", ".json", ".jsonl", ".txt", ".csv", ".html", ".svg",
                              ".pddl", ".assess", ".plan")):
            continue
        text = (ROOT / name).read_text(encoding="utf-8", errors="replace")
        for i, line in enumerate(text.splitlines(), start=1):
            if ABSOLUTE.search(line) or here in line:
                bad.append(f"{name}:{i}: {line.strip()[:120]}")
    assert not bad, "\n".join(bad)


def test_the_path_check_finds_what_it_is_for() -> None:
    for path in ("/work/suite-v4/assemble/report.html", "/home/robot/x.db",
                 "/root/.cache/selfassess/", "/tmp/pytest-of-root/x/", "/Users/me/run/",
                 "/tmp/experience.db", "/var/folders/xy/T/run", "/mnt/data/x.db"):
        assert ABSOLUTE.search(f'"files": ["{path}"]'), path
    for fine in ("/tmp/tmp.XXXXXXXXXX/experience.db", "assess/data/suites/calibration.json",
                 "~/work/x", "https://example.org/home/x"):
        assert not ABSOLUTE.search(fine), fine


def test_results_name_their_files_relative_to_where_they_are(tmp_path: Path) -> None:
    from selfassess.assess.reports.suite import load_suite
    from selfassess.domains import bundled_domain_dir
    from selfassess.domains.files import portable

    # A shipped file by its path in the repository, installed or not; a result's own files
    # relative to its directory; anything else as the user gave it.
    assert portable(load_suite("calibration").path) == "assess/data/suites/calibration.json"
    assert portable(os.path.join(bundled_domain_dir(), "problems", "assemble.pddl")) == \
        "domains/fetchit/problems/assemble.pddl"
    assert portable(str(tmp_path / "entry" / "report.html"), str(tmp_path)) == \
        os.path.join("entry", "report.html")
    assert portable(str(tmp_path / "mine.json")) == str(tmp_path / "mine.json")
    suite = json.loads((ROOT / "bench/results/calibration/suite.json").read_text("utf-8"))
    assert suite["suite_file"] == "assess/data/suites/calibration.json"
    assert os.path.isfile(ROOT / suite["suite_file"])


def test_the_docs_index_lists_every_page() -> None:
    index = (ROOT / "docs" / "README.md").read_text(encoding="utf-8")
    listed = set(re.findall(r"\]\(((?:guides|reference|measured)/[\w-]+\.md)\)", index))
    docs = ROOT / "docs"
    pages_here = {str(p.relative_to(docs)) for p in docs.rglob("*.md")} - {"README.md",
                                                                           "figures/README.md"}
    assert listed == pages_here


# A Markdown link: [text](target), the target up to a '#' or ')'.
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def test_every_relative_link_in_the_docs_leads_to_a_file() -> None:
    """A page moved (docs/ is in folders) leaves no link behind it that leads nowhere."""
    broken = []
    for name, text in pages().items():
        for target in LINK.findall(text):
            if re.match(r"[a-z]+:", target):
                continue  # http:, https:, mailto:
            if not (ROOT / name).parent.joinpath(target).exists():
                broken.append(f"{name}: {target}")
    assert not broken, broken


def test_the_readme_draws_the_layers_the_contract_checks() -> None:
    """The README's Layout diagram is the import-linter contract CI checks: its packages in
    the contract's order, and assess/'s rooms in theirs."""
    import tomllib

    config = tomllib.loads((ROOT / "pyproject.toml").read_text("utf-8"))
    contracts = {c["id"]: c for c in config["tool"]["importlinter"]["contracts"]}
    block = re.search(r"<!-- layers:.*?-->\n```text\n(.*?)```", pages()["README.md"], re.S)
    assert block is not None
    drawn = [line.split()[0].rstrip("/") for line in block.group(1).splitlines()
             if line and not line.startswith(" ")]
    assert drawn == [name.removeprefix("selfassess.")
                     for name in contracts["layers"]["layers"]]
    lines = block.group(1).splitlines()
    at = next(i for i, line in enumerate(lines) if line.startswith("assess/"))
    rooms = " ".join(line.strip() for line in lines[at:at + 2]).split("in rooms: ", 1)[1]
    assert rooms == " > ".join(
        f"({layer})" if "|" in layer else layer
        for layer in contracts["assess-rooms"]["layers"])
