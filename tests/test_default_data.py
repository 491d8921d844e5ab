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
