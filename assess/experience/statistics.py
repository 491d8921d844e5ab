"""The learner's sufficient statistics: what a store keeps beside its records so that an
assessment never reads every record.

The learner reads of a record only its action, its arguments, its before- and after-states
and its duration (docs/reference/semantics.md): which Π disjuncts held, which groups succeeded,
which
failure mode was seen, and how long it took. Records that agree on the first four are read
the same way by every domain, so the store keeps, per *signature* (tag, domain, action,
arguments, before, after), how many records it has and their durations with the records'
ids (durations are the learner's empirical samples, kept in the order the records were
stored, since bootstrap draws index them by position). Classifying a signature through the
domain is done once per signature, when the model is learned, so a domain edited within its
fingerprint is re-read from the same statistics as it is from the records.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from selfassess.assess.experience.observation import Observation
from selfassess.domains.identity import DomainTag
from selfassess.domains.model import Atom


@dataclass(frozen=True)
class Signature:
    """What the learner reads of a record, shared by ``n`` records."""

    action: str
    args: tuple[str, ...]
    before: frozenset[Atom]
    after: frozenset[Atom]
    domain: DomainTag | None
    n: int

    def observation(self) -> Observation:
        """An observation with this signature's content (for the checks records pass)."""
        return Observation(self.action, self.args, self.before, self.after, 0.0)


@dataclass(frozen=True)
class Statistics:
    """The sufficient statistics of a selection of records.

    ``signatures`` are in the order of their first record; ``sig`` and ``seconds`` hold, for
    every record in the order the records were stored, the index of its signature and its
    duration.
    """

    signatures: tuple[Signature, ...]
    sig: np.ndarray
    seconds: np.ndarray

    @property
    def count(self) -> int:
        """How many records these statistics are of."""
        return len(self.sig)

    @staticmethod
    def of(observations: Iterable[Observation]) -> Statistics:
        """The statistics of observations, in their order."""
        index: dict[tuple[object, ...], int] = {}
        first: list[Observation] = []
        counts: list[int] = []
        sig: list[int] = []
        seconds: list[float] = []
        for o in observations:
            key = (o.action, o.args, o.before, o.after, o.domain)
            k = index.get(key)
            if k is None:
                k = index[key] = len(first)
                first.append(o)
                counts.append(0)
            counts[k] += 1
            sig.append(k)
            seconds.append(o.duration)
        sigs = [Signature(o.action, o.args, o.before, o.after, o.domain, n)
                for o, n in zip(first, counts, strict=True)]
        return Statistics(tuple(sigs), np.asarray(sig, dtype=np.int64),
                          np.asarray(seconds, dtype=float))

    @staticmethod
    def assemble(signatures: Sequence[tuple[Signature, np.ndarray, np.ndarray]]
                 ) -> Statistics:
        """The statistics of signatures given with their records' ids and durations (each
        in any order): records ordered by id, signatures by their first record."""
        if not signatures:
            return Statistics((), np.zeros(0, dtype=np.int64), np.zeros(0))
        firsts = [int(ids.min()) if len(ids) else 0 for _, ids, _ in signatures]
        order = sorted(range(len(signatures)), key=firsts.__getitem__)
        ids = np.concatenate([signatures[i][1] for i in order])
        seconds = np.concatenate([signatures[i][2] for i in order])
        sig = np.repeat(np.arange(len(order), dtype=np.int64),
                        [len(signatures[i][1]) for i in order])
        by_id = np.argsort(ids, kind="stable")
        return Statistics(tuple(signatures[i][0] for i in order), sig[by_id], seconds[by_id])

    def select(self, keep: Callable[[Signature], bool]) -> Statistics:
        """These statistics restricted to the signatures ``keep`` accepts."""
        mask = np.fromiter((keep(s) for s in self.signatures), dtype=bool,
                           count=len(self.signatures))
        if mask.all():
            return self
        renumber = np.cumsum(mask) - 1
        rows = mask[self.sig]
        return Statistics(tuple(s for s, m in zip(self.signatures, mask, strict=True) if m),
                          renumber[self.sig[rows]], self.seconds[rows])


def group(codes: np.ndarray, values: np.ndarray, groups: int) -> list[np.ndarray]:
    """``values`` split by ``codes`` (in ``range(groups)``; others dropped), each part in
    the order the values came."""
    keep = (codes >= 0) & (codes < groups)
    codes, values = codes[keep], values[keep]
    # numpy sorts 16-bit integers stably by radix: linear in the number of records.
    small = codes.astype(np.uint16) if groups <= np.iinfo(np.uint16).max else codes
    order = np.argsort(small, kind="stable")
    bounds = np.cumsum(np.bincount(codes, minlength=groups))[:-1]
    return np.split(values[order], bounds)
