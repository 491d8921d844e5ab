"""The calibration suite: the shipped definition (what it runs, that the arena can run it, its
seeds), the refusal of bad suite files, and the suite's summary and report from real
comparisons of stand-in runs, rendered in headless Chromium. The runner itself executes in
the Drake arena: tests/test_arena_exec.py."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from selfassess.assess.reports.figures import write_suite_report
from selfassess.assess.reports.suite import Entry, load_suite, row, summary, training_seed
from selfassess.cli.common import json_text
from selfassess.cli.execute import task_or_plan
from selfassess.cli.main import cli
from selfassess.domains import load_problem
from selfassess.domains.errors import SelfAssessError
from selfassess.domains.model import Domain
from selfassess.drake_arena.world import Arenas

from conftest import CHROMIUM, chromium, document, tag

SUITE = load_suite("calibration")
PARTS = ("screw1", "screw2", "smallgear", "largegear", "gearboxtop", "gearboxbottom")
DOCS = Path(__file__).parent.parent / "docs" / "measured" / "evaluation.md"


def _goal_parts(fetchit: Domain, entry: Entry) -> set[str]:
    problem = load_problem(fetchit, os.path.join(os.path.dirname(fetchit.domain_path),
                                                 entry.problem))
    return {lit.atom.args[0] for conj in problem.goal for lit in conj if lit.atom.pred == "in"}


def test_the_calibration_suite_covers_what_the_issue_asks(fetchit: Domain) -> None:
    assert len(SUITE.entries) >= 10 and SUITE.runs >= 600
    tasks = {e.task for e in SUITE.entries}
    assert {f"fetch(robot, {p}, caddy)" for p in PARTS} <= tasks
    assert "assemble(robot, caddy)" in tasks
    plans = [e for e in SUITE.entries if e.plan is not None]
    sizes = {len(_goal_parts(fetchit, e)) for e in plans}
    assert {2, 3} <= sizes
    # Alternatives: plans and scripts that fetch or assemble otherwise than fetch/assemble.
    alternatives = [e for e in SUITE.entries
                    if (e.plan is not None and len(_goal_parts(fetchit, e)) in (1, 6))
                    or (e.task or "").startswith("fetch-")]
    assert len(alternatives) >= 3
    # The docs list every entry with its runs.
    text = DOCS.read_text(encoding="utf-8")
    for e in SUITE.entries:
        assert f"| {e.name} |" in text, e.name


@pytest.mark.parametrize("entry", SUITE.entries, ids=[e.name for e in SUITE.entries])
def test_every_entry_is_executable_in_the_arena(fetchit: Domain, entry: Entry) -> None:
    problem = load_problem(fetchit, os.path.join(os.path.dirname(fetchit.domain_path),
                                                 entry.problem))
    # A plan is read and checked against the problem (every step applicable, goal reached).
    parsed = task_or_plan(entry.task, entry.plan, problem)
    objects = Arenas.check(fetchit, parsed.target, parsed.call.args)
    assert _goal_parts(fetchit, entry) <= objects


def test_the_seeds_are_disjoint_from_the_trainings_and_earlier_evaluations() -> None:
    assert training_seed() == 2019
    # docs/measured/evaluation.md: the earlier evaluations used seed 0, the recovery runs 1000–1049.
    earlier = {0, 2019, *range(1000, 1050)}
    seeds = [e.seed for e in SUITE.entries]
    lo, hi = SUITE.seed_block
    assert len(set(seeds)) == len(seeds) and all(lo <= s <= hi for s in seeds)
    assert not set(range(lo, hi + 1)) & earlier
    assert f"{lo}–{hi}" in DOCS.read_text(encoding="utf-8")


def _suite_file(tmp_path: Path, entries: list[dict[str, Any]], **extra: Any) -> Path:
    path = tmp_path / "suite.json"
    body = {"schema": "selfassess.suite/1", "name": "tiny", "description": "a test suite",
            "seed_block": {"first": 15001, "last": 15099, "why": "test"},
            "entries": entries, **extra}
    path.write_text(json.dumps(body), encoding="utf-8")
    return path


FETCH = {"name": "fetch-screw1", "task": "fetch(robot, screw1, caddy)",
         "problem": "problems/fetch-screw1.pddl", "runs": 2, "seed": 15001}


@pytest.mark.parametrize(("entries", "block", "message"), [
    ([FETCH, {**FETCH, "name": "again"}], None, "'fetch-screw1' and 'again' share the seed "
                                                "15001"),
    ([FETCH, {**FETCH, "seed": 15002}], None, "share the name fetch-screw1"),
    ([{**FETCH, "seed": 2019}], {"first": 2000, "last": 2100, "why": "x"},
     "seed 2019 is the embedded training's seed"),
    ([{**FETCH, "seed": 7}], None, "seed 7 is outside the suite's seed block 15001–15099"),
    ([{**FETCH, "task": None, "plan": "nowhere.plan"}], None, "no plan file"),
    ([{**FETCH, "plan": "x.plan"}], None, r"at \$\.entries\[0\]: .* is valid under each of"),
    ([{**FETCH, "runs": 0}], None, r"at \$\.entries\[0\]\.runs: 0 is less than the minimum"),
])
def test_a_bad_suite_is_refused_with_where_and_why(
        tmp_path: Path, entries: list[dict[str, Any]], block: dict[str, Any] | None,
        message: str) -> None:
    entries = [{k: v for k, v in e.items() if v is not None} for e in entries]
    path = _suite_file(tmp_path, entries, **({"seed_block": block} if block else {}))
    with pytest.raises(SelfAssessError, match=message) as caught:
        load_suite(str(path))
    assert str(caught.value).startswith(f"{path}:1:1: ")


def test_the_command_refuses_a_bad_entry_before_running_anything(tmp_path: Path) -> None:
    path = _suite_file(tmp_path, [FETCH, {**FETCH, "name": "bad", "seed": 15002,
                                          "task": "fetch(robot, spanner, caddy)"}])
    out = tmp_path / "out"
    result = CliRunner().invoke(cli, ["evaluate", "--suite", str(path), "--out", str(out)])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "suite entry 'bad': " in lines[0] and "spanner" in lines[0]
    assert not out.exists()
    bad = tmp_path / "broken.json"
    bad.write_text('{"schema": "selfassess.suite/1",\n  "name": }', encoding="utf-8")
    result = CliRunner().invoke(cli, ["evaluate", "--suite", str(bad), "--out", str(out)])
    assert result.exit_code == 2 and f"{bad}:2:11: not JSON" in result.stderr


def invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output + result.stderr
    return result.output


STANDIN = [("fetch-largegear", "fetch(robot, largegear, caddy)", 40),
           ("fetch-screw1", "fetch(robot, screw1, caddy)", 30),
           ("assemble", "assemble(robot, caddy)", 30)]


@pytest.fixture(scope="module")
def suite_result(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A suite's summary and report from real comparisons: each task simulated from the
    stand-in's training and executed in the stand-in world, compared as evaluate does."""
    d = tmp_path_factory.mktemp("suite")
    entries = [{"name": name, "task": task, "problem": "problems/assemble.pddl",
                "runs": runs, "seed": 15001 + i} for i, (name, task, runs) in enumerate(STANDIN)]
    suite = load_suite(str(_suite_file(d, entries)))
    rows = []
    for e in suite.entries:
        exp, act = d / f"{e.name}-expected.jsonl", d / f"{e.name}-actual.jsonl"
        invoke("assess", e.label, "--db", "standin", "--runs", "2000", "--seed", "3",
               "--save-runs", str(exp))
        invoke("execute", e.label, "--backend", "standin", "--episodes", str(e.runs),
               "--seed", str(e.seed), "--save-runs", str(act))
        rows.append(row(e, document(invoke("compare", str(exp), str(act), "--json")), e.runs))
    result = summary(suite, rows, None)
    result["files"] = write_suite_report(result, str(d))
    return d, result


def test_the_summary_fits_its_schema_and_adds_up(suite_result: tuple[Path, dict[str, Any]]
                                                  ) -> None:
    _d, result = suite_result
    doc = document(json_text(result))
    assert doc["complete"] and doc["runs_cap"] is None
    pooled = doc["pooled"]
    assert pooled["runs"] == sum(r for _n, _t, r in STANDIN)
    assert pooled["successes"] == sum(r["successes"] for r in doc["entries"])
    assert pooled["chi2"]["df"] == 3
    for r in doc["entries"]:
        lo, hi = r["actual_interval"]
        assert r["expected_inside_actual_interval"] == (lo <= r["expected_success"] <= hi)
        assert r["tv_within_noise"] == (r["failure_location_tv"] <= r["tv_noise_95"])
    assert doc["targets"]["every_expected_inside_actual_interval"] == all(
        r["expected_inside_actual_interval"] for r in doc["entries"])
    assert doc["targets"]["chi2_p_above_0_05"] == (pooled["chi2"]["p_value"] > 0.05)


def test_the_suite_report_is_self_contained(suite_result: tuple[Path, dict[str, Any]]) -> None:
    d, result = suite_result
    page = (d / "report.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert page.count("data:image/png;base64,") == 1 and page.count("<svg") >= 1
    for r in result["entries"]:
        assert f"<td>{r['name']}</td>" in page
    assert "logistic calibration slope" in page and "pooled χ²" in page
    assert {os.path.basename(f) for f in result["files"]} == {
        "fig-reliability.png", "fig-reliability.svg", "report.html"}


@pytest.mark.skipif(CHROMIUM is None,
                    reason=tag("browser", "no chromium (Debian's chromium package)"))
def test_the_suite_report_renders_in_a_headless_browser(
        suite_result: tuple[Path, dict[str, Any]], tmp_path: Path) -> None:
    d, result = suite_result
    url = (d / "report.html").as_uri()
    dom = chromium("--dump-dom", url, tmp=tmp_path / "profile").stdout
    body = re.search(r"<body[^>]*>", dom)
    assert body is not None, dom[:500]
    tag = body.group(0)
    assert 'data-images="1/1"' in tag and 'data-svgs="1/1"' in tag, tag
    rows = re.search(r'data-tables="(\d+)"', tag)
    # A header and a row an entry; the pooled table's six measures and four targets.
    assert rows is not None and int(rows.group(1)) == 1 + len(result["entries"]) + 10
    assert "Expected against actual, by entry" in dom and "Pooled calibration" in dom

    shot = tmp_path / "shot.png"
    chromium(f"--screenshot={shot}", "--window-size=1100,1800", url,
              tmp=tmp_path / "profile2")
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(shot)[..., :3]
    # The reliability diagram's bars are drawn: the expected (blue) and actual (orange)
    # colours, at the bars' alpha over white.
    colours = {}
    for name, hex_ in (("blue", "4C72B0"), ("orange", "DD8452")):
        rgb = np.array([int(hex_[i:i + 2], 16) for i in (0, 2, 4)]) / 255
        seen = 0.8 * rgb + 0.2
        colours[name] = int(np.all(np.abs(img - seen) < 0.08, axis=-1).sum())
    assert colours["blue"] > 300 and colours["orange"] > 300, colours
