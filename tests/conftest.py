"""Shared fixtures: the bundled FetchIt! domain, the shuttle test domain, experiences."""

from __future__ import annotations

import importlib
import itertools
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

from selfassess import schemas
from selfassess.assess.experience.loading import Experience, embedded
from selfassess.assess.experience.observation import Observation
from selfassess.domains import bundled_domain_dir, load_domain, load_problem
from selfassess.domains.cache import ENV as CACHE_ENV
from selfassess.domains.model import Atom, Domain, Problem, apply, binding_of, ground_conj

HERE = os.path.dirname(__file__)
SHUTTLE = os.path.join(HERE, "domains", "shuttle")

# --- Optional parts that must not be skipped silently ------------------------------------
# A test that needs pydrake, a planner package, a browser or a PostgreSQL server skips
# without it, with a reason tagged "[drake]", "[planner]", "[browser]" or "[postgres]"
# (the server's commands, initdb and pg_ctl, and psycopg). SELFASSESS_REQUIRE names the parts a run
# requires (comma-separated; .ci/run requires all): there, such a skip is a failure that
# prints its reason, so a package that installs but does not import fails CI. The hooks
# below run wherever a test runs, pytest-xdist's workers included.
REQUIRE = "SELFASSESS_REQUIRE"
PARTS = ("drake", "planner", "browser", "ray", "postgres")


def required() -> frozenset[str]:
    """The parts SELFASSESS_REQUIRE names; a name that is not a part is a usage error."""
    names = frozenset(x.strip() for x in os.environ.get(REQUIRE, "").split(",") if x.strip())
    if bad := sorted(names - set(PARTS)):
        raise pytest.UsageError(f"{REQUIRE}: unknown part {', '.join(map(repr, bad))}; "
                                f"valid: {', '.join(PARTS)}")
    return names


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def chromium(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    """Run headless chromium (Debian's package) on ``args`` with a profile under ``tmp``, as
    the report tests read the pages a user opens."""
    assert CHROMIUM is not None
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
             "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp}",
             "--virtual-time-budget=5000"]
    return subprocess.run([CHROMIUM, *flags, *args], capture_output=True, text=True,
                          timeout=120, check=True)


def tag(part: str, reason: str) -> str:
    """A skip reason that says which optional part was missing."""
    return f"[{part}] {reason}"


def need(part: str, module: str) -> ModuleType:
    """``module`` imported, or the test (or, at module level, the file) skipped with a
    tagged reason: a failure where SELFASSESS_REQUIRE names ``part``."""
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}; valid: {', '.join(PARTS)}")
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        pytest.skip(tag(part, f"{module} does not import: {exc}"), allow_module_level=True)


def _skipped_part(report: pytest.CollectReport | pytest.TestReport) -> tuple[str, str] | None:
    """The required part and the reason of a skip that must fail, if ``report`` is one."""
    if not report.skipped or hasattr(report, "wasxfail"):
        return None
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    part = next((p for p in PARTS if reason.startswith(tag(p, ""))), None)
    return (part, reason) if part is not None and part in required() else None


def _fail_required_skip(report: pytest.CollectReport | pytest.TestReport) -> None:
    found = _skipped_part(report)
    if found is not None:
        report.outcome = "failed"
        report.longrepr = f"{REQUIRE} requires {found[0]}, but this was skipped: {found[1]}"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Any:
    outcome = yield
    _fail_required_skip(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector: pytest.Collector) -> Any:
    outcome = yield
    _fail_required_skip(outcome.get_result())


def pytest_configure(config: pytest.Config) -> None:
    required()  # a misspelt part fails at once, not as a skip that passes
    # The readings cache (selfassess/domains/cache.py) of this run, each process its own (a
    # pytest-xdist worker included): none in the user's cache directory, and the commands
    # the tests start inherit it. A run that names one keeps it.
    if not os.environ.get(CACHE_ENV):
        folder = tempfile.mkdtemp(prefix="selfassess-test-cache-")
        os.environ[CACHE_ENV] = folder
        config.add_cleanup(lambda: shutil.rmtree(folder, ignore_errors=True))


def fetch_plan(fetchit: Domain, folder: Path) -> tuple[Path, str]:
    """A plan file of fetch(robot, largegear, caddy)'s seven steps in ``folder``, and the
    bundled problem whose goal it reaches."""
    plan = folder / "fetch.plan"
    plan.write_text("(goto robot largegear caddy)\n(find robot largegear)\n"
                    "(opengripper robot)\n(grasp robot largegear)\n(pickup robot largegear)\n"
                    "(carry robot largegear caddy)\n(place robot largegear caddy)\n")
    return plan, os.path.join(os.path.dirname(fetchit.domain_path), "problems",
                              "fetch-largegear.pddl")


def document(text: str) -> Any:
    """A JSON output of selfassess, checked: JSON as JSON is written (no NaN, no Infinity)
    that fits the schema its ``"schema"`` key names."""
    data = schemas.loads(text)
    schemas.validate_document(data)
    return data


# --- PostgreSQL: a throwaway server for the session (tests/helpers/pgserver.py) -------------------

@pytest.fixture(scope="session")
def postgres() -> Iterator[Any]:
    """A PostgreSQL server on a temporary directory, for this session (each pytest-xdist
    worker starts its own); stopped and removed at the end."""
    import pgserver

    if pgserver.binaries() is None:
        pytest.skip(tag("postgres", "no PostgreSQL server commands (initdb, pg_ctl) on PATH "
                        "or in /usr/lib/postgresql/*/bin; apt-get install postgresql"))
    need("postgres", "psycopg")
    server = pgserver.Server()
    try:
        yield server
    finally:
        server.close()


_DATABASES = itertools.count()


@pytest.fixture
def postgres_url(postgres: Any) -> str:
    """The URL of a new, empty database on the session's server."""
    return str(postgres.database(f"test_{os.getpid()}_{next(_DATABASES)}"))


@pytest.fixture(params=["sqlite", "postgres"])
def store_db(request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """What ``--db`` names, once for each store: an SQLite file (not there yet), and a
    new database on the session's PostgreSQL server."""
    if request.param == "sqlite":
        return str(tmp_path / "experience.db")
    return str(request.getfixturevalue("postgres_url"))


@pytest.fixture(scope="session")
def fetchit() -> Domain:
    return load_domain(bundled_domain_dir())


@pytest.fixture(scope="session")
def fetchit_problem(fetchit: Domain) -> Problem:
    assert fetchit.default_problem is not None
    return load_problem(fetchit, fetchit.default_problem)


@pytest.fixture(scope="session")
def standin_experience() -> Experience:
    return embedded("standin")


@pytest.fixture(scope="session")
def shuttle() -> Domain:
    return load_domain(SHUTTLE)


@pytest.fixture(scope="session")
def shuttle_problem(shuttle: Domain) -> Problem:
    return load_problem(shuttle, os.path.join(SHUTTLE, "problem.pddl"))


def observe(domain: Domain, action: str, args: tuple[str, ...], before: frozenset[Atom],
            ok: Mapping[str, bool], modes: Mapping[str, str] | None = None,
            duration: float = 1.0) -> Observation:
    """An observation whose after-state is what the groups' results make of ``before``."""
    act = domain.actions[action]
    b = binding_of(act.params, args)
    state = before
    for g in act.groups:
        if ok[g.name]:
            state = apply(state, ground_conj(g.literals, b))
        elif modes and g.name in modes:
            fm = next(f for f in act.failures if f.name == modes[g.name])
            state = apply(state, ground_conj(fm.literals, b))
    return Observation(action, args, before, state, duration)


def shuttle_experience(domain: Domain, problem: Problem) -> Experience:
    """Known statistics for the shuttle domain.

    pick-up: 10 runs; grip fails 3 times (slipped), the arm fails twice (independently).
    move-to: 8 runs from away from the desk, 7 arrive. put-down: 6 runs, 5 succeed.
    """
    s0 = problem.init
    obs = []
    grip = [True] * 7 + [False] * 3
    arm = [True, False, True, True, True, True, False, True, True, True]
    for g, a in zip(grip, arm, strict=True):
        obs.append(observe(domain, "pick-up", ("bot", "caddy"), s0, {"grip": g, "arm": a},
                           {"grip": "slipped"}, duration=4.0 if g else 6.0))
    for i in range(8):
        obs.append(observe(domain, "move-to", ("bot", "assembly"), s0, {"success": i != 3},
                           duration=10.0 + i))
    held = frozenset({Atom("holding", ("bot", "caddy")), Atom("near-desk", ("bot",)),
                      Atom("at", ("bot", "assembly")), Atom("reachable", ("bot", "caddy"))})
    for i in range(6):
        obs.append(observe(domain, "put-down", ("bot", "caddy", "assembly"), held,
                           {"success": i != 0}, duration=3.0 + 0.5 * i))
    return Experience(tuple(o.with_uid() for o in obs), "shuttle test experience")


STOW = os.path.join(HERE, "domains", "stow")


@pytest.fixture(scope="session")
def stow() -> Domain:
    return load_domain(STOW)


@pytest.fixture(scope="session")
def stow_problem(stow: Domain) -> Problem:
    return load_problem(stow, os.path.join(STOW, "problem.pddl"))


def stow_experience(domain: Domain, problem: Problem) -> Experience:
    """Known statistics for the stow domain (tests/test_locations.py derives from them).

    grasp: 12 runs, 6 held (2 s each), 4 missed, 2 knocked the part off: P = 7/14 = 1/2 held,
    and of the failures 4/6 missed, 2/6 knocked off. open-box: 8 runs, 6 open (1 s): 7/10.
    stow: 8 runs, 7 stowed (4 s): 8/10. tidy: 3 runs, all tidied (5 s): 4/5.
    """
    s0 = problem.init
    bot, part, box = ("bot",), ("bot", "part"), ("bot", "part", "box")
    obs = [observe(domain, "grasp", part, s0, {"success": i < 6},
                   {"success": "missed" if i < 10 else "knocked-off"}, duration=2.0)
           for i in range(12)]
    obs += [observe(domain, "open-box", ("bot", "box"), s0, {"success": i < 6}, duration=1.0)
            for i in range(8)]
    held = frozenset({Atom("holding", part), Atom("open", ("box",)), Atom("reachable", ("part",))})
    obs += [observe(domain, "stow", box, held, {"success": i < 7}, duration=4.0)
            for i in range(8)]
    obs += [observe(domain, "tidy", bot, s0, {"success": True}, duration=5.0) for _ in range(3)]
    return Experience(tuple(o.with_uid() for o in obs), "stow test experience")
