"""The command line, end to end through click's CliRunner."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.reports.compare import read_runs
from selfassess.cli.main import cli

from conftest import document

TASK = "fetch(robot, largegear, caddy)"


def invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == 0, result.output + result.stderr
    return result.stdout


def test_assess_json_has_the_documented_fields() -> None:
    data = document(invoke("assess", TASK, "--runs", "300", "--seed", "1", "--json",
                             "--db", "standin"))
    for key in ("success_probability", "success_interval", "duration", "failure_locations",
                "most_likely_failure", "failure_states", "backed_off", "root_causes"):
        assert key in data
    assert {"mean", "std", "quantiles"} <= set(data["duration"])
    lo, hi = data["success_interval"]
    assert lo <= data["success_probability"] <= hi
    total = data["success_probability"] + sum(f["probability"]
                                              for f in data["failure_locations"])
    assert total == pytest.approx(1.0)
    assert data["most_likely_failure"]["step"] == "pickup(robot, largegear)"
    assert data["standin_experience"] is True


def test_same_seed_same_numbers() -> None:
    a = invoke("assess", TASK, "--runs", "200", "--seed", "3", "--json", "--db", "standin")
    b = invoke("assess", TASK, "--runs", "200", "--seed", "3", "--json", "--db", "standin")
    c = invoke("assess", TASK, "--runs", "200", "--seed", "4", "--json", "--db", "standin")
    assert a == b
    assert a != c


def test_text_report_names_the_stand_in() -> None:
    out = invoke("assess", "assemble(robot, caddy)", "--runs", "200", "--exact", "--db",
                 "standin")
    assert "Success probability" in out and "Exact evaluator" in out
    assert "stand-in stochastic model" in out
    assert "Failure locations at level 1" in out


def test_monitor_reports_root_causes() -> None:
    out = invoke("assess", TASK, "--runs", "300", "--mode", "monitor", "--db", "standin")
    assert "Root causes" in out


@pytest.mark.parametrize("question,kind,task", [
    ("What are your expected performance measures for task fetch a large gear?", "all",
     "fetch(robot, largegear, caddy)"),
    ("What are your expected performance measures for task assemble a caddy?", "all",
     "assemble(robot, caddy)"),
    ("How likely are you to complete fetch(robot, smallgear, caddy)?", "success",
     "fetch(robot, smallgear, caddy)"),
    ("Which actions are most likely to fail when you fetch the gearbox top?", "failures",
     "fetch(robot, gearboxtop, caddy)"),
    ("How long will it take to fetch a screw?", "duration", "fetch(robot, screw1, caddy)"),
])
def test_ask(question: str, kind: str, task: str) -> None:
    data = document(invoke("ask", question, "--runs", "200", "--json", "--db", "standin"))
    assert data["kind"] == kind and data["task"] == task
    text = data["answer"]
    if kind in ("all", "success"):
        assert "I expect to complete" in text
    if kind in ("all", "duration"):
        assert "should take" in text
    if kind in ("all", "failures"):
        assert "most likely to fail" in text


def test_ask_without_a_task() -> None:
    result = CliRunner().invoke(cli, ["ask", "How are you today?", "--db", "standin"])
    assert result.exit_code == 2
    assert "no task named in the question" in result.stderr


def test_experience_import_export_summary(tmp_path: Path) -> None:
    db = tmp_path / "x.db"
    out = tmp_path / "all.jsonl"
    n = len(embedded("standin").observations)
    invoke("experience", "export", "--db", "standin", "--out", str(out))
    msg = invoke("experience", "import", str(out), "--db", str(db))
    assert msg.startswith(f"imported {n} observation(s)")
    again = invoke("experience", "import", str(out), "--db", str(db))
    assert "imported 0 observation(s)" in again and f"{n} already there" in again
    summary = document(invoke("experience", "summary", "--db", str(db), "--json"))
    assert summary["observations"] == n
    rows = {(r["call"], r["pre"]): r for r in summary["actions"]}
    assert rows[("pickup(robot, largegear)", "Π_1")]["n"] > 25
    text = invoke("experience", "summary", "--db", str(db))
    assert "pickup(robot, largegear)" in text


def test_train_resumes(tmp_path: Path) -> None:
    db = str(tmp_path / "t.db")
    args = ("train", "--backend", "standin", "--fetches", "1", "--assembles", "1", "--db", db)
    first = invoke(*args)
    assert first.startswith("ran 7 episode(s) (0 already recorded)")
    second = invoke(*args)
    assert second.startswith("ran 0 episode(s) (7 already recorded)")
    data = document(invoke("assess", TASK, "--db", db, "--runs", "100", "--json"))
    assert data["experience"].startswith(f"database {db}")
    assert data["backed_off"]  # one fetch of each part leaves much to back off


def test_compare_expected_with_actual(tmp_path: Path) -> None:
    exp, act = tmp_path / "exp.jsonl", tmp_path / "act.jsonl"
    invoke("assess", TASK, "--runs", "400", "--seed", "1", "--db", "standin", "--save-runs",
           str(exp))
    invoke("assess", TASK, "--runs", "400", "--seed", "2", "--db", "standin", "--save-runs",
           str(act))
    data = document(invoke("compare", str(exp), str(act), "--json"))
    assert data["expected"]["runs"] == 400 and data["actual"]["runs"] == 400
    assert isinstance(data["expected_inside_actual_interval"], bool)
    # Same model, different seeds: the two success rates differ by sampling noise alone,
    # at most 4.5 standard errors of a difference of two 400-run proportions.
    pe, pa = data["expected"]["success_probability"], data["actual"]["success_probability"]
    p = (pe + pa) / 2
    assert abs(pe - pa) <= 4.5 * math.sqrt(p * (1 - p) * 2 / 400)
    # Divergence and distance are noise, within the bounds of n = 400 runs a side.
    assert data["failure_location_tv"] <= tv_bound(data, 400)
    durations = [r.duration for path in (exp, act) for r in read_runs(str(path))]
    assert data["duration_kl"]["value"] <= kl_bound(durations, 400)
    text = invoke("compare", str(exp), str(act))
    assert "Expected" in text and "Actual" in text and "D_KL" in text


def tv_bound(data: dict[str, Any], n: int, z: float = 4.5) -> float:
    """What the failure-location distance of one distribution sampled twice, n runs a side,
    stays under: half the sum over outcomes of z standard errors of the difference of two
    n-run frequencies, at the frequency the two sides give together."""
    sides = [{**data[s]["failure_locations"], "success": data[s]["success_probability"]}
             for s in ("expected", "actual")]
    pooled = [(sides[0].get(k, 0.0) + sides[1].get(k, 0.0)) / 2
              for k in set(sides[0]) | set(sides[1])]
    return 0.5 * sum(z * math.sqrt(2 * max(q * (1 - q), 1 / n) / n) for q in pooled)


def kl_bound(durations: list[float], n: int, z: float = 4.5) -> float:
    """What the Gaussian D_KL of one duration distribution sampled twice, n runs a side,
    stays under. To second order D_KL = δ²/2 + (s_P/s_Q - 1)², δ the difference of the
    means in standard deviations (variance 2/n) and the ratio's variance (κ - 1)/(2n) for a
    distribution of kurtosis κ (estimated from both sides); each term at z of its errors."""
    x = np.asarray(durations, dtype=float)
    kurtosis = float(np.mean((x - x.mean()) ** 4) / x.var() ** 2)
    return z * z / n * (1 + (kurtosis - 1) / 2)


def test_plan_file(tmp_path: Path) -> None:
    plan = tmp_path / "fetch.plan"
    plan.write_text("(goto robot largegear caddy)\n(find robot largegear)\n"
                    "(opengripper robot)\n(pickup robot largegear)\n"
                    "(carry robot largegear caddy)\n(place robot largegear caddy)\n")
    data = document(invoke("assess", "--plan", str(plan), "--problem",
                             _problem("fetch-largegear.pddl"), "--runs", "300", "--json",
                             "--db", "standin"))
    assert data["task"].startswith("plan ")
    assert 0 < data["success_probability"] < 1


def _problem(name: str) -> str:
    from selfassess.domains import bundled_domain_dir

    return f"{bundled_domain_dir()}/problems/{name}"


def test_check_and_report() -> None:
    out = invoke("check")
    assert "action pickup(?a, ?p)" in out and "Π_2" in out
    rep = document(invoke("report", "--runs", "100", "--json", "--db", "standin"))
    assert [r["task"] for r in rep["assessments"]] == ["fetch(robot, largegear, caddy)",
                                        "assemble(robot, caddy)"]


def test_train_refuses_an_unknown_part(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["train", "--backend", "standin", "--parts", "bolt",
                                      "--db", str(tmp_path / "t.db")])
    assert result.exit_code == 2
    assert "unknown part 'bolt'; parts: screw1, screw2, smallgear" in result.stderr
    assert not (tmp_path / "t.db").exists()


def test_execute_episodes_save_runs_for_compare(tmp_path: Path) -> None:
    exp, act, db = (str(tmp_path / n) for n in ("exp.jsonl", "act.jsonl", "eval.db"))
    invoke("assess", TASK, "--runs", "200", "--db", "standin", "--save-runs", exp)
    out = invoke("execute", TASK, "--backend", "standin", "--episodes", "20", "--seed", "4",
                 "--db", db, "--tag", "eval", "--save-runs", act)
    assert out.splitlines()[0].startswith("episode 1/20: ")
    assert " of 20 succeeded: " in out.splitlines()[-1]
    lines = Path(act).read_text().splitlines()
    assert len(lines) == 20 and document(lines[0])["schema"] == "selfassess.run/1"
    data = document(invoke("compare", exp, act, "--json"))
    assert data["actual"]["runs"] == 20 and data["expected"]["runs"] == 200
    # Evaluation runs are tagged: they stay out of the experience assessments learn from.
    with ExperienceStore(db, create=False) as store:
        assert store.count() > 20
        assert not list(store.observations(tag="train"))
    again = invoke("execute", TASK, "--backend", "standin", "--episodes", "20", "--seed", "4",
                   "--json")
    episodes = document(again)["episodes"]
    same = [json.loads(line)["duration"] for line in lines]
    assert [e["duration"] for e in episodes] == same  # same seed, same episodes


def test_train_completes_an_episode_cut_short(tmp_path: Path) -> None:
    import sqlite3

    db = str(tmp_path / "t.db")
    args = ("train", "--backend", "standin", "--fetches", "1", "--assembles", "1", "--db", db)
    invoke(*args)
    with ExperienceStore(db, create=False) as store:
        full = store.count()
    # A crash in the middle of the last episode (assemble): its later observations missing.
    with sqlite3.connect(db) as con:
        last = con.execute("SELECT episode FROM observations ORDER BY rowid DESC LIMIT 1"
                           ).fetchone()[0]
        ids = [r[0] for r in con.execute("SELECT rowid FROM observations WHERE episode = ? "
                                         "ORDER BY rowid", (last,))]
        con.execute("DELETE FROM observations WHERE rowid >= ?", (ids[len(ids) // 2],))
    out = invoke(*args)
    assert out.startswith("ran 1 episode(s) (6 already recorded)")
    with ExperienceStore(db, create=False) as store:
        assert store.count() == full  # completed, nothing stored twice


def test_assess_with_the_arena_training() -> None:
    data = document(invoke("assess", TASK, "--runs", "300", "--db", "arena", "--json"))
    assert data["experience"].startswith("embedded arena training: the Drake FetchIt! arena")
    assert data["standin_experience"] is False
    # Every step of fetch was trained: its outcomes come from its own observations; only the
    # durations and modes of outcomes never seen back off.
    assert not [b for b in data["backed_off"] if "] outcomes: backed off" in b]
    assert data["backed_off"]


def test_run_refuses_to_record_into_the_embedded_experience() -> None:
    result = CliRunner().invoke(cli, ["run", "--db", "default"])
    assert result.exit_code == 2
    assert "'default' is read-only" in result.stderr and "\n" not in result.stderr.strip()


@pytest.mark.parametrize("group", [(), ("experience",)])
def test_the_command_lists_read_whole(group: tuple[str, ...]) -> None:
    """click cuts a command's description at its first sentence end ('e.g.' counts) or at
    the width: every command's line in a group's help is a whole description."""
    out = invoke(*group, "--help")
    lines = out.split("Commands:\n", 1)[1].splitlines()
    assert len(lines) >= 3
    for line in lines:
        _name, description = line.split(None, 1)
        assert description.endswith("."), line
        assert not description.endswith(("...", "e.g.", "i.e.")), line


def test_train_shows_its_default_parts_whole() -> None:
    out = invoke("train", "--help")
    assert "[default: (all six)]" in out
    assert "gearboxbottom." in out  # the list, wrapped at its spaces
