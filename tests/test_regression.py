"""Regression: the assessment of the shipped model under strict and monitor semantics and the
ranking reports, with pinned seeds, against the values stored in tests/data/regression.json
(``python tests/helpers/regression.py --write`` remakes them).

The bounds are the sample size's. Same code, same seed, same numbers: a run of the same code
reproduces every stored value exactly. What the bounds allow for is a change in the noise
alone (another order of random draws, another numpy), under which a Monte-Carlo estimate
moves like the difference of two independent estimates: for a proportion from n runs, a
standard deviation of sqrt(2 p (1 - p) / n); for a mean, sqrt(2) σ / sqrt(n). A change within
Z = 4.5 of those (a false alarm about once in 150,000 comparisons) is noise; beyond, it is a
change of behaviour and fails.

The exact evaluator has no noise, and its answer is the same on every machine to a relative
EXACT_REL = 1e-12 (docs/reference/semantics.md, "The same figures on every machine"): the fitted
concentrations (κ, λ, σ²/τ²) are computed from correctly rounded operations and sums alone,
so they are the same double on every IEEE-754 machine, and what is left to differ between
builds and processors is the last bit or two of numpy's elementary functions and sums
(about 1e-16 each) carried through a few thousand operations: well under 1e-12. A change
in what the model learned moves the figures far more (remaking κ to convergence moved them
by up to 6e-7), so it still fails loudly.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from typing import Any

import pytest
from regression import STORED, measure

Z = 4.5
EXACT_REL = 1e-12


@pytest.fixture(scope="module")
def stored() -> dict[str, Any]:
    with open(STORED, encoding="utf-8") as f:
        return json.load(f)  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def now() -> dict[str, Any]:
    return measure()


def proportion_bound(p: float, n: int) -> float:
    return Z * math.sqrt(2 * max(p * (1 - p), 1.0 / n) / n)


def mean_bound(std: float, n: int) -> float:
    return Z * math.sqrt(2) * std / math.sqrt(n)


def test_the_stored_values_are_of_the_shipped_model(stored: dict[str, Any],
                                                    now: dict[str, Any]) -> None:
    assert now["sha256"] == stored["sha256"], \
        "the shipped experience changed: remake the stored values (tests/helpers/regression.py)"


@pytest.mark.parametrize("mode", ["strict", "monitor"])
@pytest.mark.parametrize("task", ["fetch(robot, largegear, caddy)", "assemble(robot, caddy)"])
def test_assessment_of_the_shipped_model(task: str, mode: str, stored: dict[str, Any],
                                         now: dict[str, Any]) -> None:
    n = stored["runs"]
    old, new = stored["tasks"][mode][task], now["tasks"][mode][task]
    # What the model is: exact, no noise.
    assert new["exact_success_probability"] == pytest.approx(
        old["exact_success_probability"], rel=EXACT_REL, abs=0)
    assert new["exact_expected_duration"] == pytest.approx(
        old["exact_expected_duration"], rel=EXACT_REL, abs=0)
    # What the Monte-Carlo engine says of it: within the noise of n runs.
    p = old["success_probability"]
    assert abs(new["success_probability"] - p) <= proportion_bound(p, n)
    assert abs(new["duration_mean"] - old["duration_mean"]) <= \
        mean_bound(old["duration_std"], n)
    # And the estimate agrees with the exact value within its own noise (one estimate).
    pe = new["exact_success_probability"]
    assert abs(new["success_probability"] - pe) <= Z * math.sqrt(max(pe * (1 - pe), 1 / n) / n)


def test_the_exact_figures_on_another_processor(stored: dict[str, Any]) -> None:
    """The exact evaluator run again with numpy held to its baseline instructions (no
    AVX2, no AVX-512: other code paths for exp, log and sums, as on an older processor)
    and with no cache, in a fresh process: the stored figures to EXACT_REL."""
    import importlib

    try:  # numpy 2's name, then numpy 1's
        umath = importlib.import_module("numpy._core._multiarray_umath")
    except ImportError:
        umath = importlib.import_module("numpy.core._multiarray_umath")
    found = [f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f)]
    env = {**os.environ, "NPY_DISABLE_CPU_FEATURES": " ".join(found),
           "SELFASSESS_CACHE": "off"}
    helper = os.path.join(os.path.dirname(os.path.abspath(__file__)), "helpers", "regression.py")
    out = subprocess.run([sys.executable, helper, "--exact"],
                         env=env, capture_output=True, text=True, check=True, timeout=600)
    figures = json.loads(out.stdout)
    for mode, tasks in stored["tasks"].items():
        for task, old in tasks.items():
            p, d = figures[mode][task]
            assert p == pytest.approx(old["exact_success_probability"], rel=EXACT_REL, abs=0)
            assert d == pytest.approx(old["exact_expected_duration"], rel=EXACT_REL, abs=0)


@pytest.mark.parametrize("which", ["ranking", "fetch_ranking"])
def test_ranking_report(which: str, stored: dict[str, Any], now: dict[str, Any]) -> None:
    old, new = stored[which], now[which]
    n = old["runs"]
    # The planner is deterministic: the same candidates.
    assert sorted(tuple(p["steps"]) for p in new["plans"]) == \
        sorted(tuple(p["steps"]) for p in old["plans"])
    by_steps = {tuple(p["steps"]): p for p in new["plans"]}
    for p in old["plans"]:
        q = by_steps[tuple(p["steps"])]
        assert abs(q["score"] - p["score"]) <= proportion_bound(p["score"], n)
    # The winner must stay ahead of every candidate whose stored gap is wider than noise
    # could close (each score may move by its bound).
    first = old["plans"][0]
    new_first = by_steps[tuple(first["steps"])]["score"]
    for p in separable(old["plans"], n):
        assert new_first > by_steps[tuple(p["steps"])]["score"], p["steps"]


def separable(plans: list[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """The candidates that noise alone could not put ahead of the first, at ``n`` runs."""
    first = plans[0]
    return [p for p in plans[1:] if first["score"] - p["score"] >
            proportion_bound(first["score"], n) + proportion_bound(p["score"], n)]


def test_the_winner_check_has_a_pair_to_hold(stored: dict[str, Any]) -> None:
    """The assemble goal's candidates are within noise of each other (0.092 and 0.089 from
    1,000 runs, against bounds of about 0.058 each); the large gear's long carry is not:
    the stored ranking must keep such a pair, or the check above holds nothing."""
    ranking = stored["fetch_ranking"]
    assert separable(ranking["plans"], ranking["runs"])
