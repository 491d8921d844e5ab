"""``selfassess explain``: an executed run's steps scored against the learned model
(assess/model/deviation.py), the first deviation, and whether the failure was foreseen.

The runs come from ``selfassess execute --backend standin --save-runs`` (fast); each step's
probability and duration percentile are checked against the statistics computed here, in
the test, straight from the observations."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.observation import Observation, observation_from_json
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains.errors import Position
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import (
    Action,
    Atom,
    Domain,
    Problem,
    binding_of,
    conj_holds,
    ground_conj,
)

from conftest import document, fetch_plan, need

FETCH = "fetch(robot, largegear, caddy)"


def _run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, list(args))
    return result.exit_code, result.stdout, result.stderr


def _execute(path: Path, *extra: str) -> list[dict[str, Any]]:
    code, _, err = _run("execute", *extra, "--backend", "standin", "--save-runs", str(path))
    assert (code, err) == (0, "")
    return [document(line) for line in path.read_text().splitlines()]


def _explain(path: Path, *extra: str) -> dict[str, Any]:
    code, out, err = _run("explain", str(path), "--db", "standin", "--runs", "500", "--json",
                          *extra)
    assert (code, err) == (0, "")
    data: dict[str, Any] = document(out)
    assert data["schema"] == "selfassess.explain/1"
    return data


@pytest.fixture(scope="module")
def runs_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Four episodes of the large-gear fetch: with seed 3, two succeed and two fail."""
    path = tmp_path_factory.mktemp("explain") / "runs.jsonl"
    _execute(path, FETCH, "--episodes", "4", "--seed", "3")
    return path


# --- the statistics, computed here from the observations ----------------------------------------

class ByHand:
    """P(outcome) and the duration percentile of one step, from the observations of the same
    action, arguments and set of holding pre-condition disjuncts (docs/reference/semantics.md)."""

    def __init__(self, action: Action, args: tuple[str, ...], before: frozenset[Atom],
                 experience: Sequence[Observation]) -> None:
        self.action, self.args = action, args
        self.key = self._piset(args, before)
        self.same = [o for o in experience if o.action == action.name and o.args == args
                     and self._piset(args, o.before) == self.key]
        prior = action.prior
        self.a0 = prior.success * prior.weight if prior else 1.0
        self.b0 = (1 - prior.success) * prior.weight if prior else 1.0

    def _holds(self, conj: tuple[Any, ...], args: tuple[str, ...],
               state: frozenset[Atom]) -> bool:
        return conj_holds(ground_conj(conj, binding_of(self.action.params, args)), state)

    def _piset(self, args: tuple[str, ...], state: frozenset[Atom]) -> frozenset[int]:
        return frozenset(i for i, c in enumerate(self.action.pre) if self._holds(c, args, state))

    def _ok(self, group: int, o: Observation) -> bool:
        return self._holds(self.action.groups[group].literals, o.args, o.after)

    def _mode(self, group: int, o: Observation) -> str | None:
        return next((f.name for f in self.action.failures_of(self.action.groups[group].name)
                     if self._holds(f.literals, o.args, o.after)), None)

    def label(self, o: Observation) -> str:
        for gi, g in enumerate(self.action.groups):
            if not self._ok(gi, o):
                return self._mode(gi, o) or ("failed" if g.name == "success"
                                             else f"{g.name}-failed")
        return "success"

    def probability(self, o: Observation) -> float:
        p = 1.0
        for gi, g in enumerate(self.action.groups):
            k = sum(self._ok(gi, e) for e in self.same)
            q = (k + self.a0) / (len(self.same) + self.a0 + self.b0)
            if self._ok(gi, o):
                p *= q
                continue
            failed = [self._mode(gi, e) for e in self.same if not self._ok(gi, e)]
            mode = self._mode(gi, o)
            declared = [f.name for f in self.action.failures_of(g.name)]
            if failed:  # the modes seen, by their frequencies
                p *= (1 - q) * failed.count(mode) / len(failed)
            else:  # none seen: uniform over the declared ones
                p *= (1 - q) * (declared.count(mode) / len(declared) if declared
                                else float(mode is None))
        return p

    def durations(self, o: Observation, experience: Sequence[Observation],
                  types: dict[str, str]) -> tuple[str, list[float]]:
        """Where the model takes the outcome's durations from: this key's, else those of
        arguments of the same types, else all of this key's (docs/reference/semantics.md)."""
        kinds = [types[a] for a in self.args]
        typed = [e for e in experience if e.action == self.action.name
                 and [types.get(a) for a in e.args] == kinds
                 and self._piset(e.args, e.before) == self.key]
        label = self.label(o)
        for basis, pool in (("observed", self.same), ("typed", typed)):
            found = [e.duration for e in pool if self.label(e) == label]
            if found:
                return basis, found
        return "the durations of all its outcomes", [e.duration for e in self.same]

    @staticmethod
    def percentile(pool: list[float], seconds: float) -> float:
        below = sum(d < seconds for d in pool) + 0.5 * sum(d == seconds for d in pool)
        return 100.0 * below / len(pool)


def test_each_step_against_the_statistics(runs_file: Path, fetchit: Domain,
                                          fetchit_problem: Problem) -> None:
    lines = [document(line) for line in runs_file.read_text().splitlines()]
    data = _explain(runs_file, "--pooling", "none")  # ByHand derives the paper's estimator
    experience = embedded("standin", fetchit).observations
    assert len(data["runs"]) == len(lines) == 4
    assert [r["success"] for r in data["runs"]] == [True, False, True, False]
    for line, run in zip(lines, data["runs"], strict=True):
        assert len(run["steps"]) == len(line["observations"]) > 0
        assert run["left_out"] == 0  # the run was recorded nowhere
        for obs, step in zip(line["observations"], run["steps"], strict=True):
            o = observation_from_json(obs, fetchit, Position("runs", 1, 1))
            hand = ByHand(fetchit.actions[o.action], o.args, o.before, experience)
            assert step["level"] == "ground" and step["observations"] == len(hand.same)
            assert step["outcome"] == hand.label(o)
            assert step["probability"] == pytest.approx(hand.probability(o), rel=1e-12)
            basis, pool = hand.durations(o, experience, dict(fetchit_problem.objects))
            assert step["durations_from"] == basis
            assert step["duration_percentile"] == hand.percentile(pool, obs["duration"])


def test_the_failure_foreseen_or_not(runs_file: Path) -> None:
    data = _explain(runs_file)
    code, out, _ = _run("assess", FETCH, "--db", "standin", "--runs", "500", "--json",
                        "--posterior", "0")
    assert code == 0
    simulated = [loc["path"] for loc in document(out)["failure_locations"]]
    for run in data["runs"]:
        e = run["expected"]
        assert (e["runs"], e["seed"]) == (500, 0)
        if run["success"]:
            assert (e["outcome"], e["foreseen"], e["rank"]) == ("success", False, None)
            continue
        where = run["failure_location"]
        assert e["foreseen"] == (where in simulated)
        assert e["rank"] == (simulated.index(where) + 1 if where in simulated else None)
        assert e["failure_locations"] == len(simulated)


def test_text(runs_file: Path) -> None:
    code, out, err = _run("explain", str(runs_file), "--db", "standin", "--runs", "500",
                          "--run", "2")
    assert (code, err) == (0, "")
    lines = out.splitlines()
    assert lines[0].startswith(f"Run 2: {FETCH} (strict), failure at ")
    assert lines[2].split() == ["step", "outcome", "P(outcome)", "duration", "percentile"]
    assert lines[-1].startswith("  the failure was foreseen: ranked ") or \
        lines[-1].startswith("  the failure was not foreseen")
    code, _, err = _run("explain", str(runs_file), "--db", "standin", "--run", "9")
    assert code == 2  # CliRunner calls the program 'cli' in the hint that follows
    assert err.startswith("selfassess explain: Invalid value for '--run': the file holds 4 "
                          "run(s), not 9 (see '")


# --- deviations ----------------------------------------------------------------------------------

def test_first_deviation_on_a_crafted_run(runs_file: Path, tmp_path: Path) -> None:
    line = document(runs_file.read_text().splitlines()[0])  # a success, seven steps
    steps = line["observations"]
    assert len(steps) == 7
    steps[3]["duration"] = 10_000.0  # step 4 took far longer than ever seen
    carry = steps[5]
    assert carry["action"] == "carry"
    carry["after"] = [a for a in carry["after"] if a != "at(robot, caddy)"]  # never arrived
    crafted = tmp_path / "crafted.jsonl"
    crafted.write_text(json.dumps(line) + "\n")
    run = _explain(crafted)["runs"][0]
    first = run["first_deviation"]
    assert first["step"] == 4 and [d["kind"] for d in first["deviations"]] == ["duration"]
    assert first["duration_percentile"] == 100.0
    assert "took 10000.0 s, beyond the 99th percentile of its 'success' durations" in \
        first["deviations"][0]["reason"]
    # Without duration alarms, the first is the carry whose outcome the model thought rare.
    run = _explain(crafted, "--duration-percentile", "100", "--surprise", "0.1")["runs"][0]
    first = run["first_deviation"]
    assert first["step"] == 6 and [d["kind"] for d in first["deviations"]] == ["outcome"]
    assert first["probability"] < 0.1
    assert all(not s["deviations"] for s in run["steps"][:5])
    # A bar nobody reaches: no deviation at all.
    quiet = _explain(crafted, "--duration-percentile", "100", "--surprise", "0")["runs"][0]
    assert quiet["first_deviation"] is None


# --- inputs -------------------------------------------------------------------------------------

def test_a_report_json(runs_file: Path, tmp_path: Path) -> None:
    """The report.json of 'selfassess run' holds the same run under other keys."""
    line = document(runs_file.read_text().splitlines()[1])
    report = {"schema": "selfassess.run-report/1", "problem": line["problem"],
              "episode": line["episode"], "chosen": 1,
              "execution": {"success": line["success"], "duration": line["duration"],
                            "failure_location": line["failure_location"],
                            "reason": line["reason"], "mode": line["mode"], "plan": None,
                            "initial_state": line["initial_state"],
                            "steps": line["observations"]},
              "comparison": {"actual": {k: line[k] for k in
                                        ("schema", "task", "success", "duration",
                                         "failure_location", "root_cause")}}}
    path = tmp_path / "report.json"
    path.write_text(json.dumps(report, indent=2))
    from_report = _explain(path)["runs"][0]
    from_line = _explain(runs_file, "--run", "2")["runs"][0]
    assert from_report == from_line
    del report["execution"]["steps"]  # type: ignore[attr-defined]
    path.write_text(json.dumps(report))
    code, _, err = _run("explain", str(path), "--db", "standin")
    assert (code, err) == (2, f"selfassess: {path}:1:1: this report has no step observations: "
                              "it was written by an older selfassess, or holds simulated runs "
                              "('assess --save-runs'); record runs with 'selfassess execute "
                              "--save-runs FILE' or 'selfassess run'\n")


def test_a_runs_file_without_steps(tmp_path: Path) -> None:
    path = tmp_path / "simulated.jsonl"
    code, _, _ = _run("assess", FETCH, "--db", "standin", "--runs", "5", "--posterior", "0",
                      "--save-runs", str(path))
    assert code == 0
    code, out, err = _run("explain", str(path), "--db", "standin")
    assert (code, out) == (2, "")
    assert err == (f"selfassess: {path}:1:1: this run has no step observations: it was "
                   "written by an older selfassess, or holds simulated runs ('assess "
                   "--save-runs'); record runs with 'selfassess execute --save-runs FILE' or "
                   "'selfassess run'\n")


BAD_LINES = [
    ({"success": True, "duration": "x", "observations": []},
     "field 'duration' is missing or not a number"),
    ({"success": True, "duration": 3, "observations": [], "plan": {"name": "plan:p"}},
     "field 'plan' must be null or {name, steps} with its steps as a list of calls"),
    ({"success": True, "duration": 3, "observations": [3]},
     "the run's step observations must be a list of objects"),
    ({"success": True, "duration": 3, "observations": [], "initial_state": "at(robot, caddy)"},
     "field 'initial_state' must be a list of atoms"),
]


@pytest.mark.parametrize("line,message", BAD_LINES, ids=[m for _, m in BAD_LINES])
def test_bad_runs_files_are_one_line(line: dict[str, Any], message: str, tmp_path: Path
                                     ) -> None:
    path = tmp_path / "bad.jsonl"
    path.write_text(json.dumps(line) + "\n")
    code, out, err = _run("explain", str(path), "--db", "standin")
    assert (code, out, err) == (2, "", f"selfassess: {path}:1:1: {message}\n")


def test_compare_still_reads_runs_files(runs_file: Path, tmp_path: Path) -> None:
    expected = tmp_path / "expected.jsonl"
    assert _run("assess", FETCH, "--db", "standin", "--runs", "50", "--posterior", "0",
                "--save-runs", str(expected))[0] == 0
    code, out, err = _run("compare", str(expected), str(runs_file), "--json")
    assert (code, err) == (0, "")
    assert document(out)["actual"]["runs"] == 4


def test_a_plan(fetchit: Domain, tmp_path: Path) -> None:
    plan, problem = fetch_plan(fetchit, tmp_path)
    path = tmp_path / "plan-runs.jsonl"
    lines = _execute(path, "--plan", str(plan), "--problem", problem, "--episodes", "6",
                     "--seed", "1")
    assert lines[0]["plan"]["name"] == "plan:fetch.plan"
    data = _explain(path)
    for line, run in zip(lines, data["runs"], strict=True):
        assert run["task"] == f"plan {plan}"
        assert len(run["steps"]) == len(line["observations"])
        if not run["success"]:
            # The simulated runs of the rebuilt plan name its locations as the run did.
            assert run["expected"]["foreseen"], run["failure_location"]
    assert not all(r["success"] for r in data["runs"])


def test_the_runs_own_observations_are_left_out(fetchit: Domain, runs_file: Path,
                                                tmp_path: Path) -> None:
    db = tmp_path / "robot.db"
    with ExperienceStore(str(db), domain=domain_tag(fetchit)) as store:
        store.add_many(embedded("standin", fetchit).observations)
    path = tmp_path / "recorded.jsonl"
    [line] = _execute(path, FETCH, "--seed", "3", "--db", str(db))
    code, out, err = _run("explain", str(path), "--db", str(db), "--runs", "500", "--json")
    assert (code, err) == (0, "")
    [run] = document(out)["runs"]
    alone = _explain(runs_file, "--run", "1")["runs"][0]  # the same episode, recorded nowhere
    assert run["left_out"] == len(line["observations"]) == 7
    assert run["steps"] == alone["steps"]


@pytest.mark.drake
def test_a_run_in_the_drake_arena(tmp_path: Path) -> None:
    """The arena records the state it observed at the start; explain simulates from it,
    with the arena's training (the default experience)."""
    need("drake", "pydrake")
    path = tmp_path / "arena.jsonl"
    code, _, err = _run("execute", FETCH, "--save-runs", str(path))
    assert (code, err) == (0, "")
    line = document(path.read_text())
    assert line["backend"] == "drake" and "at(robot, caddy)" in line["initial_state"]
    code, out, err = _run("explain", str(path), "--runs", "200", "--json")
    assert (code, err) == (0, "")
    [run] = document(out)["runs"]
    assert len(run["steps"]) == len(line["observations"])
    assert all(0 < s["probability"] <= 1 for s in run["steps"])
    assert run["success"] == line["success"]
