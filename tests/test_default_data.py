"""The embedded default experience is what its provenance says, and regenerates bit for bit."""

from __future__ import annotations

import hashlib
from importlib import resources
from pathlib import Path

from selfassess.assess.default import generate
from selfassess.assess.experience import DEFAULT_DATA, embedded_default


def test_provenance_matches_the_data() -> None:
    exp = embedded_default()
    prov = exp.provenance
    assert prov is not None and prov["standin"] is True
    assert len(exp.observations) == prov["observations"]
    data = (resources.files("selfassess.assess") / "data" / DEFAULT_DATA).read_bytes()
    assert hashlib.sha256(data).hexdigest() == prov["sha256"]
    assert "stand-in" in exp.description


def test_regenerates_bit_for_bit(tmp_path: Path) -> None:
    fresh = generate(str(tmp_path))
    assert fresh == embedded_default().provenance


def test_arena_training_matches_its_provenance_and_the_arena() -> None:
    from selfassess.assess.experience import embedded
    from selfassess.drake_arena import ARENA_VERSION

    exp = embedded("arena")
    prov = exp.provenance
    assert prov is not None and prov["standin"] is False
    # Trained in the arena as it is now: a change of behaviour must come with a retraining.
    assert prov["arena_version"] == ARENA_VERSION
    assert len(exp.observations) == prov["observations"]
    assert {o.source for o in exp.observations} == {"drake"}
    data = (resources.files("selfassess.assess") / "data" / "arena_experience.jsonl.gz"
            ).read_bytes()
    assert hashlib.sha256(data).hexdigest() == prov["sha256"]
    # The paper's protocol: 25 fetches of every part, then 25 assemblies.
    episodes = {o.episode for o in exp.observations}
    assert len(episodes) == prov["episodes"] == 6 * 25 + 25
    assert "arena" in exp.description and "stand-in" not in exp.description
