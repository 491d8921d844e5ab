"""A fleet on one PostgreSQL server under faults loses nothing acknowledged and stores
nothing twice: a CI share of ``tests/helpers/fleet.py`` (8 writers, kills, an immediate stop of the
server; docs/guides/scale.md has the figures of a run by hand)."""

from __future__ import annotations

from typing import Any

import fleet
import pytest


def test_a_small_fleet_under_faults(postgres: Any) -> None:
    # ``postgres``: the server commands are there (else the skip, or the failure under
    # SELFASSESS_REQUIRE); the fleet runs on a server of its own, which it stops.
    out = fleet.main(["--writers", "8", "--records", "20", "--kills", "2", "--stops", "1",
                      "--imports", "1", "--import-records", "200", "--seed", "11"])
    assert out.kills == 2 and out.stops == 1
    assert out.acknowledged > 0 and out.reads > 0
    assert out.checks >= out.kills + out.stops + 1


@pytest.mark.slow
def test_a_fleet_under_many_faults(postgres: Any) -> None:
    out = fleet.main(["--writers", "8", "--records", "200", "--kills", "10", "--stops", "3",
                      "--imports", "3", "--import-records", "2000", "--seed", "5"])
    assert out.kills == 10 and out.stops == 3
    assert out.imports_killed_before_commit + out.imports_killed_after_commit <= out.kills
