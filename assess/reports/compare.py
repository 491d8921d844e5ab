"""Expected against actual: the paper's Tables III and IV, with the figures that make the
comparison honest (intervals, a documented duration divergence, a location distance)."""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np

from selfassess.assess.engines.interpreter import RunRecord
from selfassess.assess.experience.observation import check_duration, json_lines
from selfassess.assess.reports.intervals import (
    kl_gaussian,
    kl_knn,
    summarize,
    total_variation,
    wilson,
)
from selfassess.domains.errors import ExperienceError, Position

SCHEMA = "selfassess.comparison/1"


def read_runs(path: str) -> list[RunRecord]:
    """Read a runs file (JSON Lines, one run a line), checking every field."""
    out: list[RunRecord] = []
    for pos, rec in json_lines(path, "runs file"):
        if not isinstance(rec, dict):
            raise ExperienceError("a run is a JSON object", pos)
        for key, typ in (("success", bool), ("duration", (int, float))):
            if key not in rec or not isinstance(rec[key], typ) or \
                    (key == "duration" and isinstance(rec[key], bool)):
                raise ExperienceError(f"field '{key}' is missing or not a "
                                      f"{'boolean' if typ is bool else 'number'}", pos)
        dur = check_duration(rec["duration"], partial(ExperienceError, position=pos))
        loc = rec.get("failure_location") or ("success" if rec["success"] else "unknown")
        out.append(RunRecord(str(rec.get("task", "")), rec["success"], dur, str(loc),
                             str(rec.get("root_cause") or loc)))
    if not out:
        raise ExperienceError("the runs file holds no runs", Position(path, 1, 1))
    return out


def _side(runs: Sequence[RunRecord]) -> dict[str, Any]:
    n = len(runs)
    k = sum(r.success for r in runs)
    dur = summarize([r.duration for r in runs])
    fails = Counter(r.failure_location for r in runs if not r.success)
    top = sorted(fails.items(), key=lambda kv: (-kv[1], kv[0]))
    return {
        "runs": n,
        "success_probability": k / n,
        "success_interval": list(wilson(k, n)),
        "duration": dur.to_json() if dur else None,
        "most_likely_failure": top[0][0] if top else None,
        "failure_locations": {loc: c / n for loc, c in top},
    }


def compare(expected: Sequence[RunRecord], actual: Sequence[RunRecord]) -> dict[str, Any]:
    """Compare simulated (expected) with executed (actual) runs of one task."""
    exp, act = _side(expected), _side(actual)
    dist_e = {**exp["failure_locations"], "success": exp["success_probability"]}
    dist_a = {**act["failure_locations"], "success": act["success_probability"]}
    ed = [r.duration for r in expected]
    ad = [r.duration for r in actual]
    kl: dict[str, Any] = {"estimator": "gaussian", "value": None, "knn": None}
    if len(ed) >= 2 and len(ad) >= 2:
        kl["value"] = kl_gaussian(ad, ed)
        kl["knn"] = kl_knn(ad, ed)
    n = len(actual)
    lo, hi = act["success_interval"]
    return {
        "schema": SCHEMA,
        "expected": exp,
        "actual": act,
        "duration_kl": kl,
        "failure_location_tv": total_variation(dist_e, dist_a),
        "expected_inside_actual_interval": lo <= exp["success_probability"] <= hi,
        "noise": noise_floor(expected, n),
        "note": f"with {n} actual runs the 95% interval of the actual success rate is "
                f"{hi - lo:.2f} wide",
    }


def noise_floor(expected: Sequence[RunRecord], n: int, *, draws: int = 1000,
                seed: int = 0) -> dict[str, Any] | None:
    """What the distances come to from sampling noise alone, with ``n`` actual runs.

    Even a model that is exactly right does not give zero: ``n`` actual runs are a sample,
    and a sample's location distribution and durations differ from the model's. Splitting
    the expected runs at random, ``draws`` times, into ``n`` that play the actual runs and
    the rest that play the expected ones (so the model is right by construction, and the
    two sides are independent, as they are in an evaluation) and measuring each split as
    :func:`compare` does gives the distances to expect under that hypothesis: their mean
    and 95th percentile. An observed distance above the 95th percentile is evidence that the
    model is wrong; one below it is not, whatever a target says. None when there are fewer
    than ``2 n`` expected runs to split. Seeded: the same runs give the same figures.
    """
    m = len(expected)
    if n < 2 or m < 2 * n:
        return None
    rng = np.random.default_rng(seed)
    keys = sorted({r.failure_location if not r.success else "success" for r in expected})
    index = {k: i for i, k in enumerate(keys)}
    cat = np.array([index[r.failure_location if not r.success else "success"]
                    for r in expected])
    dur = np.array([r.duration for r in expected])
    tv, kls, knn = np.empty(draws), np.empty(draws), np.empty(draws)
    for i in range(draws):
        perm = rng.permutation(m)
        a, e = perm[:n], perm[n:]
        pa = np.bincount(cat[a], minlength=len(keys)) / n
        pe = np.bincount(cat[e], minlength=len(keys)) / (m - n)
        tv[i] = 0.5 * np.abs(pa - pe).sum()
        kls[i] = kl_gaussian(dur[a], dur[e])
        one = kl_knn(dur[a], dur[e])
        knn[i] = math.nan if one is None else one
    # The 1-NN estimate over the splits where it is defined (none: null).
    defined = knn[~np.isnan(knn)]
    return {"runs": n, "draws": draws, "seed": seed,
            "tv_mean": float(tv.mean()), "tv_95": float(np.quantile(tv, 0.95)),
            "kl_mean": float(kls.mean()), "kl_95": float(np.quantile(kls, 0.95)),
            "knn_mean": float(defined.mean()) if len(defined) else None,
            "knn_95": float(np.quantile(defined, 0.95)) if len(defined) else None}


def one_run(expected: Sequence[RunRecord], actual: RunRecord) -> dict[str, Any]:
    """How one actual run sits in the expected distribution.

    One run cannot confirm or refute a probability, so this says how surprising it was:
    the probability the expected runs gave to its outcome (success, or failure at that
    location) and that outcome's rank among all the expected outcomes, and where its
    duration falls among the expected runs with the same outcome (all runs when fewer than
    20 share it).
    """
    side = _side(expected)
    outcomes = {"success": side["success_probability"], **side["failure_locations"]}
    ranked = sorted(outcomes.items(), key=lambda kv: (-kv[1], kv[0]))
    where = actual.failure_location if not actual.success else "success"
    p = outcomes.get(where, 0.0)
    rank = next((i for i, (loc, _) in enumerate(ranked, start=1) if loc == where), None)
    same = [r.duration for r in expected
            if (r.success and actual.success) or
            (not r.success and not actual.success and r.failure_location == where)]
    pool = same if len(same) >= 20 else [r.duration for r in expected]
    below = sum(d <= actual.duration for d in pool) / len(pool)
    return {
        "expected": side,
        "actual": actual.to_json(),
        "outcome": where,
        "outcome_probability": p,
        "outcome_rank": rank,
        "outcomes": len(ranked),
        "duration_percentile": below,
        "duration_compared_with": "runs with the same outcome" if pool is same
        else "all runs",
    }
