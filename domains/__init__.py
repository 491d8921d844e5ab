"""Reading and checking self-assessment domains.

``load_domain`` reads a PDDL domain (with unified-planning) and its companion file;
``load_problem`` reads a problem of it. The bundled FetchIt! domain lives in
``domains/fetchit``.
"""

from __future__ import annotations

import os
from dataclasses import replace
from importlib import resources
from typing import cast

from selfassess.domains import cache, limits
from selfassess.domains.companion import read_companion
from selfassess.domains.errors import DomainError, Position
from selfassess.domains.formulas import Signature
from selfassess.domains.model import TRUE, Action, Deferred, Domain, Problem, SuccessGroup
from selfassess.domains.pddl import (
    UpSource,
    precondition_dnf,
    read_domain_file,
    read_problem_file,
)

__all__ = ["COMPANION_SUFFIX", "bundled_domain_dir", "domain_files", "load_domain", "load_problem"]

COMPANION_SUFFIX = ".assess"


def bundled_domain_dir(name: str = "fetchit") -> str:
    """The directory of a domain shipped with selfassess."""
    path = str(resources.files("selfassess.domains") / name)
    if not os.path.isdir(path):
        raise DomainError(f"no bundled domain '{name}'; bundled: fetchit")
    return path


def domain_files(path: str) -> tuple[str, str | None]:
    """The domain file a --domain PATH names (a directory holding domain.pddl, or the file)
    and its companion beside it, if there is one."""
    domain = os.path.join(path, "domain.pddl") if os.path.isdir(path) else path
    if not os.path.isfile(domain):
        raise DomainError(f"no domain file '{domain}' (give a directory holding domain.pddl "
                          "or the .pddl file itself)")
    companion = os.path.splitext(domain)[0] + COMPANION_SUFFIX
    return domain, companion if os.path.isfile(companion) else None


def _bytes(path: str | None) -> bytes | None:
    """A file's bytes for a cache key; None when it cannot be read (the reading that
    follows then says why, at the file)."""
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            return f.read()
    except OSError:
        return None


def _text(data: bytes) -> str:
    """``data`` as a file opened as UTF-8 text reads (universal newlines)."""
    return data.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")


def _source(data: bytes | None, k: str) -> UpSource:
    assert data is not None
    return UpSource(_text(data), None, k, data)


def _domain_key(domain_path: str, companion_path: str | None,
                data: tuple[bytes | None, bytes | None]) -> str | None:
    if data[0] is None or (companion_path is not None and data[1] is None):
        return None
    return cache.key("domain", cache.code_digest("selfassess.domains", "unified_planning"),
                     limits.DISJUNCTS.value(), limits.SCRIPT_STEPS.value(), domain_path,
                     companion_path, *data)


def load_domain(path: str, *, companion: bool = True) -> Domain:
    """Read a domain from a directory holding ``domain.pddl`` (and ``domain.assess``), or
    from a ``.pddl`` file whose companion, if any, stands beside it; with ``companion``
    False, the PDDL file alone. What is read is kept in the cache (:mod:`selfassess.domains.
    cache`) under the files' contents; the same files read again come from there."""
    domain_path, companion_path = domain_files(path)
    if not companion:
        companion_path = None
    data = (_bytes(domain_path), _bytes(companion_path))
    k = _domain_key(domain_path, companion_path, data)
    hit = cache.load("domain", k) if k is not None else None
    # The default problem's existence is checked when the companion is read: checked again.
    if isinstance(hit, Domain) and (hit.default_problem is None
                                    or os.path.isfile(hit.default_problem)):
        return replace(hit, up_reading=Deferred(_source(data[0], cast(str, k))))
    domain = _read_domain(domain_path, companion_path)
    # Stored only if the files still hold what the key was made of (one may have changed
    # while it was read).
    if k is not None and (_bytes(domain_path), _bytes(companion_path)) == data:
        cache.store("domain", k, replace(domain, up_reading=None))
        return replace(domain, up_reading=Deferred(_source(data[0], k), domain.up_problem))
    return domain


def _read_domain(domain_path: str, companion_path: str | None) -> Domain:
    pddl = read_domain_file(domain_path)
    extras = {}
    scripts = {}
    default_problem = None
    if companion_path is not None:
        comp = read_companion(companion_path, pddl.name, pddl.signature, pddl.actions,
                              pddl.up_problem)
        extras, scripts, default_problem = comp.actions, comp.scripts, comp.default_problem
    actions: dict[str, Action] = {}
    for name, pa in pddl.actions.items():
        ex = extras.get(name)
        actions[name] = Action(
            name=name,
            params=pa.params,
            pre=precondition_dnf(pddl, name),
            operating=ex.operating if ex else TRUE,
            groups=ex.groups if ex else (SuccessGroup("success", pa.effects),),
            failures=ex.failures if ex else (),
            prior=ex.prior if ex else None,
            pos=pa.pos,
        )
    sig = pddl.signature
    return Domain(pddl.name, sig.types, sig.predicates, sig.objects, actions, scripts,
                  domain_path, companion_path, default_problem, pddl.up_problem)


def load_problem(domain: Domain, path: str) -> Problem:
    """Read a PDDL problem of ``domain`` (kept in the cache as :func:`load_domain` keeps a
    domain, under the problem's content and the domain's)."""
    if not os.path.isfile(path):
        raise DomainError(f"no problem file '{path}'", Position(path, 1, 1))
    source = domain.up_reading.source if isinstance(domain.up_reading, Deferred) else None
    data = _bytes(path)
    k = None
    if isinstance(source, UpSource) and source.key is not None and data is not None:
        k = cache.key("problem", source.key, path, data)
        hit = cache.load("problem", k)
        if isinstance(hit, Problem):
            return replace(hit, domain=domain, up_reading=Deferred(
                UpSource(source.domain_text, _text(data), k)))
    sig = Signature(domain.types, domain.predicates, domain.constants)
    pp = read_problem_file(path, domain.domain_path, domain.name, sig)
    problem = Problem(pp.name, domain, pp.objects, pp.init, pp.goal, path, pp.up_problem)
    # Stored only if both files still hold what was read: unified-planning read the domain
    # file again, and it must be the one the domain came from.
    if k is not None and source is not None and data is not None and \
            _bytes(path) == data and _bytes(domain.domain_path) == source.domain_bytes:
        cache.store("problem", k, replace(problem, domain=cast(Domain, None),
                                          up_reading=None))
        # The key travels with the problem: what is prepared from it is cached under it.
        return replace(problem, up_reading=Deferred(
            UpSource(source.domain_text, _text(data), k), pp.up_problem))
    return problem
