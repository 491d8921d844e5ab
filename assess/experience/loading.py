"""Where assessments take their experience from: an :class:`Experience` read from a store or
from the embedded training.

The store is the robot's memory: statistics are derived from it, never stored instead of it,
so a changed domain is re-read from the same data. Every record the store acknowledges is
committed before ``add`` returns (:mod:`selfassess.assess.experience.store`); an import takes
the whole file or nothing."""

from __future__ import annotations

import hashlib
import json
import os
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from functools import cached_property
from importlib import resources
from typing import TYPE_CHECKING, Any, overload

from selfassess.domains.errors import ExperienceError, Position
from selfassess.domains.identity import DomainTag, domain_tag
from selfassess.domains.model import Atom, Domain

if TYPE_CHECKING:
    from selfassess.assess.experience.statistics import Statistics
from selfassess.assess.experience.observation import (
    ENV_DB,
    Observation,
    _tag_of,
    check_against_domain,
    read_jsonl,
    stamped,
    write_jsonl,
)


def default_db_path() -> str:
    """Where the robot's experience lives when no ``--db`` is given: ``$SELFASSESS_DB``,
    else the user data directory."""
    env = os.environ.get(ENV_DB)
    if env:
        return env
    import platformdirs

    return os.path.join(platformdirs.user_data_dir("selfassess"), "experience.db")


DEFAULT_DATA = "arena_experience.jsonl.gz"


DEFAULT_PROVENANCE = "arena_experience.json"


class StoredObservations(Sequence[Observation]):
    """A store's observations for one selection, read from the store only when first used;
    their sufficient statistics (read at once) are what assessments learn from, so an
    assessment never reads every record."""

    def __init__(self, statistics: Statistics, read: Callable[[], Sequence[Observation]],
                 sources: Callable[[], dict[str, int]] | None = None) -> None:
        self.statistics = statistics
        self._read = read
        self._sources = sources
        self._got: tuple[Observation, ...] | None = None

    def sources(self) -> dict[str, int]:
        """How many of these observations came from each source, first seen first."""
        if self._sources is not None and self._got is None:
            return self._sources()
        return dict(Counter(o.source for o in self._all()))

    def _all(self) -> tuple[Observation, ...]:
        if self._got is None:
            self._got = tuple(self._read())
        return self._got

    def __len__(self) -> int:
        return self.statistics.count if self._got is None else len(self._got)

    @overload
    def __getitem__(self, i: int) -> Observation: ...

    @overload
    def __getitem__(self, i: slice) -> Sequence[Observation]: ...

    def __getitem__(self, i: int | slice) -> Observation | Sequence[Observation]:
        return self._all()[i]

    def __iter__(self) -> Iterator[Observation]:
        return iter(self._all())

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and self._all() == tuple(other)

    def __hash__(self) -> int:
        return hash(self._all())

    def __repr__(self) -> str:
        return f"<{len(self)} stored observations>"


@dataclass(frozen=True)
class Experience:
    """The observations an assessment learns from, and a line saying where they came from.

    ``domain`` is the domain they were selected for (None: no selection); ``elsewhere``
    counts what the source holds for other domains, which is kept but not learned from.
    """

    observations: Sequence[Observation]
    description: str
    provenance: dict[str, Any] | None = None
    domain: DomainTag | None = None
    elsewhere: tuple[tuple[str, int], ...] = ()
    # A digest of exactly these observations where one is known without reading them all
    # (shipped experience: its file's): what a learned model of them is cached under.
    digest: str | None = None

    @cached_property
    def statistics(self) -> Statistics:
        """The learner's sufficient statistics of :attr:`observations`: a store's own, or
        counted from the observations."""
        if isinstance(self.observations, StoredObservations):
            return self.observations.statistics
        from selfassess.assess.experience.statistics import Statistics

        return Statistics.of(self.observations)

    def sources(self) -> dict[str, int]:
        """How many observations came from each source, first seen first."""
        if isinstance(self.observations, StoredObservations):
            return self.observations.sources()
        return dict(Counter(o.source for o in self.observations))


# Experience shipped with selfassess, by the name ``--db`` takes. The default is the training
# in the Drake arena (python -m selfassess.drake_arena.trained); ``arena`` names it too. The
# stand-in model's training (python -m selfassess.assess.training.standin_data) is there for tests,
# where a physical episode would be too slow, and is used only when asked for by name.
EMBEDDED = {"default": ("arena_experience", "embedded default"),
            "arena": ("arena_experience", "embedded arena training"),
            "standin": ("standin_experience", "embedded stand-in experience")}


def write_experience(observations: Sequence[Observation], out_dir: str, stem: str,
                     provenance: dict[str, Any]) -> dict[str, Any]:
    """Write shipped experience: ``stem.jsonl.gz`` and its provenance ``stem.json``, which
    gains the data's SHA-256. Returns the provenance."""
    data_path = os.path.join(out_dir, f"{stem}.jsonl.gz")
    write_jsonl(observations, data_path)
    with open(data_path, "rb") as f:
        provenance["sha256"] = hashlib.sha256(f.read()).hexdigest()
    with open(os.path.join(out_dir, f"{stem}.json"), "w", encoding="utf-8") as f:
        json.dump(provenance, f, indent=2)
        f.write("\n")
    return provenance


def embedded(name: str = "default", domain: Domain | None = None) -> Experience:
    """An experience shipped with selfassess (see ``EMBEDDED``), with its provenance; for
    ``domain``, nothing unless it is the domain the experience was recorded for."""
    stem, what = EMBEDDED[name]
    data = resources.files("selfassess.assess") / "data"
    prov = json.loads((data / f"{stem}.json").read_text(encoding="utf-8"))
    recorded = _tag_of(prov.get("domain"), ExperienceError)
    label = f"{what}: {prov['label']}"
    if domain is not None:
        mine = domain_tag(domain)
        if recorded != mine:
            n = int(prov.get("observations", 0))
            return Experience((), f"{what}: nothing of domain {mine} (it holds {n} "
                              f"observations of domain {recorded}, not used)", prov, mine,
                              ((str(recorded), n),))
    with resources.as_file(data / f"{stem}.jsonl.gz") as path:
        obs, digest = _shipped(str(path), recorded)
    return Experience(obs, label, prov, recorded, digest=digest)


def _shipped(path: str, recorded: DomainTag | None) -> tuple[tuple[Observation, ...], str]:
    """The records of shipped experience, stamped with the domain they were recorded for;
    kept in the cache (:mod:`selfassess.domains.cache`) under the file's content, as
    reading and checking its thousands of lines takes most of a second. Returns them and
    the key, a digest of them."""
    from selfassess.domains import cache

    with open(path, "rb") as f:
        data = f.read()
    k = cache.key("experience", cache.code_digest("selfassess.assess.experience",
                                                  "selfassess.domains"), data, recorded)
    hit = cache.load("experience", k)
    if isinstance(hit, tuple):
        return hit, k
    obs = read_jsonl(path, None)
    if recorded is not None:
        obs = [stamped(o, recorded) for o in obs]
    # Equal atoms and states made one object each: pickle then writes (and reads back) each
    # once, not once a record.
    atoms: dict[Atom, Atom] = {}
    states: dict[frozenset[Atom], frozenset[Atom]] = {}

    def shared(state: frozenset[Atom]) -> frozenset[Atom]:
        return states.setdefault(state, frozenset(atoms.setdefault(a, a) for a in state))

    out = tuple(replace(o, before=shared(o.before), after=shared(o.after)) for o in obs)
    cache.store("experience", k, out)
    return out, k


def embedded_default() -> Experience:
    """The experience shipped with selfassess as its default, with its provenance."""
    return embedded("default")


def load_experience(db: str | None, domain: Domain | None = None, *,
                    tag: str | None = "train") -> Experience:
    """The experience of ``db`` for ``domain``: its observations recorded for that domain,
    and those recorded before records kept their domain that name its actions and
    predicates. With no ``db``: ``$SELFASSESS_DB``, else the user data directory's database
    if it exists, else the embedded default. A database that was named but does not exist
    is an error (a typo must not silently assess from other data)."""
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.rows import is_url, redact

    if db in EMBEDDED:
        return embedded(db, domain)
    env = os.environ.get(ENV_DB)
    path = db or default_db_path()
    if db is None and not env and not os.path.exists(path):
        return embedded("default", domain)
    if not is_url(path) and not os.path.exists(path):
        named = f"${ENV_DB} names '{path}'" if db is None else f"no experience database at " \
            f"'{path}'"
        raise ExperienceError(f"{named}, which does not exist" if db is None else named,
                              Position(path, 1, 1))
    mine = domain_tag(domain) if domain is not None else None
    with open_store(path, create=False) as store:
        stats = store.statistics(tag=tag, domain=mine)
        counts = store.domains(tag=tag) if mine is not None else {}
    whole = stats.count
    if domain is not None:
        stats = stats.select(lambda s: s.domain is not None or _fits(s.observation(), domain))
    legacy = sum(s.n for s in stats.signatures if s.domain is None) if domain else 0

    def read() -> list[Observation]:
        with open_store(path, create=False) as again:
            return _fitting(again.observations(tag=tag, domain=mine), domain)[0]

    def sources() -> dict[str, int]:
        with open_store(path, create=False) as again:
            return again.sources(tag=tag, domain=mine)

    where = redact(path)
    what = f"database {where}" + (f", tag '{tag}'" if tag else "")
    elsewhere = tuple(sorted((str(d) if d else "unknown", n) for d, n in counts.items()
                             if d != mine and d is not None))
    skipped = counts.get(None, 0) - legacy
    if skipped:
        elsewhere += (("no domain recorded, not this domain's actions", skipped),)
    # The store counts sources by its selection; where records without a domain were left
    # out as not this domain's, they are counted from the records themselves.
    return Experience(StoredObservations(stats, read, sources if stats.count == whole else None),
                      f"{what} ({_held(stats.count, mine, legacy, elsewhere)})", None, mine,
                      elsewhere)


def _fits(obs: Observation, domain: Domain) -> bool:
    """Whether a record without a domain names the domain's actions and predicates."""
    try:
        check_against_domain(obs, domain, None)
    except ExperienceError:
        return False
    return True


def _fitting(found: list[Observation], domain: Domain | None
             ) -> tuple[list[Observation], int]:
    """The observations that fit ``domain``: its own, and those without a domain whose
    action, arity and predicates are the domain's. Returns them and how many had none."""
    if domain is None:
        return found, 0
    out: list[Observation] = []
    legacy = 0
    for o in found:
        if o.domain is None:
            if not _fits(o, domain):
                continue
            legacy += 1
        out.append(o)
    return out, legacy


def _held(n: int, mine: DomainTag | None, legacy: int,
          elsewhere: tuple[tuple[str, int], ...]) -> str:
    """``4643 observations of domain fetchit (…)``, and what else the store holds."""
    text = f"{n} observations" + (f" of domain {mine}" if mine else "")
    if legacy:
        text += f", {legacy} of them recorded before records kept their domain"
    if elsewhere:
        text += "; not used: " + ", ".join(f"{k} observations of domain {d}" if not
                                             d.startswith("no domain") else f"{k} with {d}"
                                             for d, k in elsewhere)
    return text
