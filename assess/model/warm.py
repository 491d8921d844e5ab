"""Learned models kept in the cache, warm: what learning made of an experience, and every
estimate an assessment has drawn from it since.

A :class:`~selfassess.assess.model.learned.LearnedModel` is a function of the observations, the
domain's actions, the problem's objects and the pooling; its estimates are made when first
asked for, partial pooling's concentrations by a likelihood search (scipy, whose import
alone takes half a second). For an experience whose content has a digest (the shipped
experience, :func:`selfassess.assess.experience.loading.embedded`), :func:`learned` takes the model
from the cache (:mod:`selfassess.domains.cache`) when there is one for the same digest,
domain, objects, pooling and code, and :func:`keep` stores it again once it holds more
estimates than it was taken with. An estimate is the same whichever assessment asked for it
first, so a warm model answers as a fresh one does.
"""

from __future__ import annotations

import copy
import weakref
from collections.abc import Mapping

from selfassess.assess.experience.loading import Experience
from selfassess.assess.model.learned import LearnedModel
from selfassess.assess.model.pooling import DEFAULT_POOLING, Pooling
from selfassess.domains import cache
from selfassess.domains.model import Deferred, Domain

# Each model taken or made here: its cache key, and its size when it was last stored.
_kept: weakref.WeakKeyDictionary[LearnedModel, tuple[str, int]] = weakref.WeakKeyDictionary()


def _key(domain: Domain, experience: Experience, objects: Mapping[str, str],
         pooling: Pooling) -> str | None:
    source = domain.up_reading.source if isinstance(domain.up_reading, Deferred) else None
    domain_key = getattr(source, "key", None)
    if experience.digest is None or domain_key is None:
        return None
    return cache.key("model", cache.code_digest("selfassess.assess", "selfassess.domains",
                                                "numpy", "scipy"),
                     domain_key, experience.digest, sorted(objects.items()), pooling)


def learned(domain: Domain, experience: Experience, objects: Mapping[str, str],
            pooling: Pooling = DEFAULT_POOLING) -> LearnedModel:
    """The model learned from ``experience`` for ``domain`` and ``objects`` under
    ``pooling``: from the cache when it holds one, else learned now."""
    k = _key(domain, experience, objects, pooling)
    hit = cache.load("model", k) if k is not None else None
    if isinstance(hit, LearnedModel):
        hit.domain = domain
        model = hit
    else:
        model = LearnedModel(domain, experience.statistics, objects, pooling=pooling)
    if k is not None:
        _kept[model] = (k, model.estimates() if hit is not None else -1)
    return model


def keep(model: LearnedModel) -> None:
    """Store ``model`` (one :func:`learned` gave) if it holds estimates it did not hold
    when taken or last stored."""
    kept = _kept.get(model)
    if kept is None or model.estimates() <= kept[1]:
        return
    bare = copy.copy(model)
    bare.domain = None  # type: ignore[assignment]  # the caller's domain is put back on load
    cache.store("model", kept[0], bare)
    _kept[model] = (kept[0], model.estimates())
