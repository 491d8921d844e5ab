"""The learned model: Beta counts per group, Π-set conditioning, durations per outcome, and
back-off that is always reported and never invents an estimate."""

from __future__ import annotations

import os
from collections.abc import Iterable, Mapping
from fractions import Fraction as F

import pytest

from selfassess.assess.experience.observation import Observation
from selfassess.assess.model.action import ActionModel
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.outcomes import classify, outcome_label
from selfassess.domains import load_domain, load_problem
from selfassess.domains.errors import ModelError
from selfassess.domains.model import Atom, Domain, Problem

from conftest import HERE, observe, shuttle_experience


def test_group_posterior_means(shuttle: Domain, shuttle_problem: Problem) -> None:
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    m = model.model(shuttle.actions["pick-up"], ("bot", "caddy"), shuttle_problem.init)
    assert m.level == "ground" and m.n == 10
    assert m.group_p == pytest.approx((8 / 12, 9 / 12))  # Beta(1, 1) + 7/10 and 8/10
    assert sum(b.prob for b in m.branches) == pytest.approx(1.0)
    labels = {b.label for b in m.branches}
    assert labels == {"success", "arm-failed", "slipped"}
    assert m.durations["success"].mean == 4.0 and m.durations["slipped"].mean == 6.0
    assert not m.backoffs


def test_no_silent_always_succeeds(shuttle: Domain, shuttle_problem: Problem) -> None:
    s0 = shuttle_problem.init
    obs = [observe(shuttle, "move-to", ("bot", "assembly"), s0, {"success": True})
           for _ in range(25)]
    model = LearnedModel(shuttle, obs, shuttle_problem.objects)
    m = model.model(shuttle.actions["move-to"], ("bot", "assembly"), s0)
    assert m.success_probability == pytest.approx(26 / 27)


def test_statistics_are_conditioned_on_the_disjuncts_that_held(
        fetchit: Domain, fetchit_problem: Problem) -> None:
    # pickup after a side grasp (Π_1) and pickup that grasps itself (Π_3) are learned apart.
    pickup = fetchit.actions["pickup"]
    grasped = frozenset({Atom("grasping", ("robot", "largegear"))})
    ready = frozenset({Atom("at", ("robot", "largegear")), Atom("see", ("robot", "largegear")),
                       Atom("hand-empty", ("robot",)), Atom("gripper-open", ("robot",))})
    obs = [observe(fetchit, "pickup", ("robot", "largegear"), grasped,
                   {"success": i < 9}, {"success": "slipped"}) for i in range(10)]
    obs += [observe(fetchit, "pickup", ("robot", "largegear"), ready,
                    {"success": i < 2}, {"success": "slipped"}) for i in range(10)]
    model = LearnedModel(fetchit, obs, fetchit_problem.objects)
    a = model.model(pickup, ("robot", "largegear"), grasped)
    b = model.model(pickup, ("robot", "largegear"), ready)
    assert (a.pre, b.pre) == ("Π_1", "Π_3")
    # Prior Beta(0.8 * 2, 0.2 * 2) from the companion plus the counts.
    assert a.success_probability == pytest.approx((9 + 1.6) / (10 + 2))
    assert b.success_probability == pytest.approx((2 + 1.6) / (10 + 2))


def test_backoff_ground_typed_prior(fetchit: Domain, fetchit_problem: Problem) -> None:
    # The paper's estimator (pooling "none"): ground, typed, then the declared prior.
    grasped1 = frozenset({Atom("grasping", ("robot", "screw1"))})
    obs = [observe(fetchit, "pickup", ("robot", "screw1"), grasped1, {"success": True})
           for _ in range(8)]
    model = LearnedModel(fetchit, obs, fetchit_problem.objects, pooling="none")
    pickup = fetchit.actions["pickup"]
    ground = model.model(pickup, ("robot", "screw1"), grasped1)
    typed = model.model(pickup, ("robot", "screw2"),
                        frozenset({Atom("grasping", ("robot", "screw2"))}))
    prior = model.model(pickup, ("robot", "largegear"),
                        frozenset({Atom("grasping", ("robot", "largegear"))}))
    assert (ground.level, typed.level, prior.level) == ("ground", "typed", "prior")
    assert typed.success_probability == ground.success_probability
    assert prior.success_probability == pytest.approx(0.8)
    assert any("typed (8 observations of pickup on agent, screw)" in str(b)
               for b in typed.backoffs)
    assert any("the prior declared in the domain" in str(b) for b in prior.backoffs)


def test_nothing_to_back_off_to_is_an_error(shuttle: Domain, shuttle_problem: Problem) -> None:
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(shuttle, exp.observations, shuttle_problem.objects)
    # At the assembly location but away from the desk: only Π_2 of move-to holds, never seen.
    state = frozenset({Atom("at", ("bot", "assembly"))})
    with pytest.raises(ModelError, match=r"no experience of move-to\(bot, assembly\) with "
                       r"pre-condition Π_2 .* and no ':prior' for 'move-to'"):
        model.model(shuttle.actions["move-to"], ("bot", "assembly"), state)


def test_observations_of_other_domains_are_ignored(shuttle: Domain, fetchit: Domain,
                                                   fetchit_problem: Problem,
                                                   shuttle_problem: Problem) -> None:
    exp = shuttle_experience(shuttle, shuttle_problem)
    model = LearnedModel(fetchit, exp.observations, fetchit_problem.objects)
    assert model.used == 0 and model.ignored == len(exp.observations)


@pytest.mark.parametrize("ns", [(80, 320), pytest.param((320, 1280), marks=pytest.mark.slow)])
def test_the_estimate_moves_toward_the_truth_as_experience_accumulates(
        fetchit, fetchit_problem, tmp_path, ns) -> None:  # type: ignore[no-untyped-def]
    """Online update: each executed episode lands in the store, the next assessment learns
    from it. On the stand-in world, whose success probability for fetch(large gear) is
    known exactly, the estimate's error shrinks like the sampling error of the episodes
    (the CI share trains 320 episodes; 1,280 under ``-m slow``)."""
    import math

    from selfassess.assess import assess
    from selfassess.assess.experience.loading import load_experience
    from selfassess.assess.experience.sqlite import ExperienceStore
    from selfassess.assess.training.protocol import paper_protocol, train
    from selfassess.assess.training.standin import PARTS, SHORT_ROUTE, StandinWorld
    from selfassess.domains.tasks import parse_task

    g = PARTS["largegear"]
    # goTo, find, openGripper, grasp (side), pickup after a side grasp, carry (arrive and
    # keep), place: every group must succeed.
    truth = (SHORT_ROUTE[0] * g.find * 0.995 * g.grasp_side * g.lift_side
             * SHORT_ROUTE[0] * g.keep * g.place)
    task = parse_task("fetch(robot, largegear, caddy)", fetchit_problem)
    db = str(tmp_path / "online.db")
    runs = 4000
    # Fewer episodes leave the bound below too wide to hold anything (0.99 at n = 20; 0.36
    # at n = 80).
    for n in ns:
        episodes = paper_protocol(fetches=n, assembles=0, parts=("largegear",), name="online")
        with ExperienceStore(db) as store:
            train(fetchit_problem, episodes, store,
                  lambda rng, _t: StandinWorld(fetchit, rng), seed=5, source="standin")
        est = assess(fetchit_problem, task.target, task.call.args, load_experience(db),
                     runs=runs, seed=1).assessment.success_probability
        # Three standard errors of the episodes' own sampling and of the Monte Carlo, plus
        # the pull of the declared priors (weight 2 per action, 7 actions) at n episodes.
        bound = 3 * math.sqrt(truth * (1 - truth)) * (1 / math.sqrt(n) + 1 / math.sqrt(runs)) \
            + 7 * 2 / (n + 2)
        assert abs(est - truth) <= bound, (n, est, truth, bound)


# --- The learned model derived by hand, on the courier test domain ------------------------
#
# haul(bot, x, dock, shelf) has two success groups: arrive (stuck, lost) and keep (dropped,
# taken), a pre-condition of two disjuncts, Π_1 = charged(bot) and Π_2 = mapped(shelf), that
# can both hold, and a prior of success 0.75 worth 4 observations: Beta(3, 1). scan has the
# one default group ("success", mode blurred) and no prior: Beta(1, 1). Every expected value
# below is worked out from the tables in the comments, not from the code.

COURIER = os.path.join(HERE, "domains", "courier")
DOCK_AT = Atom("at", ("bot", "dock"))
SHELF_AT = Atom("at", ("bot", "shelf"))
CHARGED = Atom("charged", ("bot",))
MAPPED = Atom("mapped", ("shelf",))
PI_ATOMS = {"Π_1": (CHARGED,), "Π_2": (MAPPED,), "Π_1+Π_2": (CHARGED, MAPPED)}

# The ten runs of haul(bot, p1, dock, shelf) with only Π_1 holding:
#   arrive: 6 ok, 1 stuck, 3 lost        keep: 7 ok, 2 taken, 1 matching no mode
# Outcome labels (the first failed group's mode) and durations:
#   success 20 22 24 26 | taken 30 | keep-failed 40 | stuck 50 | lost 60 70 64
P1_RUNS = (("ok", "ok", 20.0), ("ok", "ok", 22.0), ("ok", "ok", 24.0), ("ok", "ok", 26.0),
           ("ok", "taken", 30.0), ("ok", "none", 40.0), ("stuck", "ok", 50.0),
           ("lost", "ok", 60.0), ("lost", "taken", 70.0), ("lost", "ok", 64.0))


def todays_model(domain: Domain, observations: Iterable[Observation],
                 objects: Mapping[str, str]) -> LearnedModel:
    """The paper's estimator, every key learned from its own counts alone: ``pooling="none"``
    (partial pooling, the default, is held by tests/test_pooling.py)."""
    return LearnedModel(domain, observations, objects, pooling="none")


def haul(parcel: str, pre: str, arrive: str, keep: str, duration: float) -> Observation:
    """One observed haul(bot, parcel, dock, shelf), its after-state written out by hand."""
    held = Atom("holding", ("bot", parcel))
    before = frozenset({DOCK_AT, held, *PI_ATOMS[pre]})
    after = set(before)
    if arrive == "ok":
        after = (after - {DOCK_AT}) | {SHELF_AT}
    elif arrive == "lost":
        after -= {DOCK_AT}
    if keep != "ok":
        after -= {held}
    if keep in ("dropped", "taken"):
        after.add(Atom(keep, (parcel,)))
    return Observation("haul", ("bot", parcel, "dock", "shelf"), before, frozenset(after),
                       duration)


def haul_state(parcel: str, pre: str) -> frozenset[Atom]:
    return frozenset({DOCK_AT, Atom("holding", ("bot", parcel)), *PI_ATOMS[pre]})


def haul_args(parcel: str) -> tuple[str, ...]:
    return ("bot", parcel, "dock", "shelf")


@pytest.fixture(scope="module")
def courier() -> tuple[Domain, Problem]:
    domain = load_domain(COURIER)
    return domain, load_problem(domain, os.path.join(COURIER, "problem.pddl"))


@pytest.fixture(scope="module")
def p1_model(courier: tuple[Domain, Problem]) -> ActionModel:
    domain, problem = courier
    obs = [haul("p1", "Π_1", a, k, d) for a, k, d in P1_RUNS]
    model = todays_model(domain, obs, problem.objects)
    return model.model(domain.actions["haul"], haul_args("p1"), haul_state("p1", "Π_1"))


@pytest.mark.parametrize("arrive,keep,modes", [
    ("ok", "ok", (None, None)),
    ("stuck", "ok", ("stuck", None)),  # the first declared mode
    ("lost", "ok", ("lost", None)),  # the second
    ("ok", "taken", (None, "taken")),  # the second
    ("ok", "dropped", (None, "dropped")),
    ("lost", "taken", ("lost", "taken")),  # both groups failed, each its own mode
    ("stuck", "none", ("stuck", None)),  # keep failed in no declared way
])
def test_each_failure_is_the_mode_its_state_matches(courier: tuple[Domain, Problem],
                                                    arrive: str, keep: str,
                                                    modes: tuple[str | None, ...]) -> None:
    domain, _ = courier
    obs = haul("p1", "Π_1", arrive, keep, 1.0)
    cls = classify(domain.actions["haul"], obs.args, obs.after)
    assert cls.groups_ok == (arrive == "ok", keep == "ok")
    assert cls.modes == modes


def test_outcome_labels_of_every_kind() -> None:
    names = ("arrive", "keep")
    assert outcome_label((True, True), (None, None), names) == "success"
    assert outcome_label((True, False), (None, "taken"), names) == "taken"
    assert outcome_label((True, False), (None, None), names) == "keep-failed"
    # The first failed group names the outcome, whatever the later ones did.
    assert outcome_label((False, False), ("lost", "taken"), names) == "lost"
    assert outcome_label((False, False), (None, "taken"), names) == "arrive-failed"
    # The default group is called "success": its unnamed failure is just "failed".
    assert outcome_label((False,), (None,), ("success",)) == "failed"


def test_two_groups_two_modes_by_hand(p1_model: ActionModel) -> None:
    """Beta(3, 1) + counts: arrive (6 + 3) / (10 + 4) = 9/14, keep (7 + 3) / 14 = 5/7.
    Failure modes by frequency: arrive 1 stuck : 3 lost, keep 2 taken : 1 unnamed."""
    m = p1_model
    assert (m.level, m.n, m.pre) == ("ground", 10, "Π_1")
    assert m.group_p == pytest.approx((9 / 14, 5 / 7))
    assert m.success_probability == pytest.approx(45 / 98)
    arrive = {(True, None): F(9, 14), (False, "stuck"): F(5, 14) * F(1, 4),
              (False, "lost"): F(5, 14) * F(3, 4)}
    keep = {(True, None): F(5, 7), (False, "taken"): F(2, 7) * F(2, 3),
            (False, None): F(2, 7) * F(1, 3)}
    want = {((a_ok, k_ok), (a_m, k_m)): float(pa * pk)
            for (a_ok, a_m), pa in arrive.items() for (k_ok, k_m), pk in keep.items()}
    got = {(b.groups_ok, b.modes): b.prob for b in m.branches}
    assert got.keys() == want.keys()
    for k, p in want.items():
        assert got[k] == pytest.approx(p), k
    by_label: dict[str, float] = {}
    for b in m.branches:
        by_label[b.label] = by_label.get(b.label, 0.0) + b.prob
    assert by_label == pytest.approx({
        "success": 45 / 98, "taken": 9 / 14 * 4 / 21, "keep-failed": 9 / 14 * 2 / 21,
        "stuck": 5 / 56, "lost": 15 / 56})
    assert not m.backoffs


def test_durations_are_kept_per_outcome(p1_model: ActionModel) -> None:
    d = p1_model.durations
    assert set(d) == {"success", "taken", "keep-failed", "stuck", "lost"}
    means = {k: v.mean for k, v in d.items()}
    assert means == pytest.approx({"success": 23.0, "taken": 30.0, "keep-failed": 40.0,
                                   "stuck": 50.0, "lost": 194 / 3})
    assert sorted(d["lost"].samples.tolist()) == [60.0, 64.0, 70.0]  # type: ignore[union-attr]


def test_durations_of_the_default_groups_outcomes(courier: tuple[Domain, Problem]) -> None:
    """scan: 3 successes (2 s), a blurred scan (5 s), a failure of no declared mode (9 s):
    outcomes success, blurred and failed; Beta(1, 1) gives (3 + 1) / (5 + 2) = 4/7."""
    domain, problem = courier
    held = frozenset({Atom("holding", ("bot", "p1"))})
    done = held | {Atom("scanned", ("p1",))}
    obs = [Observation("scan", ("bot", "p1"), held, done, 2.0) for _ in range(3)]
    obs.append(Observation("scan", ("bot", "p1"), held, held | {Atom("blurred", ("p1",))}, 5.0))
    obs.append(Observation("scan", ("bot", "p1"), held, held, 9.0))
    m = todays_model(domain, obs, problem.objects).model(domain.actions["scan"], ("bot", "p1"),
                                                        held)
    assert m.group_p == pytest.approx((4 / 7,))
    assert {b.label: b.prob for b in m.branches} == pytest.approx(
        {"success": 4 / 7, "blurred": 3 / 7 / 2, "failed": 3 / 7 / 2})
    assert {k: v.mean for k, v in m.durations.items()} == \
        {"success": 2.0, "blurred": 5.0, "failed": 9.0}


def test_overlapping_disjuncts_are_three_keys(courier: tuple[Domain, Problem]) -> None:
    """Π_1 alone, Π_2 alone and both at once are learned apart. Under Π_2: 4 clean runs,
    arrive (4 + 3) / (4 + 4) = 7/8. Under both: 2 runs stuck, arrive 3/6, keep 5/6."""
    domain, problem = courier
    obs = [haul("p1", "Π_1", a, k, d) for a, k, d in P1_RUNS]
    obs += [haul("p1", "Π_2", "ok", "ok", 15.0) for _ in range(4)]
    obs += [haul("p1", "Π_1+Π_2", "stuck", "ok", 45.0) for _ in range(2)]
    model = todays_model(domain, obs, problem.objects)
    act = domain.actions["haul"]
    got = {pre: model.model(act, haul_args("p1"), haul_state("p1", pre)) for pre in PI_ATOMS}
    assert {pre: (m.pre, m.n) for pre, m in got.items()} == {
        "Π_1": ("Π_1", 10), "Π_2": ("Π_2", 4), "Π_1+Π_2": ("Π_1+Π_2", 2)}
    assert got["Π_1"].group_p == pytest.approx((9 / 14, 5 / 7))
    assert got["Π_2"].group_p == pytest.approx((7 / 8, 7 / 8))
    assert got["Π_1+Π_2"].group_p == pytest.approx((1 / 2, 5 / 6))
    assert {k: v.mean for k, v in got["Π_2"].durations.items()}["success"] == 15.0
    assert got["Π_1+Π_2"].durations["stuck"].mean == 45.0
    assert model.counts(act, haul_args("p1"), frozenset({0, 1})) == 2


def test_priors_are_pseudo_counts(courier: tuple[Domain, Problem]) -> None:
    """Beta(0.75 · 4, 0.25 · 4) = Beta(3, 1): no data gives 3/4; 2 failures in 2 give
    3/6; 20 successes in 20 give 23/24, never 1."""
    domain, problem = courier
    act = domain.actions["haul"]
    for runs, want in (([], 3 / 4), ([("lost", "dropped")] * 2, 3 / 6),
                       ([("ok", "ok")] * 20, 23 / 24)):
        obs = [haul("p1", "Π_1", a, k, 1.0) for a, k in runs]
        m = todays_model(domain, obs, problem.objects).model(act, haul_args("p1"),
                                                            haul_state("p1", "Π_1"))
        assert m.group_p == pytest.approx((want, want)), runs
        assert m.n == len(runs)


def test_a_ground_key_is_its_own_counts_alone(courier: tuple[Domain, Problem]) -> None:
    """Today's estimator does not pool: p2's single clean run decides p2's model whatever
    p1's ten runs say: arrive and keep (1 + 3) / (1 + 4) = 4/5. What p2 never showed is
    backed off and reported: its failure modes uniform over the declared ones, a duration
    from p1's runs (typed) where they have one, else from all p2's outcomes."""
    domain, problem = courier
    obs = [haul("p1", "Π_1", a, k, d) for a, k, d in P1_RUNS]
    obs.append(haul("p2", "Π_1", "ok", "ok", 12.0))
    m = todays_model(domain, obs, problem.objects).model(
        domain.actions["haul"], haul_args("p2"), haul_state("p2", "Π_1"))
    assert (m.level, m.n) == ("ground", 1)
    assert m.group_p == pytest.approx((4 / 5, 4 / 5))
    by_modes = {b.modes: b.prob for b in m.branches if not any(b.groups_ok)}
    assert by_modes == pytest.approx({(a, k): 1 / 5 * 1 / 2 * 1 / 5 * 1 / 2
                                      for a in ("stuck", "lost") for k in ("dropped", "taken")})
    means = {k: v.mean for k, v in m.durations.items()}
    # success: p2's own; stuck, lost, taken: p1's (typed); dropped: nobody's, so p2's all.
    assert means == pytest.approx({"success": 12.0, "stuck": 50.0, "lost": 194 / 3,
                                   "taken": 30.0, "dropped": 12.0})
    texts = {str(b) for b in m.backoffs}
    assert {t.split(": backed off to ")[1] for t in texts} == {
        "uniform over the declared modes (no failure observed)", "typed",
        "the durations of all its outcomes"}
    assert "haul(bot, p2, dock, shelf) [Π_1] duration of outcome 'dropped': backed off to " \
        "the durations of all its outcomes" in texts


def test_backoff_levels(courier: tuple[Domain, Problem]) -> None:
    """p1 seen under Π_1 only: p1 under Π_1 is ground, p2 under Π_1 is typed (p1's counts),
    and Π_2, seen for no parcel, falls to the declared prior with its gamma durations."""
    domain, problem = courier
    obs = [haul("p1", "Π_1", a, k, d) for a, k, d in P1_RUNS]
    model = todays_model(domain, obs, problem.objects)
    act = domain.actions["haul"]
    typed = model.model(act, haul_args("p2"), haul_state("p2", "Π_1"))
    assert (typed.level, typed.n) == ("typed", 10)
    assert typed.group_p == pytest.approx((9 / 14, 5 / 7))
    assert typed.durations["lost"].mean == pytest.approx(194 / 3)
    assert [str(b) for b in typed.backoffs] == [
        "haul(bot, p2, dock, shelf) [Π_1] outcomes: backed off to typed (10 observations of "
        "haul on robot, parcel, place, place)"]
    prior = model.model(act, haul_args("p2"), haul_state("p2", "Π_2"))
    assert (prior.level, prior.n) == ("prior", 0)
    assert prior.group_p == pytest.approx((0.75, 0.75))
    assert all(d.samples is None and (d.mean, d.std) == (20.0, 5.0)
               for d in prior.durations.values())
    scan = domain.actions["scan"]
    with pytest.raises(ModelError, match=r"no experience of scan\(bot, p2\)"):
        model.model(scan, ("bot", "p2"), frozenset({Atom("holding", ("bot", "p2"))}))
