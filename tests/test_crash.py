"""SIGKILL during training, import and execution loses nothing acknowledged, leaves a sound
database, and the runs resume without duplicating anything: a CI share of ``tests/helpers/crash.py``
(5 kills; 10 under ``-m slow``; the figures in docs/guides/experience.md are from 60 by hand)."""

from __future__ import annotations

import crash
import pytest


def _kills(train: int, imports: int, executes: int) -> None:
    out = crash.main(["--train", str(train), "--imports", str(imports), "--executes",
                      str(executes), "--seed", "11"])
    assert {job: t.kills for job, t in out.items()} == \
        {"train": train, "import": imports, "execute": executes}
    # Every kill was checked, and the checks had acknowledged records to look for.
    assert all(t.checks >= t.kills for t in out.values())
    assert out["train"].acknowledged > 0 and out["execute"].acknowledged > 0


def test_kills_at_random_moments_lose_nothing_acknowledged() -> None:
    _kills(2, 2, 1)


@pytest.mark.slow
def test_more_kills_lose_nothing_acknowledged() -> None:
    _kills(4, 4, 2)
