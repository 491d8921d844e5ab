"""Candidate plans through unified-planning engines, risk-aware costs, and the ranking."""

from __future__ import annotations

import importlib.util
import os
import re
import select
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import Experience
from selfassess.cli.main import cli
from selfassess.domains import load_domain, load_problem
from selfassess.domains.errors import PlanningError
from selfassess.domains.model import Atom, Domain, Problem
from selfassess.executive.rank import Options, difference, rank
from selfassess.planner.candidates import candidates, canonical, reduce
from selfassess.planner.engines import (
    ENGINES,
    EngineSpec,
    engine_spec,
    installed_engines,
    parse_options,
    prepare,
    solve,
    solve_here,
)
from selfassess.planner.isolate import WorkerTimeout, run_isolated

from conftest import HERE, document, need, observe

ROUTES = os.path.join(HERE, "domains", "routes")
TWICE = os.path.join(HERE, "domains", "twice")
TIDYBOT = os.path.join(HERE, "data", "ipc", "tidybot-opt11-strips")
FETCH_LARGEGEAR = "fetch-largegear.pddl"


@pytest.fixture(scope="module")
def routes() -> tuple[Domain, Problem]:
    d = load_domain(ROUTES)
    return d, load_problem(d, os.path.join(ROUTES, "problem.pddl"))


@pytest.fixture(scope="module")
def largegear(fetchit: Domain) -> Problem:
    return load_problem(fetchit, os.path.join(os.path.dirname(fetchit.domain_path),
                                              "problems", FETCH_LARGEGEAR))


def up_valid(problem: Problem, steps) -> bool:  # type: ignore[no-untyped-def]
    """unified-planning's own validator on the original problem."""
    from unified_planning.plans import ActionInstance, SequentialPlan
    from unified_planning.shortcuts import PlanValidator

    up = problem.up_problem
    acts = {a.name.lower(): a for a in up.actions}
    plan = SequentialPlan([ActionInstance(acts[n], [up.object(x) for x in args])
                           for n, args in steps])
    with PlanValidator(problem_kind=up.kind, plan_kind=plan.kind) as v:
        return bool(v.validate(up, plan))


ENGINE_PACKAGES = {"pyperplan": "up_pyperplan", "fast-downward": "up_fast_downward",
                   "fast-downward-opt": "up_fast_downward", "symk": "up_symk",
                   "symk-opt": "up_symk"}


@pytest.mark.parametrize("engine", sorted(ENGINE_PACKAGES))
def test_each_engine_plans_validly(engine: str, largegear: Problem) -> None:
    need("planner", ENGINE_PACKAGES[engine])
    spec = engine_spec(engine)
    found = candidates(largegear, spec, prepare(largegear, spec), k=2, timeout=60)
    assert found.plans and found.status in ("SOLVED_SATISFICING", "SOLVED_OPTIMALLY")
    for c in found.plans:
        assert up_valid(largegear, c.steps)
        # Compiled names never reach the user: every step is a domain action.
        assert all(n in largegear.domain.actions for n, _ in c.steps)


LOGISTICS = os.path.join(HERE, "data", "ipc", "logistics98")


@pytest.mark.parametrize("problem,grounder,k,steps", [
    ("fetchit", "auto", 4, "place"),
    # A lifted problem pyperplan grounds itself, its operators over sets of object names.
    (os.path.join(LOGISTICS, "prob01.pddl"), "engine", 3, "drive-truck")])
def test_candidates_are_the_same_in_every_process(problem: str, grounder: str, k: int,
                                                  steps: str) -> None:
    # pyperplan breaks ties between equally distant facts in the order its sets of strings
    # give them, which changes with the process's hash seed: under PYTHONHASHSEED=0 the
    # large gear's four candidates were another set than under 1 to 5, and a lifted
    # problem's operators came out in another order (logistics: other candidates).
    script = textwrap.dedent(f"""
        import os, sys
        from selfassess.domains import bundled_domain_dir, load_domain, load_problem
        from selfassess.planner.candidates import candidates
        from selfassess.planner.engines import engine_spec, prepare
        if {problem!r} == "fetchit":
            domain = load_domain(bundled_domain_dir())
            p = load_problem(domain, os.path.join(os.path.dirname(domain.domain_path),
                                                  "problems", "fetch-largegear.pddl"))
        else:
            domain = load_domain(os.path.join({LOGISTICS!r}, "domain.pddl"))
            p = load_problem(domain, {problem!r})
        spec = engine_spec("pyperplan")
        prepared = prepare(p, spec, grounder={grounder!r})
        print(repr([c.steps for c in candidates(p, spec, prepared, k={k}).plans]))
        """)
    out = {seed: subprocess.run([sys.executable, "-c", script], check=True, text=True,
                                capture_output=True,
                                env={**os.environ, "PYTHONHASHSEED": str(seed),
                                     "SELFASSESS_CACHE": "off"}).stdout
           for seed in (0, 1)}
    assert out[0].count("((") == k and steps in out[0]  # k plans, each a tuple of steps
    assert out[0] == out[1]


@pytest.mark.parametrize("engine,k", [("fast-downward", 1), ("symk", 4)])
def test_engines_work_in_a_directory_of_their_own(engine: str, k: int, largegear: Problem,
                                                   tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    # Fast Downward and SymK translate to output.sas in the working directory and search
    # what they read back: two searches in one directory read each other's task (a
    # solvable problem came back proven unsolvable). A directory named output.sas where
    # the command runs makes such a search fail every time, not by a race.
    need("planner", ENGINE_PACKAGES[engine])
    (tmp_path / "output.sas").mkdir()
    monkeypatch.chdir(tmp_path)
    spec = engine_spec(engine, topk=k > 1)
    found = solve(spec, prepare(largegear, spec), timeout=60, k=k)
    assert found.plans and all(up_valid(largegear, p) for p in found.plans)
    assert sorted(os.listdir(tmp_path)) == ["output.sas"]  # nothing left behind here


@pytest.mark.parametrize("method,engine", [("eliminate", "pyperplan"), ("topk", "symk"),
                                           ("diverse", "pyperplan")])
def test_k_candidates_are_distinct(method: str, engine: str, largegear: Problem) -> None:
    if method == "topk":
        need("planner", "up_symk")
    if method == "diverse":
        need("planner", "forbiditerative")
    spec = engine_spec(engine, topk=method == "topk")
    found = candidates(largegear, spec, prepare(largegear, spec), k=4, method=method,
                       timeout=60)
    assert len(found.plans) >= 2
    keys = {canonical(c.steps, largegear) for c in found.plans}
    assert len(keys) == len(found.plans)
    for c in found.plans:
        assert up_valid(largegear, c.steps)


def test_reorderings_are_one_plan(largegear: Problem) -> None:
    a = [("opengripper", ("robot",)), ("goto", ("robot", "largegear", "caddy")),
         ("find", ("robot", "largegear")), ("pickup", ("robot", "largegear")),
         ("carry", ("robot", "largegear", "caddy")), ("place", ("robot", "largegear", "caddy"))]
    b = [a[1], a[2], a[0], *a[3:]]  # opening the gripper is independent of driving and looking
    assert canonical(a, largegear) == canonical(b, largegear)
    c = [a[1], a[0], a[2], ("grasp", ("robot", "largegear")), *a[3:]]
    assert canonical(a, largegear) != canonical(c, largegear)


def test_reduce_drops_no_op_steps_but_keeps_a_grasp(largegear: Problem) -> None:
    base = [("opengripper", ("robot",)), ("goto", ("robot", "largegear", "caddy")),
            ("find", ("robot", "largegear")), ("grasp", ("robot", "largegear")),
            ("pickup", ("robot", "largegear")), ("pickup", ("robot", "largegear")),
            ("carry", ("robot", "largegear", "caddy")), ("place", ("robot", "largegear", "caddy")),
            ("closegripper", ("robot",))]
    reduced = reduce(base, largegear)
    assert [n for n, _ in reduced] == ["opengripper", "goto", "find", "grasp", "pickup",
                                       "carry", "place"]


def routes_experience(domain: Domain, safe: int = 90, risky: int = 50) -> Experience:
    """100 drives by each route, ``safe`` and ``risky`` of them successful."""
    at_a = frozenset({Atom("at", ("bot", "a"))})
    obs = []
    for i in range(100):
        obs.append(observe(domain, "go-safe", ("bot", "a", "b"), at_a, {"success": i < safe},
                           {"success": "stuck"}, duration=20.0))
        obs.append(observe(domain, "go-risky", ("bot", "a", "b"), at_a, {"success": i < risky},
                           {"success": "stuck"}, duration=10.0))
    return Experience(tuple(o.with_uid() for o in obs), "routes test experience")


@pytest.mark.parametrize("by,deadline,winner", [("success", None, "go-safe"),
                                                ("time", None, "go-risky"),
                                                ("deadline", 15.0, "go-risky"),
                                                ("reward", None, "go-safe")])
def test_ranking_winner_is_known_exactly(routes: tuple[Domain, Problem], by: str,
                                         deadline: float | None, winner: str) -> None:
    domain, problem = routes
    spec = engine_spec("pyperplan")
    found = candidates(problem, spec, prepare(problem, spec), k=3, timeout=30)
    assert sorted(c.steps[0][0] for c in found.plans) == ["go-risky", "go-safe"]
    r = rank(problem, list(found.plans), routes_experience(domain),
             opts=Options(by, deadline), runs=2000, seed=1, mode="strict", task="a to b",
             planner={"engine": "pyperplan", "method": "eliminate"})
    assert r.entries[0].candidate.steps[0][0] == winner
    safe = next(e for e in r.entries if e.candidate.steps[0][0] == "go-safe")
    risky = next(e for e in r.entries if e.candidate.steps[0][0] == "go-risky")
    # Beta(1, 1) posteriors 91/102 and 51/102; 2000 runs give a standard error near 0.011.
    assert abs(safe.scored.assessment.success_probability - 91 / 102) < 0.05
    assert abs(risky.scored.assessment.success_probability - 51 / 102) < 0.05
    if by == "success":
        # 0.89 against 0.50 over 2000 paired runs: far beyond noise, the difference first.
        win, other = r.entries[0].number, r.entries[1].number
        assert re.fullmatch(rf"plan {win} succeeds 0\.8\d\d against 0\.[45]\d\d \(plan "
                            rf"{other}\), a paired difference of 0\.[34]\d? \(95% 0\.\d+ "
                            r"to 0\.\d+\), and is 10 s slower, because it avoids "
                            rf"go-risky\(bot, a, b\), plan {other}'s most likely failure "
                            r"\(p = 0\.[45]\d\)", r.reason)


def test_a_choice_within_noise_says_so_and_what_decided(
        routes: tuple[Domain, Problem]) -> None:
    """Both routes succeed 70 times in 100: their P(success) differ by noise alone, and the
    reason says so, names what decided (the point estimate), and what else differs."""
    domain, problem = routes
    spec = engine_spec("pyperplan")
    found = candidates(problem, spec, prepare(problem, spec), k=3, timeout=30)
    r = rank(problem, list(found.plans), routes_experience(domain, 70, 70),
             opts=Options("success"), runs=2000, seed=1, mode="strict", task="a to b",
             planner={"engine": "pyperplan", "method": "eliminate"})
    win, other = r.entries
    mean, lo, hi = difference(win, other, Options("success"))
    # Independent draws (the routes are different actions): the interval's half-width is
    # about 1.96 * sqrt(2 * 0.7 * 0.3 / 2000) = 0.028.
    assert lo < 0 < hi and 0.02 < (hi - lo) / 2 < 0.04
    assert mean == pytest.approx(win.score - other.score)
    assert r.reason.startswith(f"plans {win.number} and {other.number} are within noise of "
                               f"each other on P(success) ({win.score:.3f} against "
                               f"{other.score:.3f}; their paired difference ")
    assert f"plan {win.number} is first on the point estimate alone; it is 10 s " in r.reason
    loser = other.candidate.steps[0][0]
    assert r.reason.endswith(f"and avoids {loser}(bot, a, b), plan {other.number}'s most "
                             "likely failure (p = 0.30)")


def test_risk_aware_costs_prefer_the_reliable_route(routes: tuple[Domain, Problem]) -> None:
    need("planner", "up_symk")
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.executive.costs import action_costs

    domain, problem = routes
    model = LearnedModel(domain, routes_experience(domain).observations, problem.objects)
    for objective, first in (("reliability", "go-safe"), ("time", "go-risky")):
        spec = engine_spec("symk-opt", costs=True)
        prepared = prepare(problem, spec, split_disjuncts=True)
        costs = action_costs(prepared, model, objective)
        found = candidates(problem, spec, prepared, k=1, costs=costs.costs, timeout=30)
        assert found.plans[0].steps[0][0] == first


def test_engines_that_ignore_costs_are_refused() -> None:
    with pytest.raises(PlanningError, match="planner 'pyperplan' ignores action costs"):
        engine_spec("pyperplan", costs=True)
    with pytest.raises(PlanningError, match="cannot enumerate the k best plans"):
        engine_spec("pyperplan", topk=True)


def test_unknown_and_missing_engines(monkeypatch: pytest.MonkeyPatch) -> None:
    installed = installed_engines()
    assert "pyperplan" in installed and "up_grounder" not in installed  # planners only
    with pytest.raises(PlanningError, match=re.escape(
            f"unknown planner 'lama'; installed: {', '.join(installed)}")):
        engine_spec("lama")
    result = CliRunner().invoke(cli, ["plan", "--planner", "lama", "--db", "default"])
    assert result.exit_code == 2
    assert result.stderr.strip().splitlines() == [
        f"selfassess: unknown planner 'lama'; installed: {', '.join(installed)}"]
    monkeypatch.setitem(ENGINES, "ghost", EngineSpec("ghost", "no-such-engine", "up-ghost"))
    with pytest.raises(PlanningError, match=r"planner 'ghost' is not installed \(pip install "
                       r"up-ghost\); installed: "):
        engine_spec("ghost")


def test_unsolvable_goal_is_one_line_and_exit_status_3() -> None:
    result = CliRunner().invoke(cli, ["plan", "--domain", ROUTES, "--problem",
                                      os.path.join(ROUTES, "unsolvable.pddl"), "--db",
                                      "default"])
    assert result.exit_code == 3
    line = result.stderr.strip()
    assert "\n" not in line
    assert "found no plan" in line and "unified-planning status UNSOLVABLE" in line


def _ended(pid: int) -> bool:
    """Whether process ``pid`` has ended: gone, or a zombie not yet reaped."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] == "Z"


def test_worker_timeout_kills_the_worker(tmp_path: Path) -> None:
    pid_file = tmp_path / "worker.pid"

    def stall() -> None:
        pid_file.write_text(str(os.getpid()))
        time.sleep(300)

    # Had the limit not fired, the call would have returned after 300 s, without an error.
    with pytest.raises(WorkerTimeout, match="no answer within 2 s"):
        run_isolated(stall, timeout=0.2, grace=2.0)
    assert _ended(int(pid_file.read_text()))


SPAWNER = textwrap.dedent("""
    import subprocess, sys, time
    from selfassess.planner.isolate import run_isolated

    def search():
        p = subprocess.Popen(["sleep", "300"])
        print(p.pid, flush=True)
        time.sleep(300)

    run_isolated(search, timeout=600)
""")


def test_searches_die_with_a_killed_parent() -> None:
    parent = subprocess.Popen([sys.executable, "-c", SPAWNER], stdout=subprocess.PIPE,
                              text=True)
    assert parent.stdout is not None
    search_pid = int(parent.stdout.readline())
    watch = os.pidfd_open(search_pid)  # readable once the search has ended
    os.kill(parent.pid, signal.SIGKILL)
    parent.wait()
    # Waits for the search to end; the limit only keeps a broken watcher from hanging the
    # suite (the search would otherwise sleep 300 s), it is no claim about speed.
    ended, _, _ = select.select([watch], [], [], 120)
    os.close(watch)
    assert ended and _ended(search_pid), "the search outlived the killed command"


@pytest.mark.parametrize("fmt,marker", [("text", "Choice: plan"), ("markdown", "| rank |"),
                                        ("html", "<svg"), ("json", "selfassess.ranking/1")])
def test_rank_formats(fmt: str, marker: str, tmp_path: Path) -> None:
    out = tmp_path / f"r.{fmt}"
    result = CliRunner().invoke(cli, ["rank", "--problem", _fetchit(FETCH_LARGEGEAR), "-k",
                                      "2", "--runs", "100", "--format", fmt, "--out", str(out),
                                      "--db", "default"])
    assert result.exit_code == 0, result.output + result.stderr
    assert marker in out.read_text()
    if fmt == "json":
        document(out.read_text())


def test_rank_json_and_plan_files(tmp_path: Path) -> None:
    result = CliRunner().invoke(cli, ["rank", "--problem", _fetchit(FETCH_LARGEGEAR), "-k",
                                      "3", "--runs", "100", "--json", "--by", "time",
                                      "--db", "default"])
    assert result.exit_code == 0, result.stderr
    data = document(result.stdout)
    assert data["criterion"] == "time" and data["schema"] == "selfassess.ranking/1"
    scores = [p["score"] for p in data["plans"]]
    assert scores == sorted(scores)  # expected time: lower first
    for p in data["plans"]:
        assert p["actions"] and "success_probability" in p["assessment"]
    plans_dir = tmp_path / "plans"
    res = CliRunner().invoke(cli, ["plan", "--problem", _fetchit(FETCH_LARGEGEAR), "-k", "2",
                                   "--out-dir", str(plans_dir), "--db", "default"])
    assert res.exit_code == 0, res.stderr
    files = sorted(plans_dir.glob("plan-*.plan"))
    assert len(files) == 2
    again = CliRunner().invoke(cli, ["assess", "--plan", str(files[0]), "--problem",
                                     _fetchit(FETCH_LARGEGEAR), "--runs", "50", "--db",
                                     "default"])
    assert again.exit_code == 0, again.stderr


def _fetchit(name: str) -> str:
    from selfassess.domains import bundled_domain_dir

    return os.path.join(bundled_domain_dir(), "problems", name)


def test_rank_race_cli() -> None:
    from click.testing import CliRunner

    from selfassess.cli.main import cli

    args = ["rank", "-k", "4", "--race", "--json", "--without", "load-caddy", "--without",
            "place-onboard", "--without", "deliver-onboard"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 0, result.output
    data = document(result.stdout)
    assert data["schema"] == "selfassess.race/1" and len(data["plans"]) == 4
    left = [p for p in data["plans"] if p["dropped_after"] is None]
    assert left and data["rollouts"] == sum(p["rollouts"] for p in data["plans"])
    for p in data["plans"]:
        if p["dropped_after"] is not None:
            mean, se = p["behind"]
            assert mean > data["z"] * se  # the stopping rule, as documented
    again = CliRunner().invoke(cli, args)
    assert document(again.stdout) == data  # seeded
    bad = CliRunner().invoke(cli, ["rank", "--race", "--mode", "monitor"])
    assert bad.exit_code == 2 and "strict" in bad.stderr


def test_a_time_limit_is_exit_status_4() -> None:
    """Fast Downward takes the timeout itself; its translator alone needs longer than 0.1 s
    on tidybot, so the search ends at the limit, not with a plan or a proof."""
    need("planner", "up_fast_downward")
    result = CliRunner().invoke(cli, [
        "plan", "--domain", os.path.join(TIDYBOT, "domain.pddl"), "--problem",
        os.path.join(TIDYBOT, "p01.pddl"), "--planner", "fast-downward", "--grounder",
        "engine", "--timeout", "0.1", "-k", "1", "--db", "default"])
    assert result.exit_code == 4, result.stderr
    assert "unified-planning status TIMEOUT" in result.stderr


def test_planner_options_reach_the_engine(routes: tuple[Domain, Problem]) -> None:
    assert parse_options(("search=astar", "weight=2", "x=0.5", "loud=true")) == \
        {"search": "astar", "weight": 2, "x": 0.5, "loud": True}
    spec = engine_spec("pyperplan", options={"heuristic": "hadd"})
    assert dict(spec.params) == {"search": "gbf", "heuristic": "hadd"}
    _, problem = routes
    assert solve_here(spec, prepare(problem, spec), 30, None, 1).plans
    bad = replace(spec, params=(("heuristic", "no-such-heuristic"),))
    with pytest.raises(Exception, match="no-such-heuristic"):
        solve_here(bad, prepare(problem, bad), 30, None, 1)
    args = ["plan", "--domain", ROUTES, "--problem", os.path.join(ROUTES, "problem.pddl"),
            "--db", "default", "-k", "1"]
    ok = CliRunner().invoke(cli, [*args, "--planner-option", "heuristic=hadd"])
    assert ok.exit_code == 0, ok.stderr
    for option, message in (("heuristic", "a planner option is KEY=VALUE, found 'heuristic'"),
                            ("heuristic=nonsense", "planner 'pyperplan' failed: ")):
        res = CliRunner().invoke(cli, [*args, "--planner-option", option])
        assert res.exit_code == 2
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and message in lines[0], res.stderr


def test_up_grounder_bug_falls_back_to_another_grounder(tmp_path: Path) -> None:
    """tests/domains/twice: a parameter in two static pre-conditions (docs/guides/planning.md)."""
    from unified_planning.engines import CompilationKind
    from unified_planning.shortcuts import Compiler

    d = load_domain(os.path.join(TWICE, "domain.pddl"))
    problem = load_problem(d, os.path.join(TWICE, "problem.pddl"))
    with Compiler(name="up_grounder") as c, pytest.raises(ValueError, match="x not in list"):
        c.compile(problem.up_problem, CompilationKind.GROUNDING)  # still broken upstream?
    spec = engine_spec("pyperplan")
    fallbacks = [("auto", "up_grounder failed (list.remove(x): x not in list): grounded "
                          "with fast-downward-grounder"),
                 ("engine", None)]
    if importlib.util.find_spec("up_fast_downward") is None:
        fallbacks = fallbacks[1:]
    for grounder, note in fallbacks:
        prepared = prepare(problem, spec, grounder=grounder)
        assert prepared.notes == ((note,) if note else ())
        assert (prepared.lifted is not None) == (grounder == "engine")
        found = candidates(problem, spec, prepared, k=1, timeout=30)
        assert [c.steps for c in found.plans] == [(("act", ("o1",)),)]
    result = CliRunner().invoke(cli, ["plan", "--domain", os.path.join(TWICE, "domain.pddl"),
                                      "--problem", os.path.join(TWICE, "problem.pddl"),
                                      "--db", "default", "--out-dir", str(tmp_path)])
    assert result.exit_code == 0, result.stderr
    if len(fallbacks) == 2:
        assert result.stderr.strip() == f"selfassess: {fallbacks[0][1]}"
    assert (tmp_path / "plan-1.plan").read_text() == "(act o1)\n; cost = 1 (unit cost)\n"


def test_searches_run_ahead_give_the_sequential_candidates(
        fetchit_problem: Problem, monkeypatch: pytest.MonkeyPatch) -> None:
    import multiprocessing

    from selfassess.planner import ahead
    from selfassess.planner.candidates import _eliminate

    spec = engine_spec("pyperplan")
    prepared = prepare(fetchit_problem, spec)  # not from the cache: every search is run
    # Processes this test's worker had already (an earlier test's may not be reaped yet).
    before = set(multiprocessing.active_children())
    started: list[int] = []
    start = ahead.Ahead._start

    def counted(self: ahead.Ahead) -> None:
        started.append(self.cores)
        start(self)

    monkeypatch.setattr(ahead.Ahead, "_start", counted)
    monkeypatch.setattr(ahead, "_cores", lambda: 2)
    runs = {}
    for threshold in (float("inf"), 0.0):  # never run ahead; from the first search on
        monkeypatch.setattr(ahead, "START", threshold)
        runs[threshold] = _eliminate(spec, prepared, fetchit_problem, 10, 60.0, 48, None)
    assert started == [2]  # the second run used two worker processes
    plans, status, searches, _ = runs[0.0]
    assert runs[0.0] == runs[float("inf")]  # the same plans, in order, and searches
    assert len(plans) == 10 and searches > 10 and status == "SOLVED_SATISFICING"
    assert not set(multiprocessing.active_children()) - before  # the workers were ended


class _DiesInAWorker:
    """A ground task whose search of ``{"die"}`` kills the worker process running it, as
    the kernel's out-of-memory killer would."""

    def __init__(self) -> None:
        self.parent = os.getpid()

    def solve(self, forbidden: frozenset[str], prior: object = None
              ) -> tuple[str, ...] | None:
        if "die" in forbidden and os.getpid() != self.parent:
            os.kill(os.getpid(), signal.SIGKILL)
        return None

    def recording(self) -> tuple[tuple[str, ...] | None, None]:
        return self.solve(frozenset()), None


def test_a_search_whose_worker_dies_is_run_again_here(monkeypatch: pytest.MonkeyPatch
                                                       ) -> None:
    import multiprocessing
    from types import SimpleNamespace

    from selfassess.planner import ahead

    monkeypatch.setattr(ahead, "START", 0.0)
    before = set(multiprocessing.active_children())
    prepared = SimpleNamespace(task=_DiesInAWorker(), lifted=None, original={})
    searches = ahead.Ahead(prepared, cores=2)  # type: ignore[arg-type]
    try:
        assert searches.solve(frozenset(), []).status == "UNSOLVABLE_PROVEN"
        assert searches.pool is not None  # the next searches go to the workers
        # It waited on the dead worker for ever before: now the search runs here.
        assert searches.solve(frozenset({"die"}), [frozenset({"x"})]).status == \
            "UNSOLVABLE_PROVEN"
        assert searches.broken and searches.pool is None
        assert searches.solve(frozenset({"y"}), []).status == "UNSOLVABLE_PROVEN"
    finally:
        searches.close()
    assert not set(multiprocessing.active_children()) - before


class _SlowInAWorker:
    """A ground task whose searches in a worker process take a minute, each writing its
    process id to ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.parent, self.folder = os.getpid(), folder

    def solve(self, forbidden: frozenset[str], prior: object = None
              ) -> tuple[str, ...] | None:
        if os.getpid() != self.parent:
            (self.folder / f"searching-{os.getpid()}").touch()
            time.sleep(60)
        return None

    def recording(self) -> tuple[tuple[str, ...] | None, None]:
        return self.solve(frozenset()), None


def _run_ahead(folder: Path) -> None:
    from types import SimpleNamespace

    from selfassess.planner import ahead

    ahead.START = 0.0
    (folder / f"planner-{os.getpid()}").touch()
    prepared = SimpleNamespace(task=_SlowInAWorker(folder), lifted=None, original={})
    searches = ahead.Ahead(prepared, cores=2)  # type: ignore[arg-type]
    searches.solve(frozenset(), [])
    searches.solve(frozenset({"a"}), [frozenset({"b"})])


def test_searches_run_ahead_end_with_the_planner_worker(tmp_path: Path) -> None:
    import threading

    outcome: list[BaseException] = []

    def call() -> None:
        try:
            run_isolated(_run_ahead, tmp_path, timeout=120)
        except BaseException as exc:
            outcome.append(exc)

    caller = threading.Thread(target=call)
    caller.start()
    deadline = time.monotonic() + 30
    while len(list(tmp_path.glob("searching-*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    workers = [int(p.name.split("-")[1]) for p in tmp_path.glob("searching-*")]
    planner = int(next(tmp_path.glob("planner-*")).name.split("-")[1])
    assert len(workers) == 2
    os.kill(planner, signal.SIGKILL)  # the planner worker alone, not its group
    t0 = time.monotonic()
    caller.join(30)
    # The searching workers held its answer pipe open: the call waited out its limit.
    assert not caller.is_alive() and time.monotonic() - t0 < 10
    assert isinstance(outcome[0], WorkerTimeout)
    def ended(pid: int) -> bool:  # gone, or a zombie nobody has reaped yet
        try:
            with open(f"/proc/{pid}/stat") as f:
                return f.read().split(")")[-1].split()[0] == "Z"
        except FileNotFoundError:
            return True

    # A killed process closes its files (the pipe) before it has quite ended: a moment.
    deadline = time.monotonic() + 5
    while not all(ended(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(ended(pid) for pid in workers)
