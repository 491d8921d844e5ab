"""Hostile inputs (issue 16): what nothing bounded before (sizes, depths, magnitudes, output
paths) is refused in one line, exit status 2 (bad input) or 4 (a documented limit reached:
docs/reference/semantics.md, "Limits"), with nothing written. Each test names what it pins."""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import sqlite3
import subprocess
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from unified_planning.model import Fluent
from unified_planning.model.walkers import Simplifier

from selfassess.assess.engines.interpreter import RunRecord
from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.observation import observation_from_json, parse_json_lines
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.reports.compare import compare as compare_runs
from selfassess.assess.reports.compare import read_runs
from selfassess.assess.reports.figures import locations_figure
from selfassess.assess.reports.intervals import kl_gaussian, kl_knn
from selfassess.cli.common import json_text
from selfassess.cli.main import cli
from selfassess.domains import load_domain
from selfassess.domains.errors import ExperienceError, OutputError, Position
from selfassess.domains.files import claim_dir
from selfassess.domains.formulas import dnf_of, dnf_size
from selfassess.domains.limits import LimitError
from selfassess.domains.model import Call
from selfassess.domains.pddl import up_environment
from selfassess.domains.sexp import parse as sexp_parse
from selfassess.executive.text import comparison_text
from selfassess.planner import Plan, write_plan

from conftest import SHUTTLE


def shuttle_with(tmp_path: Path, file: str, old: str, new: str) -> Path:
    """A copy of the shuttle domain with ``old`` replaced by ``new`` in ``file``."""
    where = tmp_path / "shuttle"
    shutil.copytree(SHUTTLE, where)
    text = (where / file).read_text()
    assert old in text
    (where / file).write_text(text.replace(old, new, 1))
    return where


def refused(*args: str, status: int = 2) -> str:
    """The one line of standard error a refused command gives, checked: that exit status,
    no traceback, nothing on standard output."""
    result: Result = CliRunner().invoke(cli, list(args))
    assert result.exit_code == status, result.output + result.stderr
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    return lines[0]


LOOK = "  (:action look\n"
PRECONDITION = ":precondition (imply (holding ?r ?x) (arm-up ?r))"


def conjunction_of_disjunctions(n: int) -> str:
    """(and (or a1 b1) ... (or aN bN)): 2^n disjuncts in DNF, none of them equal."""
    return "(and " + " ".join(f"(or (on ?x p{i}) (at ?r p{i}))" for i in range(n)) + ")"


def with_places(tmp_path: Path, file: str, old: str, new: str) -> Path:
    """The shuttle domain with constants p0..p39 (places the formulas name) and a change."""
    where = shuttle_with(tmp_path, "domain.pddl", "(:constants desk - place)",
                         "(:constants desk " + " ".join(f"p{i}" for i in range(40))
                         + " - place)")
    text = (where / file).read_text()
    (where / file).write_text(text.replace(old, new, 1))
    return where


# --- 1. DNF explosion -----------------------------------------------------------------------

# Pins: a formula whose DNF would have 2^30 disjuncts is refused, from its size, before it is
# expanded (main hung expanding it), at the formula's file:line:col, exit status 4.
@pytest.mark.parametrize("file", ["domain.assess", "domain.pddl"])
def test_an_exponential_dnf_is_refused_before_it_is_expanded(tmp_path: Path, file: str) -> None:
    formula = conjunction_of_disjunctions(30)
    if file == "domain.assess":
        where = with_places(tmp_path, file, LOOK, f"{LOOK}    :operating {formula}\n")
    else:
        where = with_places(tmp_path, file, PRECONDITION, f":precondition {formula}")
    with pytest.raises(LimitError, match=r"DNF has up to 1,073,741,824 disjuncts, beyond the "
                       r"limit of 1,024 \(set \$SELFASSESS_MAX_DISJUNCTS to raise it\)"):
        load_domain(str(where))
    line = refused("check", "--domain", str(where), status=4)
    assert line.startswith(f"selfassess: {where / file}:")


# Pins: the limit is the environment's when set; below it the formula is expanded as before.
def test_the_disjunct_limit_can_be_lowered_and_raised(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    formula = conjunction_of_disjunctions(4)
    where = with_places(tmp_path, "domain.assess", LOOK, f"{LOOK}    :operating {formula}\n")
    monkeypatch.setenv("SELFASSESS_MAX_DISJUNCTS", "15")
    with pytest.raises(LimitError, match="up to 16 disjuncts, beyond the limit of 15"):
        load_domain(str(where))
    monkeypatch.setenv("SELFASSESS_MAX_DISJUNCTS", "16")
    assert len(load_domain(str(where)).actions["look"].operating) == 16


# --- 2. Recursion ---------------------------------------------------------------------------

# Pins: a :max-depth beyond the engines' stack is refused as the companion is read (main
# accepted 400 and 100000, then each engine died of RecursionError).
@pytest.mark.parametrize("depth", ["400", "100000"])
def test_a_max_depth_beyond_the_limit_is_refused_at_read_time(tmp_path: Path,
                                                              depth: str) -> None:
    where = shuttle_with(tmp_path, "domain.assess", ":max-depth 3", f":max-depth {depth}")
    line = refused("check", "--domain", str(where), status=4)
    assert line.endswith(f":max-depth is {int(depth):,}, beyond the limit of 100 "
                         "(a fixed bound of selfassess)")
    assert f"{where / 'domain.assess'}:" in line


# Pins: a formula nested 3,000 deep is refused by the s-expression reader, in the companion
# and in the PDDL (main: RecursionError in check, and in unified-planning's reader).
@pytest.mark.parametrize("file", ["domain.assess", "domain.pddl"])
def test_a_deeply_nested_formula_is_refused_at_read_time(tmp_path: Path, file: str) -> None:
    nest = "(not " * 3000 + "(hand-empty ?r)" + ")" * 3000
    old, new = (LOOK, f"{LOOK}    :operating {nest}\n") if file == "domain.assess" else \
        (PRECONDITION, f":precondition {nest}")
    where = shuttle_with(tmp_path, file, old, new)
    line = refused("check", "--domain", str(where), status=4)
    assert line.endswith("lists nest more than 40 deep here (a fixed bound of selfassess)")


# --- 3. :max-steps --------------------------------------------------------------------------

# Pins: a GOTO loop's :max-steps of 10^12 is refused as the companion is read (main hung,
# the vector engine growing without bound).
def test_a_huge_max_steps_is_refused_at_read_time(tmp_path: Path) -> None:
    where = shuttle_with(tmp_path, "domain.assess", ":max-steps 8", ":max-steps 1000000000000")
    line = refused("check", "--domain", str(where), status=4)
    assert line.endswith(":max-steps is 1,000,000,000,000, beyond the limit of 10,000 "
                         "(set $SELFASSESS_MAX_STEPS to raise it)")


# --- 4. --runs ------------------------------------------------------------------------------

TASK = "fetch(robot, largegear, caddy)"


# Pins: a number of runs beyond the documented limit is refused as the options are parsed,
# before any run (main took 5 GB for 10^8 and failed with numpy's _ArrayMemoryError).
@pytest.mark.parametrize("command", [["assess", TASK], ["rank"], ["explain", "runs.jsonl"],
                                     ["run"]])
def test_runs_beyond_the_limit_are_refused_before_starting(command: list[str]) -> None:
    line = refused(*command, "--runs", str(10**12), status=4)
    assert line == ("selfassess: --runs is 1,000,000,000,000, beyond the limit of "
                    "10,000,000 (set $SELFASSESS_MAX_RUNS to raise it)")


# Pins: the limit is the environment's when set, and a value that is not a count is refused.
def test_the_runs_limit_follows_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SELFASSESS_MAX_RUNS", "100")
    line = refused("assess", TASK, "--runs", "101", "--db", "standin", status=4)
    assert "--runs is 101, beyond the limit of 100" in line
    monkeypatch.setenv("SELFASSESS_MAX_RUNS", "lots")
    assert refused("assess", TASK, "--runs", "101", "--db", "standin") == \
        "selfassess: $SELFASSESS_MAX_RUNS must be a whole number of at least 1, found 'lots'"


# --- 10. --seed -1 --------------------------------------------------------------------------

# Pins: a negative seed is a usage error naming the option (main: numpy's ValueError).
@pytest.mark.parametrize("command", [["assess", TASK], ["execute", TASK, "--backend", "standin"],
                                     ["rank"]])
def test_a_negative_seed_is_refused(command: list[str]) -> None:
    line = refused(*command, "--seed", "-1", "--db", "standin")
    assert f"selfassess {command[0]}: Invalid value for '--seed': -1 is not in the range " \
        "x>=0." in line


# --- 5, 6. JSON edge cases in experience imports and runs files ---------------------------

FIND = ('"action": "find", "args": ["robot", "largegear"], "before": [], '
        '"after": ["see(robot, largegear)"]')
JSON_CASES = {
    "400-digit duration": ("{" + FIND + ', "duration": 1' + "0" * 400 + "}",
                           "field 'duration' must be at most 1e+09 seconds, found an integer "
                           "of 401 digits"),
    "5000-digit duration": ("{" + FIND + ', "duration": 1' + "0" * 5000 + "}",
                            "a number of more than 4,300 digits"),
    "deep nesting": ("[" * 100_000, "lists or objects nested too deep for a record"),
    "lone surrogate": ("{" + FIND + ', "duration": 1, "tag": "\\ud800"}',
                       "field 'tag' holds text that is not Unicode (a lone surrogate, such as "
                       "\\ud800)"),
    "duration 1e308": ("{" + FIND + ', "duration": 1e308}',
                       "field 'duration' must be at most 1e+09 seconds, found 1e+308"),
}


# Pins: each record is refused at its file:line:col, exit 2, and the new database is never
# created (main: OverflowError, ValueError, RecursionError, UnicodeEncodeError; an empty
# database file left behind; 1e308 accepted, then mean inf and std nan in reports).
@pytest.mark.parametrize("case", list(JSON_CASES))
def test_hostile_json_records_are_refused_on_import(tmp_path: Path, case: str) -> None:
    line, message = JSON_CASES[case]
    records, db = tmp_path / "records.jsonl", tmp_path / "new.db"
    records.write_text(line + "\n")
    assert refused("experience", "import", str(records), "--db", str(db)) == \
        f"selfassess: {records}:1:1: {message}"
    assert not db.exists()


# Pins: a runs file for compare is held to the same bounds (main: OverflowError).
@pytest.mark.parametrize("duration", ["1" + "0" * 400, "1e308"])
def test_hostile_durations_in_a_runs_file_are_refused(tmp_path: Path, duration: str) -> None:
    runs = tmp_path / "runs.jsonl"
    runs.write_text('{"success": true, "duration": ' + duration + "}\n")
    line = refused("compare", str(runs), str(runs))
    assert line.startswith(f"selfassess: {runs}:1:1: field 'duration' must be at most 1e+09 "
                           "seconds, found ")


# --- 8. Unwritable output paths -------------------------------------------------------------

@contextlib.contextmanager
def read_only(*paths: Path) -> Iterator[None]:
    """``paths`` (files and directories) made unwritable while the block runs: by mode, or,
    for root (whom modes do not stop), made immutable (chattr +i)."""
    modes = {p: p.stat().st_mode for p in paths}
    for p in paths:
        p.chmod(0o555 if p.is_dir() else 0o444)
    immutable = []
    try:
        if any(os.access(p, os.W_OK) for p in paths):
            for p in paths:
                if subprocess.run(["chattr", "+i", str(p)], capture_output=True,
                                  check=False).returncode != 0:
                    pytest.skip("no way to make a file unwritable for this user")
                immutable.append(p)
        yield
    finally:
        for p in immutable:
            subprocess.run(["chattr", "-i", str(p)], check=True)
        for p, mode in modes.items():
            p.chmod(mode)


@pytest.fixture
def unwritable(tmp_path: Path) -> Iterator[Path]:
    """A directory nothing can be written into."""
    where = tmp_path / "locked"
    where.mkdir()
    with read_only(where):
        yield where


def standin_runs(tmp_path: Path) -> Path:
    runs = tmp_path / "runs.jsonl"
    runs.write_text("".join(f'{{"success": {str(i % 3 > 0).lower()}, "duration": {40 + i}, '
                            f'"failure_location": "a / 1:b"}}\n' for i in range(12)))
    return runs


# Pins: every output path is checked before the work and refused in one line naming it and
# why, exit 2, nothing written (main: FileNotFoundError / PermissionError tracebacks, after
# the whole ranking or simulation was done).
def test_unwritable_outputs_are_refused(tmp_path: Path, unwritable: Path) -> None:
    cases = [
        (["rank", "--db", "standin", "--out", "/nonexistent/r.html"], "/nonexistent/r.html",
         "cannot write the ranking: No such file or directory (the directory /nonexistent "
         "does not exist)"),
        (["rank", "--db", "standin", "--out", str(unwritable / "r.html")],
         str(unwritable / "r.html"), "cannot write the ranking: "),
        (["assess", TASK, "--db", "standin", "--save-runs", str(unwritable / "runs.jsonl")],
         str(unwritable / "runs.jsonl"), "cannot write the runs: "),
        (["compare", str(standin_runs(tmp_path)), str(standin_runs(tmp_path)), "--report",
          str(unwritable / "report")], str(unwritable / "report"),
         "cannot make the directory for the report: "),
    ]
    for args, path, message in cases:
        line = refused(*args)
        assert line.startswith(f"selfassess: {path}:1:1: {message}"), line
    assert list(unwritable.iterdir()) == []


# --- 16. Temporary files --------------------------------------------------------------------

# Pins: an output's temporary file is made by tempfile, not at the predictable
# '{out}.tmp-PID': a symbolic link planted there is neither followed nor written through
# (main wrote the plan into the link's target).
def test_a_planted_temporary_name_is_not_followed(tmp_path: Path) -> None:
    victim = tmp_path / "victim.txt"
    victim.write_text("untouched\n")
    out = tmp_path / "p.plan"
    (tmp_path / f"p.plan.tmp-{os.getpid()}").symlink_to(victim)
    step = Call("look", ("bot", "caddy"), Position(str(out), 1, 1))
    write_plan(Plan((step,), str(out)), str(out))
    assert victim.read_text() == "untouched\n"
    assert out.read_text() == "(look bot caddy)\n; cost = 1 (unit cost)\n"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".p.plan")] == []


# --- 9. Math text ---------------------------------------------------------------------------

# Pins: names given to matplotlib are drawn as written: '$\frac$' no longer raises
# matplotlib's ParseSyntaxException (main left an empty report directory), '$5 and $6' is
# not typeset as math, and a backslash is drawn once.
def test_dollars_and_backslashes_in_names_are_drawn_as_written(tmp_path: Path) -> None:
    import matplotlib

    runs = tmp_path / "runs.jsonl"
    runs.write_text("".join(f'{{"task": "$\\\\frac$ task", "success": {str(i % 2 > 0).lower()},'
                            f' "duration": {10 + i}, "failure_location": "$5 and $6"}}\n'
                            for i in range(8)))
    report = tmp_path / "report"
    result = CliRunner().invoke(cli, ["compare", str(runs), str(runs), "--report",
                                      str(report)])
    assert result.exit_code == 0, result.output + result.stderr
    assert sorted(p.name for p in report.iterdir()) == [
        "fig-durations.png", "fig-durations.svg", "fig-locations.png", "fig-locations.svg",
        "report.html"]
    exp = read_runs(str(runs))
    with matplotlib.rc_context({"svg.fonttype": "none"}):  # text as text, to read it back
        svg = locations_figure(exp, exp, exp[0].task).svg
    assert "Where runs of $\\frac$ task ended" in svg
    assert "$5 and $6" in svg


# --- 12. KL estimates -----------------------------------------------------------------------

# Pins: tied durations (logged to 0.1 s) make the 1-NN estimate "not defined" rather than a
# value set by a 1e-9 floor (main: −13.6, and −20.6 for identical samples); an estimate is
# never negative; a side with no spread gives an infinite normal-fit KL (main: 5e11).
def test_kl_estimates_with_ties_and_no_spread() -> None:
    rng = np.random.default_rng(7)
    expected = np.round(rng.normal(60.0, 5.0, 1000), 1)
    actual = np.round(rng.normal(60.0, 5.0, 15), 1)
    assert kl_knn(actual, expected) is None
    assert kl_knn(actual, actual) is None
    for seed in range(20):  # one normal on both sides, continuous: noise around 0, never < 0
        r = np.random.default_rng(seed)
        assert kl_knn(r.normal(0.0, 1.0, 15), r.normal(0.0, 1.0, 1000)) >= 0.0  # type: ignore[operator]
    assert kl_gaussian([5.0, 5.0], [4.0, 6.0]) == math.inf
    assert kl_gaussian([5.0, 5.0], [5.0, 5.0]) == 0.0
    runs = [RunRecord("t", True, 5.0, "success", "success")] * 4
    result = compare_runs(runs, [RunRecord("t", True, d, "success", "success")
                                 for d in (4.0, 6.0, 5.0, 5.5)])
    text = json_text(result)
    assert '"value": null' in text and '"knn": null' in text
    assert "Duration D_KL(P_actual ‖ Q_expected): ∞ (normal fits); not defined" in \
        comparison_text(result, "t")


# --- 7. Corrupt rows ------------------------------------------------------------------------

CORRUPT = {
    "duration": ("'abc'", "field 'duration' is not a number of seconds ('abc')"),
    "before": ("'not json'", "field 'before' is not JSON ('not json')"),
    "args": ("'5'", "field 'args' is not a JSON list of strings ('5')"),
    "after": ("'[\"at(robot\"]'", "field 'after': cannot read atom 'at(robot'"),
}


# Pins: a row no selfassess wrote is refused naming its id, uid and field (main: ValueError,
# JSONDecodeError, TypeError tracebacks from every reading command).
@pytest.mark.parametrize("column", list(CORRUPT))
def test_a_corrupt_row_is_named_and_refused(tmp_path: Path, column: str) -> None:
    db = tmp_path / "experience.db"
    with ExperienceStore(str(db)) as store:
        store.add_many(embedded("standin").observations[:3])
    value, message = CORRUPT[column]
    with sqlite3.connect(db) as raw:
        raw.execute(f"UPDATE observations SET {column} = {value} WHERE id = 2")
        uid = raw.execute("SELECT uid FROM observations WHERE id = 2").fetchone()[0]
    line = refused("experience", "export", "--db", str(db))
    assert line.startswith(f"selfassess: {db}:1:1: row 2 of the observations table "
                           f"(uid '{uid}') is corrupt: ")
    assert message in line
    assert line.endswith("; repair or delete that row (docs/guides/experience.md)")


# --- 13, 14. Read-only storage, devices ------------------------------------------------------

def v1_database(tmp_path: Path) -> Path:
    where = tmp_path / "store"
    where.mkdir()
    shutil.copy(Path(SHUTTLE).parent.parent / "data" / "experience-v1.db", where / "v1.db")
    return where / "v1.db"


# Pins: a current database on read-only storage is read (main: "not a selfassess experience
# database (attempt to write a readonly database)"); writing to it is one line.
def test_a_read_only_database_can_be_read(tmp_path: Path) -> None:
    where = tmp_path / "store"
    where.mkdir()
    db = where / "e.db"
    with ExperienceStore(str(db)) as store:
        store.add_many(embedded("standin").observations[:5])
    with read_only(db, where):
        result = CliRunner().invoke(cli, ["experience", "summary", "--db", str(db)])
        assert result.exit_code == 0, result.output + result.stderr
        assert "5 observation" in result.stdout
        records = tmp_path / "more.jsonl"
        records.write_text(db_free_record())
        line = refused("experience", "import", str(records), "--db", str(db))
        assert line.startswith(f"selfassess: {db}:1:1: cannot write to the experience database")
        assert sorted(p.name for p in where.iterdir()) == ["e.db"]


def db_free_record() -> str:
    return ('{"action": "find", "args": ["robot", "largegear"], "before": [], '
            '"after": ["see(robot, largegear)"], "duration": 4.0}\n')


# Pins: a read-only version-1 database is refused before any backup is made, however often
# it is tried (main: a new full backup, .v1.bak, .v1.2.bak, ..., on every attempt while the
# message said "it is unchanged").
def test_a_read_only_old_database_gets_no_backups(tmp_path: Path) -> None:
    db = v1_database(tmp_path)
    with read_only(db):
        for _ in range(2):
            line = refused("experience", "summary", "--db", str(db))
            assert line == (f"selfassess: {db}:1:1: database schema version 1 needs migrating "
                            "to version 4, but the database cannot be written (attempt to "
                            "write a readonly database); it is unchanged")
    assert sorted(p.name for p in db.parent.iterdir()) == ["v1.db"]


# Pins: a device is not taken for an empty database (main, as root: /dev/null-journal made).
def test_a_device_is_not_a_database() -> None:
    assert refused("experience", "summary", "--db", "/dev/null") == \
        "selfassess: /dev/null:1:1: not an experience database: not a regular file"
    assert not os.path.exists("/dev/null-journal")


# --- 11. The stand-in backend on another domain ---------------------------------------------

# Pins: a task of a domain the stand-in model has no parameters for is refused before it
# runs, naming the actions (main: KeyError "the stand-in world has no parameters for action").
def test_the_standin_backend_refuses_another_domains_actions() -> None:
    line = refused("execute", "shuttle(bot, caddy, desk)", "--backend", "standin", "--domain",
                   SHUTTLE)
    assert line.startswith("selfassess: the stand-in model cannot execute move-to, pick-up, "
                           "put-down (in shuttle): it models the FetchIt! actions only (carry, ")


# --- 15. Two runs into one --out ------------------------------------------------------------

# Pins: the output directory of `selfassess run` is held by one process at a time: a second
# claim is refused naming the holder (main: both runs wrote into it, the last writer winning
# file by file); the claim ends with its block.
def test_a_claimed_output_directory_is_refused_to_a_second_claim(tmp_path: Path) -> None:
    out = tmp_path / "run"
    busy = (rf"another selfassess \(pid {os.getpid()}\) is writing the run's files here; wait "
            r"for it to finish, or give another directory")
    with claim_dir(str(out), "the run's files"), pytest.raises(OutputError, match=busy), \
            claim_dir(str(out), "the run's files"):
        pass
    with claim_dir(str(out), "the run's files"):
        assert (out / ".selfassess.lock").exists()


# --- Strategies that reach these regions (hypothesis, derandomized as the CI profile is) ---

HOSTILE = settings(derandomize=True, database=None, deadline=None, max_examples=60,
                   suppress_health_check=[HealthCheck.too_slow])

DURATIONS = st.one_of(
    st.integers(min_value=-(10**30), max_value=10**400),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, 5e-324, 1e9, 1e9 + 1, -0.0, 10**9, 10**9 + 1]))
TEXT = st.one_of(st.text(max_size=3), st.text(min_size=2000, max_size=3000),
                 st.text(alphabet=st.characters(min_codepoint=0xD800, max_codepoint=0xDFFF),
                         min_size=1, max_size=3))


# Pins: whatever the duration (huge, tiny, negative, infinite, NaN) and whatever the text
# (long, lone surrogates), a record is an observation the store can hold, or our error.
@HOSTILE
@given(duration=DURATIONS, source=TEXT, tag=TEXT, uid=TEXT)
def test_hostile_records_are_observations_or_our_errors(duration: float, source: str,
                                                        tag: str, uid: str) -> None:
    record = {"action": "find", "args": ["robot", "largegear"], "before": [],
              "after": ["see(robot, largegear)"], "duration": duration, "source": source,
              "tag": tag, "uid": uid}
    try:
        line = json.dumps(record)
    except ValueError:  # a number of more than 4,300 digits has no JSON text in Python
        return
    try:
        [(pos, parsed)] = list(parse_json_lines(line, "records.jsonl"))
        obs = observation_from_json(parsed, None, pos)
    except ExperienceError:
        return
    assert math.isfinite(obs.duration) and 0 <= obs.duration <= 1e9
    for text in (obs.source, obs.tag, obs.uid):
        text.encode("utf-8")


# Pins: JSON nested to any depth is a record or our error, never a RecursionError.
@HOSTILE
@given(depth=st.integers(min_value=1, max_value=200_000), kind=st.sampled_from("[{"))
def test_deeply_nested_json_is_our_error(depth: int, kind: str) -> None:
    text = ("[" * depth + "]" * depth) if kind == "[" else ('{"a":' * depth + "1" + "}" * depth)
    try:
        list(parse_json_lines(text, "records.jsonl"))
    except ExperienceError as exc:
        assert "nested too deep" in exc.message


# Pins: any nesting of lists is read or refused at the limit, never a RecursionError.
@HOSTILE
@given(depth=st.integers(min_value=1, max_value=5000))
def test_any_nesting_of_lists_is_read_or_refused(depth: int) -> None:
    text = "(a " * depth + ")" * depth
    if depth <= 40:
        assert len(sexp_parse(text, "f.pddl")) == 1
    else:
        with pytest.raises(LimitError, match="lists nest more than 40 deep"):
            sexp_parse(text, "f.pddl")


def conjunctive_formulas() -> st.SearchStrategy[list[list[int]]]:
    """A conjunction of disjunctions of atoms p0..p39: 2 to 4 atoms each, up to 40 of them
    (up to 4^40 disjuncts in DNF)."""
    return st.lists(st.lists(st.integers(0, 39), min_size=1, max_size=4), min_size=1,
                    max_size=40)


# Pins: dnf_size bounds the disjuncts of every such formula, and dnf_of refuses exactly the
# formulas beyond the limit (here lowered to 64, so that the expansions stay cheap).
@settings(parent=HOSTILE, max_examples=30)
@given(formula=conjunctive_formulas(), negated=st.booleans())
def test_the_disjunct_bound_bounds_and_refuses(formula: list[list[int]],
                                               negated: bool) -> None:
    env = up_environment()
    em = env.expression_manager
    atoms = [em.FluentExp(Fluent(f"hostile-p{i}", environment=env)) for i in range(40)]
    exp = em.And([em.Or([atoms[i] for i in ors]) for ors in formula])
    if negated:
        exp = em.Not(exp)
    simple = Simplifier(env).simplify(exp)
    bound = dnf_size(simple)
    os.environ["SELFASSESS_MAX_DISJUNCTS"] = "64"
    try:
        if bound > 64:
            with pytest.raises(LimitError, match=r"disjuncts, beyond the limit of 64"):
                dnf_of(exp, env)
        else:
            assert 1 <= len(dnf_of(exp, env)) <= bound
    finally:
        del os.environ["SELFASSESS_MAX_DISJUNCTS"]
