"""SIGKILL during training, import and execution loses nothing acknowledged, leaves a sound
database, and the runs resume without duplicating anything: a CI share of ``tests/crash.py``
(10 kills; the figures in docs/experience.md are from 60 by hand)."""

from __future__ import annotations

import crash
import pytest


@pytest.mark.slow
def test_kills_at_random_moments_lose_nothing_acknowledged() -> None:
    out = crash.main(["--train", "4", "--imports", "4", "--executes", "2", "--seed", "11"])
    assert {job: t.kills for job, t in out.items()} == {"train": 4, "import": 4, "execute": 2}
    # Every kill was checked, and the checks had acknowledged records to look for.
    assert all(t.checks >= t.kills for t in out.values())
    assert out["train"].acknowledged > 0 and out["execute"].acknowledged > 0
