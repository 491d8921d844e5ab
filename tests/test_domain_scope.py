"""Experience belongs to the domain it was recorded for: an assessment learns only from its
own domain's records, says what else the store holds, and a domain with no experience is
refused with every missing estimate named until ``selfassess init`` gives it priors."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from click.testing import CliRunner

from selfassess.assess.experience.loading import embedded, load_experience
from selfassess.assess.experience.observation import Observation, read_jsonl
from selfassess.assess.experience.sqlite import ExperienceStore
from selfassess.cli.main import cli
from selfassess.domains import load_domain, load_problem
from selfassess.domains.identity import DomainTag, domain_tag, fingerprint
from selfassess.domains.model import Atom, Domain

from conftest import document

GRIPPER = """(define (domain gripper1)
  (:requirements :strips :typing :negative-preconditions)
  (:types agent)
  (:predicates (open ?a - agent) (lifted ?a - agent))
  (:action opengripper
    :parameters (?a - agent)
    :precondition (not (open ?a))
    :effect (open ?a))
  (:action lift
    :parameters (?a - agent)
    :precondition (open ?a)
    :effect (lifted ?a)))
"""
PROBLEM = """(define (problem p1) (:domain gripper1)
  (:objects robot - agent)
  (:init)
  (:goal (lifted robot)))
"""


def write_gripper(folder: Path, domain: str = GRIPPER) -> tuple[Path, Path]:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "domain.pddl").write_text(domain)
    (folder / "p.pddl").write_text(PROBLEM)
    return folder / "domain.pddl", folder / "p.pddl"


def opened(n: int, ok: int) -> list[Observation]:
    """``n`` executions of opengripper(robot), the first ``ok`` of which opened it."""
    closed: frozenset[Atom] = frozenset()
    done = frozenset({Atom("open", ("robot",))})
    return [Observation("opengripper", ("robot",), closed, done if i < ok else closed,
                        2.0 + i, episode=f"e{i}") for i in range(n)]


def run(args: list[str], env: dict[str, str] | None = None) -> tuple[int, str, str]:
    result = CliRunner().invoke(cli, args, env=env)
    return result.exit_code, result.stdout, result.stderr


@pytest.fixture
def gripper(tmp_path: Path) -> tuple[Path, Path]:
    return write_gripper(tmp_path / "gripper")


def test_the_fingerprint_follows_what_the_learner_reads(tmp_path: Path) -> None:
    base = load_domain(str(write_gripper(tmp_path / "a")[0]))
    assert fingerprint(base) == fingerprint(load_domain(str(write_gripper(tmp_path / "b")[0])))
    # A pre-condition on a predicate the recorded before-states never looked at: another.
    more = GRIPPER.replace(":precondition (open ?a)", ":precondition (and (open ?a) "
                           "(not (lifted ?a)))")
    assert fingerprint(load_domain(str(write_gripper(tmp_path / "c", more)[0]))) \
        != fingerprint(base)
    # Another parameter type: another; a prior or a comment: the same.
    typed = GRIPPER.replace("(:types agent)", "(:types agent - object arm - agent)") \
        .replace("(:action lift\n    :parameters (?a - agent)", "(:action lift\n"
                 "    :parameters (?a - arm)")
    assert fingerprint(load_domain(str(write_gripper(tmp_path / "d", typed)[0]))) \
        != fingerprint(base)
    folder = tmp_path / "e"
    path, _ = write_gripper(folder)
    assert run(["init", str(path)])[0] == 0
    assert domain_tag(load_domain(str(path))) == domain_tag(base)


def test_the_embedded_training_is_the_fetchit_domains_only(fetchit: Domain,
                                                          gripper: tuple[Path, Path]) -> None:
    mine = embedded("default", fetchit)
    assert mine.domain == domain_tag(fetchit) and len(mine.observations) > 4000
    other = load_domain(str(gripper[0]))
    theirs = embedded("default", other)
    assert theirs.observations == ()
    assert f"nothing of domain {domain_tag(other)}" in theirs.description
    assert theirs.elsewhere == ((str(domain_tag(fetchit)), len(mine.observations)),)


def test_the_leak_is_closed_and_init_makes_it_assessable(gripper: tuple[Path, Path],
                                                         tmp_path: Path) -> None:
    domain, problem = gripper
    env = {"XDG_DATA_HOME": str(tmp_path / "xdg"), "SELFASSESS_DB": ""}
    args = ["assess", "opengripper(robot)", "--domain", str(domain), "--problem",
            str(problem), "--posterior", "0"]
    code, out, err = run(args, env)
    assert code == 2 and out == ""
    assert err.startswith("selfassess: cannot assess opengripper: no experience of 1 "
                          "action(s) it may run and no ':prior' declared for them: "
                          "opengripper (experience: embedded default: nothing of domain "
                          "gripper1")
    assert f"selfassess init {domain} writes one" in err and len(err.splitlines()) == 1
    code, out, err = run(["init", str(domain), "--json"])
    assert code == 0, err
    assert document(out)["placeholder_priors"] == ["lift", "opengripper"]
    assert (domain.parent / "domain.assess").read_text().count("PLACEHOLDER") == 3
    code, out, err = run([*args, "--json", "--runs", "4000"], env)
    assert code == 0, err
    report = document(out)
    # The placeholder prior is success 0.5: within 4.5 standard errors at 4,000 runs.
    assert abs(report["success_probability"] - 0.5) < 4.5 * math.sqrt(0.25 / 4000)
    assert report["backed_off"] == ["opengripper(robot) [Π] outcomes: backed off to the prior "
                                    "declared in the domain"]


def test_every_missing_estimate_is_named_at_once(gripper: tuple[Path, Path],
                                                 tmp_path: Path) -> None:
    domain, problem = gripper
    plan = tmp_path / "p.plan"
    plan.write_text("(opengripper robot)\n(lift robot)\n")
    code, _, err = run(["assess", "--plan", str(plan), "--domain", str(domain), "--problem",
                        str(problem), "--db", "default"])
    assert code == 2
    assert "no experience of 2 action(s) it may run and no ':prior' declared for them: " \
           "lift, opengripper (" in err


def test_a_store_serves_each_domain_its_own(gripper: tuple[Path, Path],
                                           tmp_path: Path) -> None:
    other = load_domain(str(gripper[0]))
    twin = load_domain(str(write_gripper(
        tmp_path / "twin", GRIPPER.replace("gripper1", "gripper2"))[0]))
    db = str(tmp_path / "x.db")
    with ExperienceStore(db, domain=domain_tag(other)) as store:
        store.add_many(opened(5, 4))
    with ExperienceStore(db, domain=domain_tag(twin)) as store:
        store.add_many(opened(3, 0))
    # Recorded before records kept their domain: they fit the gripper domains' actions.
    with ExperienceStore(db) as store:
        store.add_many(opened(2, 2)[:1])
        store.add(Observation("goto", ("robot", "caddy", "shelf"), frozenset(),
                              frozenset(), 1.0))
    exp = load_experience(db, other)
    assert len(exp.observations) == 6
    code, out, err = run(["experience", "summary", "--db", db, "--domain", str(gripper[0]),
                          "--problem", str(gripper[1]), "--json"])
    assert code == 0, err
    summary = document(out)
    assert summary["domain"] == domain_tag(other).to_json()
    assert summary["other_domains"] == [{"domain": str(domain_tag(twin)), "observations": 3},
                                        {"domain": "no domain recorded, not this domain's "
                                         "actions", "observations": 1}]
    assert {o.domain for o in exp.observations} == {domain_tag(other), None}
    assert exp.elsewhere == ((str(domain_tag(twin)), 3),
                             ("no domain recorded, not this domain's actions", 1))
    assert exp.description.endswith(
        "(6 observations of domain gripper1 "
        f"({domain_tag(other).fingerprint}), 1 of them recorded before records kept their "
        f"domain; not used: 3 observations of domain {domain_tag(twin)}, 1 with no domain "
        "recorded, not this domain's actions)")
    # The same execution recorded for two domains is two records.
    with ExperienceStore(db, domain=domain_tag(twin)) as store:
        assert store.add_many(opened(5, 4)) == (5, 0)
    with ExperienceStore(db, domain=domain_tag(other)) as store:
        assert store.add_many(opened(5, 4)) == (0, 5)
    with ExperienceStore(db, create=False) as store:
        assert store.domains() == {domain_tag(other): 5, domain_tag(twin): 8, None: 2}


def test_a_named_database_that_does_not_exist_is_an_error(tmp_path: Path) -> None:
    missing = tmp_path / "nope.db"
    code, out, err = run(["assess", "fetch(robot, largegear, caddy)"],
                         {"SELFASSESS_DB": str(missing)})
    assert (code, out) == (2, "")
    assert err == f"selfassess: {missing}:1:1: $SELFASSESS_DB names '{missing}', which " \
                  "does not exist\n"
    assert not missing.exists()
    code, _, err = run(["assess", "fetch(robot, largegear, caddy)", "--db", str(missing)])
    assert code == 2 and err == f"selfassess: {missing}:1:1: no experience database at " \
                                f"'{missing}'\n"


def test_only_commands_that_read_experience_open_the_database(tmp_path: Path) -> None:
    """Planning reads no experience unless its costs are the robot's (--optimize): a
    missing $SELFASSESS_DB does not stop it; ranking, and planning by reliability, do read
    it, and refuse before planning."""
    missing = tmp_path / "nope.db"
    env = {"SELFASSESS_DB": str(missing)}
    code, out, err = run(["plan", "-k", "1"], env)
    assert code == 0, err
    assert out.startswith("1 plan(s) for domains/fetchit/problems/assemble.pddl by pyperplan")
    for argv in (["plan", "-k", "1", "--optimize", "reliability"], ["rank", "-k", "1"]):
        code, out, err = run(argv, env)
        assert (code, out) == (2, ""), argv
        assert err == f"selfassess: {missing}:1:1: $SELFASSESS_DB names '{missing}', which " \
                      "does not exist\n"
    assert not missing.exists()


def test_recording_creates_the_database_and_says_so(gripper: tuple[Path, Path],
                                                    tmp_path: Path) -> None:
    log = tmp_path / "log.jsonl"
    log.write_text("".join(json.dumps(o.to_json()) + "\n" for o in opened(3, 3)))
    db = tmp_path / "new" / "x.db"
    code, _, err = run(["experience", "import", str(log), "--db", str(db), "--domain",
                          str(gripper[0])])
    assert code == 0, err
    assert err == f"selfassess: {db}: created a new experience database\n"
    mine = domain_tag(load_domain(str(gripper[0])))
    with ExperienceStore(str(db), create=False) as store:
        assert {o.domain for o in store.observations()} == {mine}
    # Exported records name their domain, and read back as that domain's.
    out_file = tmp_path / "out.jsonl"
    assert run(["experience", "export", "--db", str(db), "--out", str(out_file)])[0] == 0
    back = read_jsonl(str(out_file), None)
    assert [o.domain for o in back] == [mine] * 3
    assert json.loads(out_file.read_text().splitlines()[0])["domain"] == mine.to_json()


def test_a_record_of_another_domain_is_kept_not_learned_from(fetchit: Domain,
                                                            tmp_path: Path) -> None:
    foreign = DomainTag("warehouse", "0123456789abcdef")
    record = opened(1, 1)[0].to_json() | {"domain": foreign.to_json()}
    log = tmp_path / "log.jsonl"
    log.write_text(json.dumps(record) + "\n")
    db = tmp_path / "x.db"
    # Checked against its own domain, not the bundled one the import reads with.
    code, _, err = run(["experience", "import", str(log), "--db", str(db)])
    assert code == 0, err
    exp = load_experience(str(db), fetchit)
    assert exp.observations == () and exp.elsewhere == ((str(foreign), 1),)
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps(record | {"domain": {"name": "x"}}) + "\n")
    code, _, err = run(["experience", "import", str(bad), "--db", str(db)])
    assert code == 2 and err.startswith(f"selfassess: {bad}:1:1: field 'domain' must be null "
                                        "or an object with the strings 'name' and "
                                        "'fingerprint'")


def test_init_refuses_to_overwrite(gripper: tuple[Path, Path]) -> None:
    domain, problem = gripper
    companion = domain.parent / "domain.assess"
    companion.write_text("; mine\n")
    code, _, err = run(["init", str(domain)])
    assert code == 2 and companion.read_text() == "; mine\n"
    assert err == f"selfassess: {companion}:1:1: '{companion}' exists; it is kept (give " \
                  "--force to replace it, or --out FILE to write elsewhere)\n"
    code, _, err = run(["init", str(domain), "--force"])
    assert code == 0, err
    loaded = load_domain(str(domain))
    assert loaded.companion_path == str(companion)
    assert all(a.prior is not None for a in loaded.actions.values())
    load_problem(loaded, str(problem))
