"""``experience diagnose``: atoms, contexts and drift that split outcomes beyond chance.

Observations are generated in the shuttle and stations test domains with a known truth: a
hidden atom, a context or a change over time decides the outcome, or nothing does. The
p-values are checked against the hypergeometric sums of Fisher's test written out here, the
q-values against Benjamini–Hochberg worked by hand.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.stats import binom

from selfassess.assess.experience.loading import Experience
from selfassess.assess.experience.observation import Observation
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.assess.model.diagnose import Diagnosis, SplitTest, bh, diagnose, fisher
from selfassess.cli.main import cli
from selfassess.domains import load_domain, load_problem
from selfassess.domains.identity import domain_tag
from selfassess.domains.model import Atom, Domain, Problem

from conftest import HERE, SHUTTLE, document, observe

LOOKED = Atom("looked", ("bot",))
PICK = ("bot", "caddy")


def fisher_by_hand(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher p of [[a, b], [c, d]]: the hypergeometric probability of every table
    with the same margins that is no more likely than the one observed."""
    row, col, n = a + b, a + c, a + b + c + d

    def prob(x: int) -> float:
        return math.comb(col, x) * math.comb(n - col, row - x) / math.comb(n, row)

    seen = prob(a)
    return min(1.0, sum(prob(x) for x in range(max(0, row + col - n), min(row, col) + 1)
                        if prob(x) <= seen * (1 + 1e-7)))


def pick(shuttle: Domain, problem: Problem, ok: bool, looked: bool, i: int,
         path: str = "") -> Observation:
    """A pick-up of the caddy, the i-th in time; it fails by slipping."""
    before = problem.init | {LOOKED} if looked else problem.init
    obs = observe(shuttle, "pick-up", PICK, before, {"grip": ok, "arm": True},
                  {"grip": "slipped"})
    return replace(obs, time=f"2026-01-01T00:{i // 60:02d}:{i % 60:02d}.000Z", path=path)


def experience(observations: Sequence[Observation]) -> Experience:
    return Experience(tuple(o.with_uid() for o in observations), "generated")


def only(d: Diagnosis) -> SplitTest:
    assert len(d.findings) == 1, [(t.key, t.candidate, t.q) for t in d.findings]
    return d.findings[0]


@pytest.fixture(scope="module")
def hidden(shuttle: Domain, shuttle_problem: Problem) -> list[Observation]:
    """80 pick-ups, alternately with and without looked(bot): with it 36 of 40 succeed,
    without it 12 of 40; each half of the time has 24 successes, so nothing drifts."""
    out = []
    for i in range(80):
        looked, j = i % 2 == 0, i // 2
        ok = j % 10 != 0 if looked else j % 10 in (1, 4, 7)
        out.append(pick(shuttle, shuttle_problem, ok, looked, i))
    return out


def test_a_hidden_atom_that_decides_the_outcome_is_found(
        shuttle: Domain, shuttle_problem: Problem, hidden: list[Observation]) -> None:
    d = diagnose(shuttle, experience(hidden), shuttle_problem.objects)
    t = only(d)
    assert (t.kind, t.level, t.key, t.candidate) == ("atom", "ground", "pick-up(bot, caddy) [Π]",
                                                     "looked(?r)")
    assert [(s.label, s.n, s.successes) for s in t.sides] == [
        ("with looked(?r)", 40, 36), ("without looked(?r)", 40, 12)]
    assert t.sides[0].rate == 0.9 and t.sides[1].rate == 0.3
    assert t.p == pytest.approx(fisher_by_hand(36, 4, 12, 28), rel=1e-9)
    # The family: this test and the key's drift test (24 of 40 in each half: p = 1).
    drift = next(x for x in d.tests if x.kind == "drift")
    assert [(s.n, s.successes) for s in drift.sides] == [(40, 24), (40, 24)]
    assert (d.keys, d.varying, len(d.tests)) == (1, 1, 2)
    assert t.q == pytest.approx(min(2 * t.p, drift.p)) and drift.q == pytest.approx(1.0)
    assert t.suggestion == (
        "split Π of pick-up on looked(?r): add (and (hand-empty ?r) (reachable ?r ?x) "
        "(looked ?r)) / (and (hand-empty ?r) (reachable ?r ?x) (not (looked ?r))) as two "
        "disjuncts in its place")


def test_too_few_observations_are_not_tested(
        shuttle: Domain, shuttle_problem: Problem, hidden: list[Observation]) -> None:
    d = diagnose(shuttle, experience(hidden), shuttle_problem.objects, min_count=81)
    assert (d.keys, d.tests) == (0, ())


def test_an_atom_that_does_not_decide_is_found_at_most_at_the_rate_alpha_allows(
        shuttle: Domain, shuttle_problem: Problem) -> None:
    """Under the null (the atom independent of the outcome, no drift) Benjamini–Hochberg
    rejects anything in a replication with probability at most α; over R seeded
    replications the count of those is Binomial(R, ≤ α), bounded at its 99.9% quantile."""
    rng = np.random.default_rng(15)
    reps, n, alpha = 200, 60, 0.05
    alarms = 0
    for _ in range(reps):
        obs = [pick(shuttle, shuttle_problem, bool(rng.random() < 0.6), bool(rng.random() < 0.5),
                    i) for i in range(n)]
        d = diagnose(shuttle, experience(obs), shuttle_problem.objects, alpha=alpha)
        alarms += bool(d.findings)
    assert alarms <= binom.ppf(0.999, reps, alpha)


def test_a_rate_that_changes_between_halves_is_drift(
        shuttle: Domain, shuttle_problem: Problem) -> None:
    # Recorded newest first: the times, not the order of recording, say which half is older.
    obs = [pick(shuttle, shuttle_problem, i % 10 != 0 if i < 30 else i % 10 < 3, False, i)
           for i in range(60)][::-1]
    t = only(diagnose(shuttle, experience(obs), shuttle_problem.objects))
    assert (t.kind, t.candidate) == ("drift", "older against newer")
    assert [(s.label, s.n, s.successes) for s in t.sides] == [
        ("newer half (by time)", 30, 9), ("older half (by time)", 30, 27)]
    assert t.p == pytest.approx(fisher_by_hand(9, 21, 27, 3), rel=1e-9)
    untimed = [replace(o, time=None) for o in obs]  # now the recording order decides
    t = only(diagnose(shuttle, experience(untimed), shuttle_problem.objects))
    assert [(s.label, s.successes) for s in t.sides] == [
        ("newer half (in recorded order)", 27), ("older half (in recorded order)", 9)]


def test_a_context_is_one_test_with_the_candidates_that_split_alike(
        shuttle: Domain, shuttle_problem: Problem) -> None:
    paths = ("shuttle(bot, caddy, assembly) / 1:pick-up(bot, caddy)",
             "shuttle-retry(bot, caddy, assembly) / 1:pick-up(bot, caddy)")
    obs = [pick(shuttle, shuttle_problem, i // 2 % 10 != 0 if i % 2 else i // 2 % 10 < 4,
                False, i, paths[i % 2]) for i in range(60)]
    t = only(diagnose(shuttle, experience(obs), shuttle_problem.objects))
    assert (t.kind, t.candidate) == ("context", "shuttle(bot, caddy, assembly)")
    assert set(t.equivalent) == {paths[0], paths[1], "shuttle-retry(bot, caddy, assembly)"}
    assert [(s.label, s.n, s.successes) for s in t.sides] == [
        ("within shuttle(bot, caddy, assembly)", 30, 12), ("elsewhere", 30, 27)]
    assert "record an atom that holds within shuttle(bot, caddy, assembly)" in t.suggestion


def test_benjamini_hochberg_against_a_worked_example() -> None:
    p = [0.041, 0.001, 0.074, 0.008, 0.205, 0.039, 0.06, 0.042]
    # Sorted 0.001 .008 .039 .041 .042 .06 .074 .205; p·8/rank 0.008 .032 .104 .082 .0672
    # .08 .0846 .205; the running minimum from the largest down gives each q.
    by_hand = [0.0672, 0.008, 0.074 * 8 / 7, 0.032, 0.205, 0.0672, 0.08, 0.0672]
    assert bh(p) == pytest.approx(by_hand)
    assert bh([]) == []
    assert fisher(((3, 1), (1, 3))) == pytest.approx(fisher_by_hand(3, 1, 1, 3))


STATIONS = os.path.join(HERE, "domains", "stations")


def test_a_typed_key_finds_what_its_ground_keys_are_too_small_for() -> None:
    """Eight stations with 10 drives each (below --min-count at the ground level): docked
    decides the outcome, found on the typed key, written with the problem's object; a
    context that only tells the stations apart is no finding (the ground keys have it)."""
    domain = load_domain(STATIONS)
    problem = load_problem(domain, os.path.join(STATIONS, "problem.pddl"))
    dock = Atom("docked", ("bot", "d1"))
    obs = []
    seen = {True: 0, False: 0}
    for k in range(80):
        s, docked = f"s{k % 8 + 1}", k // 8 % 2 == 0
        before = problem.init | {dock} if docked else problem.init
        ok = seen[docked] % 10 != 0 if docked else seen[docked] % 10 in (1, 4, 7)
        seen[docked] += 1
        o = observe(domain, "drive", ("bot", s), before, {"success": ok},
                    {"success": "stalled"})
        obs.append(replace(o, path=f"tour-{s}" if s in ("s1", "s2") else "tour"))
    d = diagnose(domain, experience(obs), problem.objects)
    t = only(d)
    assert (t.level, t.key, t.candidate) == ("typed", "drive(robot, station) [Π]",
                                             "docked(?r, d1)")
    assert [(s.n, s.successes) for s in t.sides] == [(40, 36), (40, 12)]
    assert "d1 is an object of the problem, not a constant of the domain" in t.suggestion
    assert not [x for x in d.tests if x.kind == "context"]  # tour-s1, tour-s2: the args
    assert not [x for x in d.tests if x.kind == "drift"]  # typed keys have none


def _db(tmp_path: Path, domain: Domain, observations: Sequence[Observation]) -> str:
    path = str(tmp_path / "x.db")
    with ExperienceStore(path, domain=domain_tag(domain)) as store:
        store.add_many(observations)
    return path


def run(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, ["experience", "diagnose", "--domain", SHUTTLE, *args])
    return result.exit_code, result.stdout, result.stderr


def test_cli_text_and_json(tmp_path: Path, shuttle: Domain, hidden: list[Observation]) -> None:
    db = _db(tmp_path, shuttle, hidden)
    code, out, err = run("--db", db)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[1] == "Keys        1 with at least 20 observations, 1 of them with both outcomes"
    assert lines[2].startswith("Tests       2 (1 atom, 0 context, 1 drift; Fisher's exact test, "
                               "Benjamini–Hochberg at α = 0.05")
    assert lines[3] == "Findings    1 beyond chance, smallest q first"
    assert lines[5] == "1. pick-up(bot, caddy) [Π] (ground)  atom: looked(?r)"
    assert lines[6] == "     with looked(?r): 36 of 40 succeeded (0.900)"
    assert lines[7] == "     without looked(?r): 12 of 40 succeeded (0.300)"
    data = document(run("--db", db, "--json")[1])
    assert data["schema"] == "selfassess.diagnosis/1" and data["tests"] == 2
    assert data["domain"] == domain_tag(shuttle).to_json() and data["closest"] is None
    (f,) = data["findings"]
    assert [(s["n"], s["successes"]) for s in f["sides"]] == [(40, 36), (40, 12)]
    assert f["p"] == pytest.approx(fisher_by_hand(36, 4, 12, 28), rel=1e-9)


def test_cli_says_nothing_beyond_chance(tmp_path: Path, shuttle: Domain,
                                        hidden: list[Observation]) -> None:
    db = _db(tmp_path, shuttle, hidden)
    code, out, _ = run("--db", db, "--alpha", "1e-9")
    assert code == 0 and "Findings    nothing beyond chance" in out
    assert "closest: pick-up(bot, caddy) [Π], atom looked(?r)" in out
    data = document(run("--db", db, "--alpha", "1e-9", "--json")[1])
    assert data["findings"] == [] and data["closest"]["candidate"] == "looked(?r)"
    assert data["others"] == [] and data["tests_by_kind"] == {"atom": 1, "context": 0,
                                                              "drift": 1}
    code, out, _ = run("--db", db, "--alpha", "1e-9", "--top", "5")
    assert "Not beyond chance: the 2 of smallest q" in out and "closest:" not in out
    assert "- pick-up(bot, caddy) [Π] (ground)  atom: looked(?r)" in out
    assert "- pick-up(bot, caddy) [Π] (ground)  drift: older against newer" in out
    data = document(run("--db", db, "--alpha", "1e-9", "--top", "1", "--json")[1])
    assert [t["candidate"] for t in data["others"]] == ["looked(?r)"]


def test_cli_tags_and_bad_options(tmp_path: Path, shuttle: Domain,
                                  hidden: list[Observation]) -> None:
    db = _db(tmp_path, shuttle, [replace(o, tag="eval" if LOOKED in o.before else "train")
                                 for o in hidden])
    data = document(run("--db", db, "--tag", "eval", "--json")[1])
    assert (data["keys"], data["keys_varying"]) == (1, 1)  # 40 with looked, 36 succeeded
    data = document(run("--db", db, "--all-tags", "--json")[1])
    (f,) = data["findings"]
    assert f["candidate"] == "looked(?r)" and f["equivalent"] == ["tag 'eval'", "tag 'train'"]
    code, _, err = run("--db", db, "--alpha", "2")
    assert code == 2 and err.count("\n") == 1 and "'--alpha'" in err


def test_the_shipped_training_as_docs_experience_md_reports_it() -> None:
    result = CliRunner().invoke(cli, ["experience", "diagnose", "--db", "default", "--json"])
    data = document(result.stdout)
    assert (data["keys"], data["keys_varying"], data["tests"]) == (128, 80, 262)
    assert data["tests_by_kind"] == {"atom": 0, "context": 215, "drift": 47}
    # One finding: the gearbox parts' places after the long routes of fetch-long.
    (f,) = data["findings"]
    assert (f["key"], f["candidate"]) == ("place(agent, gearbox, container) [Π_1+Π_3]",
                                          "fetch-long(robot, gearboxtop, caddy)")
    assert [(s["n"], s["successes"]) for s in f["sides"]] == [(18, 13), (156, 154)]
    assert f["p"] < 0.001 and f["q"] <= 0.05
