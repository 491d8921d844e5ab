"""Failure locations, root causes and reasons, derived by hand on the stow domain
(tests/domains/stow) from its experience (conftest.stow_experience), and held against every
engine: the exact evaluator to 1e-12, the reference interpreter and both layouts of the
vectorized engine within 4.5 standard errors of the sample size (plus one run of slack).

The learned model, by hand (posterior means under Beta(1, 1); failure modes by frequency):
open-box 7/10, grasp held 7/14 = 1/2, missed 1/2 * 4/6 = 1/3, knocked off 1/2 * 2/6 = 1/6,
stow 8/10, tidy 4/5; durations are constant: open-box 1 s, grasp 2 s, stow 4 s, tidy 5 s.

kit = open-box; stow-one (= grab; stow); tidy, where grab retries the grasp while the part is
not held, three attempts within its :max-steps 6. What the cases pin down:

- A step that cannot start ends the whole run there, however deep, with its callers' path
  above it; no later step of any caller runs or adds time (the grasp after a knock-off, the
  stow into a box that did not open, the tidy with the part still in hand).
- A body entry run again in one activation is another location: ``1:grasp(bot, part)#2``.
- The step bound stops the run at the looping script (grab), with that reason; the root
  cause is the first grasp, blamed for the part not held and never healed.
- Under the strict semantics the first failed step ends the run, so the loop never retries.
"""

from __future__ import annotations

import math
from collections import Counter
from fractions import Fraction as F

import numpy as np
import pytest

from selfassess.assess.engines.exact import ExactEvaluator
from selfassess.assess.engines.interpreter import location
from selfassess.assess.engines.simulate import simulate
from selfassess.assess.engines.vector import VectorEngine
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.reports.report import Location
from selfassess.domains.model import Domain, Problem
from selfassess.domains.tasks import parse_task

from conftest import stow_experience

K = 4.5
OPEN, HELD, MISSED, KNOCKED, STOWED, TIDIED = F(7, 10), F(1, 2), F(1, 3), F(1, 6), F(4, 5), \
    F(4, 5)
D_OPEN, D_GRASP, D_STOW, D_TIDY = 1, 2, 4, 5

KIT = "kit(bot, part, box)"
STOW_ONE = f"{KIT} / 2:stow-one(bot, part, box)"
BOUND = "step bound (6) reached"
OFF = "pre-condition not met: reachable(part)"

# An outcome: (probability, duration, (stop, root cause, reason) or None for success).
Outcome = tuple[F, int, tuple[str, str, str] | None]


def grab_monitor(grab: str) -> list[Outcome]:
    """grab(bot, part) under monitor, at path ``grab``: attempt k is reached when the k - 1
    before it missed. It holds the part (success); or it knocked the part off, and attempt
    k + 1 cannot start; or, the third failed, the fourth reaches the step bound."""
    out: list[Outcome] = []
    for k in (1, 2, 3):
        reach = MISSED ** (k - 1)
        out.append((reach * HELD, D_GRASP * k, None))
        if k < 3:
            nxt = f"{grab} / 1:grasp(bot, part)#{k + 1}"
            out.append((reach * KNOCKED, D_GRASP * k, (nxt, nxt, OFF)))
    out.append((MISSED ** 2 * (1 - HELD), D_GRASP * 3,
                (grab, f"{grab} / 1:grasp(bot, part)", BOUND)))
    return out


def grab_strict(grab: str) -> list[Outcome]:
    """grab under strict: the first grasp that fails ends the run, so there is no retry."""
    first = f"{grab} / 1:grasp(bot, part)"
    return [(HELD, D_GRASP, None),
            (MISSED, D_GRASP, (first, first, "success condition not met: missed")),
            (KNOCKED, D_GRASP, (first, first, "success condition not met: knocked-off"))]


def kit_monitor() -> list[Outcome]:
    """kit under monitor. A box that did not open does not stop the run, but the stow cannot
    start (blamed on open-box); a failed stow leaves the part in hand and the run goes on to
    stow-one's end, which fails, and then the tidy cannot start (blamed on the stow); a
    failed tidy fails kit at its end."""
    stow, tidy = f"{STOW_ONE} / 2:stow(bot, part, box)", f"{KIT} / 3:tidy(bot)"
    out: list[Outcome] = []
    for p, d, fail in grab_monitor(f"{STOW_ONE} / 1:grab(bot, part)"):
        d += D_OPEN
        if fail is not None:  # grab stopped the run inside: nothing after it runs
            out.append((p, d, fail))
            continue
        out.append((p * (1 - OPEN), d, (stow, f"{KIT} / 1:open-box(bot, box)",
                                        "pre-condition not met: open(box)")))
        p, d = p * OPEN, d + D_STOW
        out.append((p * (1 - STOWED), d, (tidy, stow, "pre-condition not met: hand-empty(bot)")))
        p, d = p * STOWED, d + D_TIDY
        out.append((p * TIDIED, d, None))
        out.append((p * (1 - TIDIED), d, (f"{KIT} / end", tidy,
                                          "success condition not met at the end: tidied(bot)")))
    return out


def kit_strict() -> list[Outcome]:
    """kit under strict: the first failed step ends the run."""
    no_mode = "success condition not met: no known failure mode"
    opened = f"{KIT} / 1:open-box(bot, box)"
    out: list[Outcome] = [(1 - OPEN, D_OPEN, (opened, opened, no_mode))]
    for p, d, fail in grab_strict(f"{STOW_ONE} / 1:grab(bot, part)"):
        p, d = p * OPEN, d + D_OPEN
        if fail is not None:
            out.append((p, d, fail))
            continue
        stow, tidy = f"{STOW_ONE} / 2:stow(bot, part, box)", f"{KIT} / 3:tidy(bot)"
        out.append((p * (1 - STOWED), d + D_STOW, (stow, stow, no_mode)))
        p, d = p * STOWED, d + D_STOW + D_TIDY
        out.append((p * TIDIED, d, None))
        out.append((p * (1 - TIDIED), d, (tidy, tidy, no_mode)))
    return out


CASES = {("grab(bot, part)", "monitor"): grab_monitor("grab(bot, part)"),
         ("grab(bot, part)", "strict"): grab_strict("grab(bot, part)"),
         (KIT, "monitor"): kit_monitor(),
         (KIT, "strict"): kit_strict()}


def test_the_hand_derivations_are_distributions() -> None:
    for outcomes in CASES.values():
        assert sum(p for p, _, _ in outcomes) == 1
    # The figures the derivations come to, worked out on paper.
    assert sum(p for p, _, f in CASES[(KIT, "monitor")] if f is None) == F(364, 1125)
    assert sum(p * d for p, d, _ in CASES[(KIT, "monitor")]) == F(119, 15)
    assert sum(p for p, _, f in CASES[(KIT, "strict")] if f is None) == F(28, 125)
    assert sum(p * d for p, d, _ in CASES[(KIT, "strict")]) == F(26, 5)


def marginal(outcomes: list[Outcome], part: int) -> dict[str, float]:
    """The probability of each stop (``part`` 0) or root cause (1)."""
    out: Counter[str] = Counter()
    for p, _, f in outcomes:
        if f is not None:
            out[f[part]] += float(p)
    return dict(out)


@pytest.fixture(scope="module")
def model(stow: Domain, stow_problem: Problem) -> LearnedModel:
    return LearnedModel(stow, stow_experience(stow, stow_problem).observations,
                        stow_problem.objects)


@pytest.mark.parametrize("task,mode", list(CASES))
def test_exact_evaluator_gives_the_hand_values(model: LearnedModel, stow_problem: Problem,
                                               task: str, mode: str) -> None:
    hand = CASES[(task, mode)]
    t = parse_task(task, stow_problem)
    ex = ExactEvaluator(model, mode).evaluate(t.target, t.call.args, stow_problem.init)  # type: ignore[arg-type]
    assert ex.success_probability == pytest.approx(
        float(sum(p for p, _, f in hand if f is None)), abs=1e-12)
    assert ex.expected_duration == pytest.approx(float(sum(p * d for p, d, _ in hand)),
                                                 abs=1e-12)
    for got, want in ((ex.failure_locations, marginal(hand, 0)),
                      (ex.root_causes, marginal(hand, 1))):
        assert got.keys() == want.keys()
        for loc, q in want.items():
            assert got[loc] == pytest.approx(q, abs=1e-12), loc


def sample(engine: str, model: LearnedModel, problem: Problem, task: str, mode: str
           ) -> tuple[Counter[tuple[str, str, str] | None], np.ndarray]:
    """Each outcome's count and every run's duration, from one engine."""
    t = parse_task(task, problem)
    if engine == "reference":
        sim = simulate(model, t.target, t.call.args, problem.init, runs=4000, seed=21,
                       mode=mode)  # type: ignore[arg-type]
        return (Counter((location(r.stop), location(r.root), r.reason or "")
                        if not r.success else None for r in sim.runs),
                np.array([r.duration for r in sim.runs]))
    v = VectorEngine(model, t.target, t.call.args, problem.init, mode,  # type: ignore[arg-type]
                     grouped=engine == "grouped").run(40_000, seed=22)
    return (Counter((location(v.paths[s]), location(v.paths[r]), v.reasons[w])
                    if not ok else None
                    for ok, s, r, w in zip(v.success.tolist(), v.stop.tolist(),
                                           v.root.tolist(), v.reason.tolist(), strict=True)),
            v.duration)


@pytest.mark.parametrize("engine", ["reference", "grouped", "matrix"])
@pytest.mark.parametrize("task,mode", list(CASES))
def test_every_engine_gives_the_hand_outcomes(model: LearnedModel, stow_problem: Problem,
                                              task: str, mode: str, engine: str) -> None:
    """Each (stop, root cause, reason) jointly, success, and the mean duration."""
    hand = CASES[(task, mode)]
    want: Counter[tuple[str, str, str] | None] = Counter()
    for p, _, f in hand:
        want[f] += p  # type: ignore[assignment]
    counts, d = sample(engine, model, stow_problem, task, mode)
    n = len(d)
    assert set(counts) <= set(want), set(counts) - set(want)
    for outcome, p in want.items():
        q = float(p)
        assert abs(counts[outcome] / n - q) <= K * math.sqrt(q * (1 - q) / n) + 1 / n, \
            (outcome, counts[outcome] / n, q)
    mean = sum(p * dd for p, dd, _ in hand)
    sd = math.sqrt(float(sum(p * (dd - mean) ** 2 for p, dd, _ in hand)))
    assert abs(d.mean() - float(mean)) <= K * sd / math.sqrt(n) + 1e-9


def test_a_locations_step_has_neither_index_nor_attempt() -> None:
    loc = Location(f"{STOW_ONE} / 1:grab(bot, part) / 1:grasp(bot, part)#2", 3, 1, 0.1,
                   (0.0, 0.2), OFF)
    assert loc.step == "grasp(bot, part)"
    assert Location(f"{KIT} / end", 1, 1, 0.1, (0.0, 0.2), None).step == "end"
