"""Reading and checking self-assessment domains.

``load_domain`` reads a PDDL domain (with unified-planning) and its companion file;
``load_problem`` reads a problem of it. The bundled FetchIt! domain lives in
``domains/fetchit``.
"""

from __future__ import annotations

import os
from importlib import resources

from selfassess.domains.companion import read_companion
from selfassess.domains.errors import DomainError, Position
from selfassess.domains.formulas import Signature
from selfassess.domains.model import TRUE, Action, Domain, Problem, SuccessGroup
from selfassess.domains.pddl import precondition_dnf, read_domain_file, read_problem_file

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


def load_domain(path: str, *, companion: bool = True) -> Domain:
    """Read a domain from a directory holding ``domain.pddl`` (and ``domain.assess``), or
    from a ``.pddl`` file whose companion, if any, stands beside it; with ``companion``
    False, the PDDL file alone."""
    domain_path, companion_path = domain_files(path)
    if not companion:
        companion_path = None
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
    """Read a PDDL problem of ``domain``."""
    if not os.path.isfile(path):
        raise DomainError(f"no problem file '{path}'", Position(path, 1, 1))
    sig = Signature(domain.types, domain.predicates, domain.constants)
    pp = read_problem_file(path, domain.domain_path, domain.name, sig)
    return Problem(pp.name, domain, pp.objects, pp.init, pp.goal, path, pp.up_problem)
