"""The robot's experience as a user handles it (``selfassess experience import``, ``export``,
``summary``, ``diagnose``, and ``selfassess compare``): records in and out of the store, what
it holds and what is learned from it, what its conditions miss, and expected runs against
actual ones."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from selfassess.domains.errors import ExperienceError
from selfassess.domains.identity import domain_tag
from selfassess.executive.loading import load

if TYPE_CHECKING:
    from selfassess.assess.experience.store import Verification
    from selfassess.assess.model.diagnose import Diagnosis
    from selfassess.assess.model.diagnose import SplitTest as SplitTest


class ReadOnly(ExperienceError):
    """An embedded experience named where a database is written or verified."""


def store_path(db: str | os.PathLike[str] | None) -> str:
    """The database a command writes: ``db``, else the default (``$SELFASSESS_DB``, else the
    user data directory's); an embedded experience is read-only."""
    from selfassess.assess.experience.loading import EMBEDDED, default_db_path

    path = os.fspath(db) if db is not None else None
    if path in EMBEDDED:
        raise ReadOnly(f"the embedded experience '{path}' is read-only; give --db FILE")
    return path or default_db_path()


def import_experience(file: str | os.PathLike[str], db: str | os.PathLike[str] | None = None,
                      *, domain: str | os.PathLike[str] | None = None,
                      fmt: str | None = None) -> dict[str, Any]:
    """Import ``file`` (JSON Lines or CSV, docs/guides/experience.md; '-' for standard
    input) into ``db``: every record is read and checked against ``domain`` (into a spool)
    before the store is opened, so a bad one leaves nothing behind, not even a new empty
    database; then all records or none. ``selfassess.import/1``."""
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.records import experience_format, read_rows
    from selfassess.assess.experience.rows import redact
    from selfassess.assess.experience.store import spool_rows
    from selfassess.domains import bundled_domain_dir, load_domain

    the_domain = load_domain(os.fspath(domain) if domain is not None else bundled_domain_dir())
    name = os.fspath(file)
    chosen = fmt or experience_format(name)
    path = store_path(db)
    mine = domain_tag(the_domain)
    with spool_rows(read_rows(name, chosen, the_domain, recorded_for=mine), path) as spool, \
            open_store(path, domain=mine) as store:
        inserted, dup = store.import_spool(spool)
        total = store.count()
    return {"schema": "selfassess.import/1", "file": "<stdin>" if name == "-" else name,
            "format": chosen, "database": redact(path), "records": spool.total,
            "imported": inserted, "already_present": dup, "observations": total}


def export_experience(db: str | os.PathLike[str] | None = None,
                      out: str | os.PathLike[str] | None = None, *,
                      tag: str | None = None) -> dict[str, Any]:
    """Export the observations (only ``tag``'s with a tag) as JSON Lines to ``out`` (None:
    standard output). ``selfassess.export/1``."""
    from selfassess.assess.experience.loading import load_experience
    from selfassess.assess.experience.observation import write_jsonl

    exp = load_experience(os.fspath(db) if db is not None else None, tag=tag)
    target = os.fspath(out) if out is not None else None
    n = write_jsonl(exp.observations, target)
    return {"schema": "selfassess.export/1", "experience": exp.description, "tag": tag,
            "file": target, "observations": n}


@dataclass(frozen=True)
class Summary:
    """What the experience holds and what the model learns from it, per action
    (``summary``, ``selfassess.experience/1``), with the recount of the store's statistics
    when one was asked for."""

    summary: dict[str, Any]
    verified: Verification | None = None


def summarize(db: str | os.PathLike[str] | None = None, *,
              domain: str | os.PathLike[str] | None = None,
              problem: str | os.PathLike[str] | None = None, verify: bool = False) -> Summary:
    """Summarise the experience of ``db`` for the domain; with ``verify``, recount the
    store's sufficient statistics from its records and compare them."""
    from selfassess.assess.experience.databases import open_store
    from selfassess.assess.experience.loading import EMBEDDED, load_experience
    from selfassess.assess.experience.rows import is_url
    from selfassess.assess.reports.summary import summarize_experience

    the_domain, the_problem = load(os.fspath(domain) if domain is not None else None,
                                   os.fspath(problem) if problem is not None else None)
    name = os.fspath(db) if db is not None else None
    where = store_path(name) if name not in EMBEDDED else name
    if verify and (name in EMBEDDED or (name is None and not is_url(where)
                                        and not os.path.exists(where))):
        raise ReadOnly("--verify checks a store's statistics; the embedded experience has "
                       "none: give --db FILE or --db postgresql://...")
    exp = load_experience(name, the_domain, tag=None)
    summary = summarize_experience(the_problem, exp)
    if not verify:
        return Summary(summary)
    with open_store(store_path(name), create=False) as store:
        checked = store.verify()
    summary["verified"] = {"records": checked.records, "signatures": checked.signatures,
                           "equal": checked.ok, "differences": list(checked.differences)}
    return Summary(summary, checked)


def diagnose_experience(db: str | os.PathLike[str] | None = None, *,
                        domain: str | os.PathLike[str] | None = None,
                        problem: str | os.PathLike[str] | None = None, alpha: float = 0.05,
                        min_count: int = 20, tag: str | None = "train"
                        ) -> tuple[Diagnosis, dict[str, Any] | None]:
    """What the learned model's conditions miss (:mod:`selfassess.assess.model.diagnose`),
    for the observations with ``tag`` (all with None); and the domain the experience
    belongs to, as JSON."""
    from selfassess.assess.experience.loading import load_experience
    from selfassess.assess.model.diagnose import diagnose

    the_domain, the_problem = load(os.fspath(domain) if domain is not None else None,
                                   os.fspath(problem) if problem is not None else None)
    exp = load_experience(os.fspath(db) if db is not None else None, the_domain, tag=tag)
    result = diagnose(the_domain, exp, the_problem.objects, alpha=alpha, min_count=min_count)
    return result, exp.domain.to_json() if exp.domain else None


def diagnosis_json(result: Diagnosis, domain: dict[str, Any] | None, top: int) -> Any:
    """``selfassess.diagnosis/1``, with the ``top`` tests of smallest q beyond the
    findings."""
    from selfassess.assess.model.diagnose import to_json

    return to_json(result, domain, top=top)


def compare_files(expected: str | os.PathLike[str], actual: str | os.PathLike[str], *,
                  report_dir: str | os.PathLike[str] | None = None
                  ) -> tuple[dict[str, Any], str]:
    """Expected (simulated) against actual (executed) runs of one task, as runs files:
    ``selfassess.comparison/1`` (with the figures and report.html written to
    ``report_dir``), and the task's name."""
    from selfassess.assess.reports.compare import compare, read_runs

    exp, act = read_runs(os.fspath(expected)), read_runs(os.fspath(actual))
    result = compare(exp, act)
    task = exp[0].task or act[0].task
    if report_dir is not None:
        from selfassess.assess.reports.figures import write_report

        result["files"] = write_report(result, exp, act, task, os.fspath(report_dir),
                                       f"expected runs {os.fspath(expected)}; actual runs "
                                       f"{os.fspath(actual)}")
    return result, task
