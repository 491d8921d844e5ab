"""The guard against silent skips (tests/conftest.py): a test that needs pydrake, a planner,
a browser or a PostgreSQL server skips without it, except where SELFASSESS_REQUIRE names that
part, where the skip is a failure that prints its reason. Shown on generated test files run
by a real pytest."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from conftest import HERE, REQUIRE

BROKEN = 'raise ImportError("libdrake.so: cannot open shared object file")\n'
AT_MODULE = textwrap.dedent("""
    from conftest import need

    need("drake", "broken_drake")


    def test_arena():
        pass
""")
IN_TESTS = textwrap.dedent("""
    import pytest

    from conftest import need, tag


    def test_planner():
        need("planner", "no_such_planner_package")


    @pytest.mark.skipif(True, reason=tag("browser", "no chromium"))
    def test_browser():
        pass


    @pytest.mark.skipif(True, reason=tag("postgres", "no initdb"))
    def test_postgres():
        pass


    def test_unrelated_skip():
        pytest.skip("not a required part")


    @pytest.mark.xfail(reason="[drake] an expected failure stays one")
    def test_xfail():
        raise AssertionError


    def test_plain():
        pass
""")
# pytest-xdist runs the hooks in its workers: where it is installed, check that too.
XDIST = [[], ["-n", "2"]] if importlib.util.find_spec("xdist") else [[]]


def run_pytest(folder: Path, require: str | None, *extra: str) -> subprocess.CompletedProcess[str]:
    (folder / "broken_drake.py").write_text(BROKEN)
    (folder / "test_at_module.py").write_text(AT_MODULE)
    (folder / "test_in_tests.py").write_text(IN_TESTS)
    env = {k: v for k, v in os.environ.items() if k != REQUIRE}
    env["PYTHONPATH"] = os.pathsep.join([HERE, str(folder)])
    if require is not None:
        env[REQUIRE] = require
    # tests/conftest.py loaded as a plugin: its hooks, outside this repository's own run.
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "conftest", "-p", "no:cacheprovider", "-rA",
         "--rootdir", str(folder), *extra, str(folder)],
        cwd=folder, env=env, capture_output=True, text=True, timeout=300)


def test_without_the_guard_missing_parts_skip(tmp_path: Path) -> None:
    r = run_pytest(tmp_path, None)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "1 passed, 5 skipped, 1 xfailed" in r.stdout, r.stdout


@pytest.mark.parametrize("extra", XDIST)
def test_with_the_guard_a_skip_of_a_required_part_fails(tmp_path: Path,
                                                        extra: list[str]) -> None:
    # A file that cannot import a required part is a collection error, which stops a run
    # (exit status 2) except under xdist; here the run goes on to show every case.
    r = run_pytest(tmp_path, "drake,planner,browser,postgres",
                   "--continue-on-collection-errors",
                   *extra)
    assert r.returncode == 1, r.stdout + r.stderr
    out = r.stdout
    # Each skip of a required part fails with its reason; others are untouched.
    assert f"{REQUIRE} requires drake, but this was skipped: [drake] broken_drake does not " \
        "import: libdrake.so: cannot open shared object file" in out, out
    assert f"{REQUIRE} requires planner, but this was skipped: [planner] " \
        "no_such_planner_package does not import: No module named " \
        "'no_such_planner_package'" in out, out
    assert f"{REQUIRE} requires browser, but this was skipped: [browser] no chromium" in out
    assert f"{REQUIRE} requires postgres, but this was skipped: [postgres] no initdb" in out
    assert "not a required part" in out
    assert "1 failed, 1 passed, 1 skipped, 1 xfailed, 3 errors" in out, out


def test_the_guard_names_only_the_parts_it_is_given(tmp_path: Path) -> None:
    r = run_pytest(tmp_path, "browser")
    assert r.returncode == 1, r.stdout + r.stderr
    assert "1 passed, 4 skipped, 1 xfailed, 1 error" in r.stdout, r.stdout
    bad = run_pytest(tmp_path, "drake,pydrake")
    assert bad.returncode == 4, bad.stdout + bad.stderr
    assert f"{REQUIRE}: unknown part 'pydrake'; valid: drake, planner, browser, ray, " \
        "postgres" in bad.stderr
