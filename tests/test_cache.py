"""The readings cache (selfassess/domains/cache.py): a changed file is read anew, an entry
that does not read back is made again, two processes storing one entry leave one whole
file, and what comes from the cache (a domain, a problem, the shipped experience, a warm
learned model) answers exactly as a fresh reading does."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import embedded
from selfassess.cli.main import cli
from selfassess.domains import bundled_domain_dir, cache, load_domain, load_problem
from selfassess.domains.model import Atom, Deferred

from conftest import SHUTTLE


@pytest.fixture
def own_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "cache"
    monkeypatch.setenv(cache.ENV, str(folder))
    return folder


def _entries(folder: Path, kind: str) -> list[Path]:
    return sorted((folder / kind).glob("*")) if (folder / kind).is_dir() else []


def _shuttle(tmp_path: Path) -> Path:
    d = tmp_path / "shuttle"
    shutil.copytree(SHUTTLE, d)
    return d


def test_a_domain_read_again_comes_from_the_cache_and_equals_a_fresh_reading(
        own_cache: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    d = _shuttle(tmp_path)
    first = load_domain(str(d))
    (entry,) = _entries(own_cache, "domain")
    again = load_domain(str(d))
    assert isinstance(again.up_reading, Deferred) and not again.up_reading._made  # a hit
    monkeypatch.setenv(cache.ENV, "off")
    fresh = load_domain(str(d))
    assert again == first == fresh
    assert _entries(own_cache, "domain") == [entry]


def test_a_changed_file_is_read_anew(own_cache: Path, tmp_path: Path) -> None:
    d = _shuttle(tmp_path)
    before = load_domain(str(d))
    assert "checked" not in before.predicates
    pddl = d / "domain.pddl"
    text = pddl.read_text()
    at = text.index("(:predicates") + len("(:predicates")
    pddl.write_text(text[:at] + " (checked ?r - robot)" + text[at:])
    after = load_domain(str(d))
    assert "checked" in after.predicates
    assert len(_entries(own_cache, "domain")) == 2
    # The companion counts too, and so does the problem.
    comp = d / "domain.assess"
    comp.write_text(comp.read_text() + "\n; a comment changes no meaning, but the bytes\n")
    assert load_domain(str(d)) == after
    assert len(_entries(own_cache, "domain")) == 3
    problem_path = d / "problem.pddl"
    p1 = load_problem(after, str(problem_path))
    problem_path.write_text(problem_path.read_text().replace(
        "(:init", "(:init (checked bot)", 1))
    p2 = load_problem(after, str(problem_path))
    assert Atom("checked", ("bot",)) in p2.init and Atom("checked", ("bot",)) not in p1.init


def test_an_entry_that_does_not_read_back_is_made_again(own_cache: Path,
                                                         tmp_path: Path) -> None:
    d = _shuttle(tmp_path)
    first = load_domain(str(d))
    (entry,) = _entries(own_cache, "domain")
    for garbage in (b"", b"not a pickle", entry.read_bytes()[:100]):
        entry.write_bytes(garbage)
        assert load_domain(str(d)) == first
        assert entry.read_bytes() != garbage  # stored whole again
    # An entry under the wrong key (a renamed file) is not taken.
    other = entry.with_name("0" * 64 + ".pickle")
    entry.rename(other)
    assert cache.load("domain", "0" * 64) is None


def test_the_cached_problem_reads_unified_planning_on_first_use(own_cache: Path) -> None:
    domain = load_domain(bundled_domain_dir())
    assert domain.default_problem is not None
    load_problem(domain, domain.default_problem)  # stored
    cached = load_problem(load_domain(bundled_domain_dir()), domain.default_problem)
    assert isinstance(cached.up_reading, Deferred) and not cached.up_reading._made
    up = cached.up_problem
    assert cached.up_reading._made
    init = {str(f).replace(" ", "") for f, v in up.explicit_initial_values.items()
            if v.is_true()}
    assert init == {f"{a.pred}({','.join(a.args)})" for a in cached.init}
    assert {o.name for o in up.all_objects} >= set(cached.objects)


def test_two_processes_storing_one_entry_leave_one_whole_file(own_cache: Path,
                                                               tmp_path: Path) -> None:
    d = _shuttle(tmp_path)
    code = ("import sys; from selfassess.domains import load_domain; "
            "print(sorted(load_domain(sys.argv[1]).actions))")
    procs = [subprocess.Popen([sys.executable, "-c", code, str(d)], stdout=subprocess.PIPE,
                              text=True, env={**os.environ, cache.ENV: str(own_cache)})
             for _ in range(2)]
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs) and outs[0] == outs[1]
    assert [p.suffix for p in (own_cache / "domain").iterdir()] == [".pickle"]  # no temp
    assert load_domain(str(d)) == load_domain(str(d))


def test_off_stores_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(cache.ENV, "off")
    assert cache.directory() is None
    load_domain(str(_shuttle(tmp_path)))
    cache.store("domain", "k", 1)
    assert cache.load("domain", "k") is None


def test_the_user_cache_directory_by_default(monkeypatch: pytest.MonkeyPatch,
                                             tmp_path: Path) -> None:
    monkeypatch.delenv(cache.ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.directory() == str(tmp_path / "xdg" / "selfassess")


def test_an_unwritable_cache_fails_nothing(tmp_path: Path,
                                           monkeypatch: pytest.MonkeyPatch) -> None:
    blocked = tmp_path / "file"
    blocked.write_text("a file where the cache's directory would be")
    monkeypatch.setenv(cache.ENV, str(blocked))
    d = _shuttle(tmp_path)
    assert load_domain(str(d)) == load_domain(str(d))


def test_the_shipped_experience_from_the_cache_is_the_same(own_cache: Path,
                                                           monkeypatch: pytest.MonkeyPatch
                                                           ) -> None:
    first = embedded("standin")
    again = embedded("standin")
    assert len(_entries(own_cache, "experience")) == 1
    monkeypatch.setenv(cache.ENV, "off")
    fresh = embedded("standin")
    assert again.observations == first.observations == fresh.observations
    assert again.digest == first.digest == fresh.digest is not None


def test_an_assessment_from_a_warm_model_is_the_fresh_one(own_cache: Path,
                                                         monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    args = ["assess", "fetch(robot, largegear, caddy)", "--db", "standin", "--runs", "300",
            "--posterior", "20", "--mode", "monitor", "--json"]

    def run() -> dict[str, object]:
        result = CliRunner().invoke(cli, args)
        assert result.exit_code == 0, result.output
        return json.loads(result.stdout)  # type: ignore[no-any-return]

    cold = run()
    assert _entries(own_cache, "model")  # stored once it had learned something
    warm = run()
    monkeypatch.setenv(cache.ENV, "off")
    assert warm == cold == run()
