"""The interval the experience allows: parameters drawn from their posteriors.

With more observations the posteriors tighten, and so must the interval: roughly as
1/sqrt(n), so ten times the experience must at least halve its width (sqrt(10) = 3.2 is
what the Beta posteriors alone would give; the Monte-Carlo noise of each draw's estimate
and the priors' pseudo-counts make it a little less). Seeded throughout.
"""

from __future__ import annotations

import numpy as np
import pytest

from selfassess.assess import assess
from selfassess.assess.engines.uncertainty import posterior
from selfassess.assess.experience.loading import Experience, embedded
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.posterior import PosteriorModel
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import parse_task

TASK = "fetch(robot, largegear, caddy)"


def test_the_interval_narrows_as_observations_grow(fetchit: Domain, fetchit_problem: Problem,
                                                  tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Fetches of the large gear on the stand-in world, 20, 80 and 320 of them: each four
    times the experience must at least shrink the interval by a third (the Beta posteriors
    alone would halve it)."""
    from selfassess.assess.experience.loading import load_experience
    from selfassess.assess.experience.sqlite import ExperienceStore
    from selfassess.assess.training.protocol import paper_protocol, train
    from selfassess.assess.training.standin import StandinWorld

    t = parse_task(TASK, fetchit_problem)
    db = str(tmp_path / "grow.db")
    widths, bases = [], []
    for n in (20, 80, 320):
        episodes = paper_protocol(fetches=n, assembles=0, parts=("largegear",), name="grow")
        with ExperienceStore(db) as store:
            train(fetchit_problem, episodes, store,
                  lambda rng, _t: StandinWorld(fetchit, rng), seed=5, source="standin")
        model = LearnedModel(fetchit, load_experience(db).observations,
                             fetchit_problem.objects)
        p = posterior(model, t.target, t.call.args, fetchit_problem.init, draws=100,
                      runs=1000, seed=2)
        lo, hi = p.success_interval
        assert lo <= p.success_mean <= hi
        widths.append(hi - lo)
        assert p.basis is not None and p.basis.level == "ground"
        bases.append(p.basis.observations)
    assert widths[1] < widths[0] * 2 / 3 and widths[2] < widths[1] * 2 / 3, widths
    # And it says what it rests on, from more observations each time.
    assert bases[0] < bases[1] < bases[2], bases


def test_a_draw_is_one_consistent_world(fetchit: Domain, fetchit_problem: Problem,
                                        standin_experience: Experience) -> None:
    model = LearnedModel(fetchit, standin_experience.observations, fetchit_problem.objects)
    pm = PosteriorModel(model, np.random.default_rng(1))
    a, args = fetchit.actions["pickup"], ("robot", "largegear")
    first = pm.model_of(a, args, frozenset({0}))
    assert pm.model_of(a, args, frozenset({0})) is first  # drawn once per draw
    other = PosteriorModel(model, np.random.default_rng(2)).model_of(a, args, frozenset({0}))
    assert other.group_p != first.group_p
    # Branch probabilities still sum to one under a draw.
    assert sum(b.prob for b in first.branches) == pytest.approx(1.0)


def test_the_report_and_its_json_carry_it(fetchit_problem: Problem) -> None:
    t = parse_task(TASK, fetchit_problem)
    a = assess(fetchit_problem, t.target, t.call.args, embedded("default"), runs=2000,
               seed=0, posterior_draws=40).assessment
    assert a.posterior is not None
    data = a.to_json()["posterior"]
    assert data["draws"] == 40 and data["basis"]["observations"] > 0
    lo, hi = data["success_interval"]
    # Wider than the Monte-Carlo interval of 2,000 runs: 70 observations know less than
    # 2,000 simulations can tell.
    mlo, mhi = a.success_interval
    assert hi - lo > mhi - mlo
    assert "given" in a.posterior.sentence(a.success_probability)
    b = assess(fetchit_problem, t.target, t.call.args, embedded("default"), runs=2000,
               seed=0, posterior_draws=40).assessment
    assert b.posterior == a.posterior  # seeded
