"""The shipped experience is what its provenance says: the default is the training in the
Drake arena, and the stand-in's training regenerates bit for bit."""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

from selfassess.assess.experience.loading import DEFAULT_DATA, embedded, load_experience
from selfassess.assess.training.standin_data import generate


def _sha(name: str) -> str:
    data = (resources.files("selfassess.assess") / "data" / name).read_bytes()
    return hashlib.sha256(data).hexdigest()


def test_the_default_is_the_arena_training_and_nothing_stand_in() -> None:
    exp = embedded("default")
    prov = exp.provenance
    assert prov is not None and prov["standin"] is False
    assert prov == embedded("arena").provenance
    assert _sha(DEFAULT_DATA) == prov["sha256"]
    assert "stand-in" not in exp.description
    assert {o.source for o in exp.observations} == {"drake"}
    # What a fresh machine with no database of its own assesses with.
    assert load_experience("default").observations == exp.observations


def test_standin_provenance_matches_the_data() -> None:
    exp = embedded("standin")
    prov = exp.provenance
    assert prov is not None and prov["standin"] is True
    assert len(exp.observations) == prov["observations"]
    assert _sha("standin_experience.jsonl.gz") == prov["sha256"]
    assert "stand-in" in exp.description


def test_standin_regenerates_bit_for_bit(tmp_path: Path) -> None:
    fresh = generate(str(tmp_path))
    assert fresh == embedded("standin").provenance


def test_arena_training_matches_its_provenance_and_the_arena() -> None:
    from selfassess.drake_arena import ARENA_VERSION
    from selfassess.drake_arena.trained import episodes

    exp = embedded("arena")
    prov = exp.provenance
    assert prov is not None and prov["standin"] is False
    # Trained in the arena as it is now: a change of behaviour must come with a retraining.
    assert prov["arena_version"] == ARENA_VERSION
    assert len(exp.observations) == prov["observations"]
    assert {o.source for o in exp.observations} == {"drake"}
    assert _sha("arena_experience.jsonl.gz") == prov["sha256"]
    # Every episode of the protocol is in it: the paper's (25 fetches of every part, then 25
    # assemblies), 25 fetches of every part by each variant, and arena 4's 25 more fetches
    # of every part and 25 assemblies with the caddy on the tray.
    recorded = {o.episode for o in exp.observations}
    assert recorded == {ep.id for ep in episodes()}
    assert len(recorded) == prov["episodes"] == 6 * 25 + 25 + 3 * 6 * 25 + 6 * 25 + 25
    assert "arena" in exp.description and "stand-in" not in exp.description
