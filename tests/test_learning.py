"""The learned model: Beta counts per group, Π-set conditioning, durations per outcome, and
back-off that is always reported and never invents an estimate."""

from __future__ import annotations

import pytest

from selfassess.assess.learning import LearnedModel
from selfassess.domains.errors import ModelError
from selfassess.domains.model import Atom, Domain, Problem

from conftest import observe, shuttle_experience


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


def test_the_estimate_moves_toward_the_truth_as_experience_accumulates(
        fetchit, fetchit_problem, tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Online update: each executed episode lands in the store, the next assessment learns
    from it. On the stand-in world, whose success probability for fetch(large gear) is
    known exactly, the estimate's error shrinks like the sampling error of the episodes."""
    import math

    from selfassess.assess import assess
    from selfassess.assess.experience import ExperienceStore, load_experience
    from selfassess.assess.standin import PARTS, SHORT_ROUTE, StandinWorld
    from selfassess.assess.training import paper_protocol, train
    from selfassess.domains.tasks import parse_task

    g = PARTS["largegear"]
    # goTo, find, openGripper, grasp (side), pickup after a side grasp, carry (arrive and
    # keep), place: every group must succeed.
    truth = (SHORT_ROUTE[0] * g.find * 0.995 * g.grasp_side * g.lift_side
             * SHORT_ROUTE[0] * g.keep * g.place)
    task = parse_task("fetch(robot, largegear, caddy)", fetchit_problem)
    db = str(tmp_path / "online.db")
    runs = 4000
    bounds = []
    for n in (20, 80, 320, 1280):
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
        bounds.append(bound)
    # The bound itself is what shrinks, as 1/sqrt(n): the estimate is held ever closer.
    assert all(b > a for a, b in zip(bounds[1:], bounds, strict=False))
    assert bounds[-1] < bounds[0] / 3
