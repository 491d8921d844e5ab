"""The evaluation figures and the self-contained HTML report, rendered in a real browser.

The runs compared are real: simulated from the stand-in's training, and executed episodes of
the stand-in world (the Drake arena's own evaluation report is made the same way by
``selfassess evaluate``, tested in tests/test_arena_exec.py).
"""

from __future__ import annotations

import html
import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.cli.main import cli

from conftest import CHROMIUM, chromium, tag

TASK = "fetch(robot, largegear, caddy)"
# CI installs Debian's chromium and requires it (SELFASSESS_REQUIRE, tests/conftest.py):
# there a missing browser fails rather than skips.
needs_browser = pytest.mark.skipif(
    CHROMIUM is None, reason=tag("browser", "no chromium (Debian's chromium package)"))


def invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output + result.stderr
    return result.output


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("report")
    invoke("assess", TASK, "--db", "standin", "--runs", "500", "--seed", "3",
           "--save-runs", str(d / "expected.jsonl"))
    invoke("execute", TASK, "--backend", "standin", "--episodes", "40", "--seed", "4",
           "--save-runs", str(d / "actual.jsonl"))
    out = invoke("compare", str(d / "expected.jsonl"), str(d / "actual.jsonl"), "--report",
                 str(d))
    assert "Figures and report:" in out
    return d


def test_figures_are_png_and_svg(report_dir: Path) -> None:
    for name in ("locations", "durations"):
        png = (report_dir / f"fig-{name}.png").read_bytes()
        assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 5000
        root = ET.parse(report_dir / f"fig-{name}.svg").getroot()
        assert root.tag.endswith("svg")
    svg = (report_dir / "fig-durations.svg").read_text(encoding="utf-8")
    assert "D_KL" in svg or "D&#95;KL" in svg or "KL" in svg


def test_report_is_self_contained(report_dir: Path) -> None:
    page = (report_dir / "report.html").read_text(encoding="utf-8")
    # Nothing fetched from anywhere: no external scripts, styles, images or fonts.
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert "@import" not in page and "url(http" not in page
    assert page.count("data:image/png;base64,") == 2
    assert page.count("<svg") >= 2
    assert "Table III" in page and "Table IV" in page
    # The same runs give the same report, byte for byte.
    first = page
    invoke("compare", str(report_dir / "expected.jsonl"), str(report_dir / "actual.jsonl"),
           "--report", str(report_dir))
    assert (report_dir / "report.html").read_text(encoding="utf-8") == first


@needs_browser
def test_report_renders_in_a_headless_browser(report_dir: Path, tmp_path: Path) -> None:
    url = (report_dir / "report.html").as_uri()
    dom = chromium("--dump-dom", url, tmp=tmp_path / "profile").stdout
    # The page's own check, run by the browser after load: both PNGs decoded, both inline
    # SVGs laid out with a size, and the tables' rows there.
    body = re.search(r"<body[^>]*>", dom)
    assert body is not None, dom[:500]
    tag = body.group(0)
    assert 'data-images="2/2"' in tag, tag
    assert 'data-svgs="2/2"' in tag, tag
    rows = re.search(r'data-tables="(\d+)"', tag)
    assert rows is not None and int(rows.group(1)) >= 3 + 4
    assert "Expected and actual performance (Table III)" in dom
    assert "failure-location distance (total variation)" in dom

    # And it is drawn: a screenshot of the page has the figures' colours in it.
    shot = tmp_path / "shot.png"
    chromium(f"--screenshot={shot}", "--window-size=1100,2600", url,
              tmp=tmp_path / "profile2")
    import matplotlib.image as mpimg
    import numpy as np

    img = mpimg.imread(shot)[..., :3]
    blue = np.all(np.abs(img - np.array([0x4C, 0x72, 0xB0]) / 255) < 0.08, axis=-1).sum()
    orange = np.all(np.abs(img - np.array([0xDD, 0x84, 0x52]) / 255) < 0.08, axis=-1).sum()
    assert blue > 2000 and orange > 2000, (blue, orange)


# The run's timeline page (run.html), from the events of a real re-assessed execution of the
# stand-in model: the same page 'selfassess run' writes beside its events.jsonl.

def _events(path: Path, *alerts: str) -> list[dict[str, object]]:
    invoke("execute", TASK, "--backend", "standin", "--experience", "standin", "--events",
           str(path), "--monitor-runs", "1000", *alerts)
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines()]


@pytest.fixture(scope="module")
def timeline_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("timeline")
    _events(d / "events.jsonl")
    out = invoke("timeline", str(d / "events.jsonl"), "--out", str(d))
    assert f"wrote {d / 'run.html'}" in out
    return d


def test_timeline_page_is_self_contained(timeline_dir: Path) -> None:
    page = (timeline_dir / "run.html").read_text(encoding="utf-8")
    assert not re.search(r"""(src|href)\s*=\s*["']?(https?:|//)""", page)
    assert page.count("data:image/png;base64,") == 1 and page.count("<svg") == 1
    png = (timeline_dir / "fig-timeline.png").read_bytes()
    assert png.startswith(b"\x89PNG\r\n\x1a\n") and len(png) > 5000
    assert ET.parse(timeline_dir / "fig-timeline.svg").getroot().tag.endswith("svg")
    # The same events give the same page, byte for byte.
    invoke("timeline", str(timeline_dir / "events.jsonl"), "--out", str(timeline_dir))
    assert (timeline_dir / "run.html").read_text(encoding="utf-8") == page


def test_a_deviation_is_on_the_page(tmp_path: Path) -> None:
    from selfassess.assess.reports.figures import run_html, timeline_figures

    # A deadline no run of fetch meets: every step after the start is flagged.
    events = _events(tmp_path / "events.jsonl", "--deadline", "1")
    flagged = [e for e in events if e["deviations"]]
    assert flagged
    page = run_html(events, timeline_figures(events), "test")
    reason = flagged[0]["deviations"][0]["reason"]  # type: ignore[index]
    assert html.escape(reason) in page
    assert page.count("<tr class='deviation'>") == len(flagged)
    # The kind is drawn in the figure beside its marker, not only written in the table.
    assert "deadline" in timeline_figures(events)[0].svg


def test_timeline_refuses_a_bad_events_file(tmp_path: Path) -> None:
    bad = tmp_path / "events.jsonl"
    bad.write_text('{"schema": "selfassess.event/1", "step": 0}\n', encoding="utf-8")
    result = CliRunner().invoke(cli, ["timeline", str(bad), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    assert f"{bad}:1:1: selfassess.event/1:" in result.stderr
    assert not (tmp_path / "out").exists()


@needs_browser
def test_timeline_renders_in_a_headless_browser(timeline_dir: Path, tmp_path: Path) -> None:
    events = (timeline_dir / "events.jsonl").read_text(encoding="utf-8").splitlines()
    dom = chromium("--dump-dom", (timeline_dir / "run.html").as_uri(),
                    tmp=tmp_path / "profile").stdout
    body = re.search(r"<body[^>]*>", dom)
    assert body is not None, dom[:500]
    tag = body.group(0)
    assert 'data-images="1/1"' in tag, tag
    assert 'data-svgs="1/1"' in tag, tag
    # One row an event, under the header row.
    assert f'data-tables="{len(events) + 1}"' in tag, tag
    assert "The steps of execute-standin-0-0-" in dom
