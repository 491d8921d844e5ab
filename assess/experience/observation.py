"""Observations: one per execution of a primitive action, as records, JSON and JSON Lines.

An observation is what the robot saw: the action and its arguments, the states before and
after (closed world), how long it took, where in a task it ran, and which domain it belongs
to. JSON Lines is the exchange format (``docs/guides/experience.md``); a record is checked
field by field, and against the domain, before it is kept."""

from __future__ import annotations

import functools
import gzip
import hashlib
import io
import json
import math
import re
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any

from selfassess.domains.errors import ExperienceError, Position, choices
from selfassess.domains.files import atomic
from selfassess.domains.identity import DomainTag
from selfassess.domains.model import Atom, Domain

if TYPE_CHECKING:
    pass



ENV_DB = "SELFASSESS_DB"


# A file descriptor to which the store writes the uid of every observation it has committed,
# a line each, once it is committed: the acknowledgement channel a supervising process reads.
ENV_ACK_FD = "SELFASSESS_ACK_FD"


_ATOM = re.compile(r"^\s*([A-Za-z][\w-]*)\s*(?:\((.*)\))?\s*$")


REQUIRED = ("action", "args", "before", "after", "duration")


OPTIONAL = ("time", "source", "path", "episode", "tag", "uid", "domain")


FIELDS = frozenset(REQUIRED + OPTIONAL)


# The longest duration a record may give, in seconds: the bound of a companion prior's mean.
MAX_DURATION = 1e9


@dataclass(frozen=True)
class Observation:
    """One execution of one primitive action, as the robot saw it.

    ``before`` and ``after`` hold the atoms that were true (closed world: an atom not listed
    was false); the learner looks only at the atoms the action's conditions mention.
    ``domain`` is the domain it was recorded for (None: recorded before records kept it).
    """

    action: str
    args: tuple[str, ...]
    before: frozenset[Atom]
    after: frozenset[Atom]
    duration: float
    time: str | None = None
    source: str = "import"
    path: str = ""
    episode: str | None = None
    tag: str = "train"
    uid: str = field(default="", compare=False)
    domain: DomainTag | None = None

    def with_uid(self) -> Observation:
        """This observation with its content hash as ``uid`` if it has none."""
        return self if self.uid else replace(self, uid=content_uid(self))

    def to_json(self) -> dict[str, Any]:
        """The JSON Lines record of this observation (docs/guides/experience.md); ``domain`` only
        where the record knows it."""
        out: dict[str, Any] = {
            "action": self.action,
            "args": list(self.args),
            "before": sorted(str(a) for a in self.before),
            "after": sorted(str(a) for a in self.after),
            "duration": self.duration,
            "time": self.time,
            "source": self.source,
            "path": self.path,
            "episode": self.episode,
            "tag": self.tag,
            "uid": self.with_uid().uid,
        }
        if self.domain is not None:
            out["domain"] = self.domain.to_json()
        return out


def content_uid(obs: Observation) -> str:
    """A hash of everything an observation says: the same record imported twice is one.
    The domain counts where the record has one (the same execution recorded for two domains
    is two records); a record without one hashes as it did before domains were kept."""
    return _content_hash(obs.action, obs.args, obs.before, obs.after, obs.duration, obs.time,
                         obs.source, obs.path, obs.episode, obs.tag, obs.domain)


def _content_hash(action: str, args: tuple[str, ...], before: frozenset[Atom],
                  after: frozenset[Atom], duration: float, time: str | None, source: str,
                  path: str, episode: str | None, tag: str, domain: DomainTag | None) -> str:
    return content_hash(action, args, state_text(before), state_text(after), duration, time,
                        source, path, episode, tag, domain)


def content_hash(action: str, args: Sequence[str], before: Sequence[str],
                 after: Sequence[str], duration: float, time: str | None, source: str,
                 path: str, episode: str | None, tag: str, domain: DomainTag | None) -> str:
    """:func:`content_uid` of a record's fields, its states as their sorted atoms' text."""
    fields: list[Any] = [action, list(args), list(before), list(after), repr(duration), time,
                         source, path, episode, tag]
    if domain is not None:
        fields.append([domain.name, domain.fingerprint])
    return hashlib.sha256(_COMPACT.encode(fields).encode()).hexdigest()[:32]


# json.dumps(..., separators=(",", ":")), made once (dumps makes an encoder every call).
_COMPACT = json.JSONEncoder(separators=(",", ":"))


def stamped(obs: Observation, domain: DomainTag) -> Observation:
    """``obs`` as a record of ``domain``. A uid that was the hash of its content becomes the
    hash of its content with the domain, so the same record reaches the same uid whether it
    came with its domain or was given one; a uid assigned otherwise is kept."""
    derived = not obs.uid or obs.uid == content_uid(obs)
    return replace(obs, domain=domain, uid="" if derived else obs.uid).with_uid()


def now_iso() -> str:
    """The current time, UTC, ISO 8601."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


@functools.lru_cache(maxsize=1 << 16)
def state_text(atoms: frozenset[Atom]) -> tuple[str, ...]:
    """A state's atoms as text, sorted: as records and rows write them (states repeat, so
    each is written once)."""
    return tuple(sorted(map(str, atoms)))


def parse_atom(text: str) -> Atom:
    """Read ``pred(a, b)`` (paper notation) into an atom."""
    return _parse_atom(text)


@functools.lru_cache(maxsize=1 << 16)  # the same atoms, record after record
def _parse_atom(text: str) -> Atom:
    m = _ATOM.match(text)
    if not m:
        raise ValueError(f"cannot read atom '{text}'; write it as pred(arg, ...)")
    args = tuple(a.strip().lower() for a in m.group(2).split(",")) if m.group(2) else ()
    if any(not a for a in args):
        raise ValueError(f"empty argument in atom '{text}'")
    return Atom(m.group(1).lower(), args)


def observation_from_json(record: Any, domain: Domain | None, pos: Position, *,
                          recorded_for: DomainTag | None = None) -> Observation:
    """Check one JSON record and build its observation; errors name the field. With
    ``recorded_for``, a record that names no domain is that domain's (:func:`stamped`, at
    the cost of one hash)."""
    def fail(msg: str) -> ExperienceError:
        return ExperienceError(msg, pos)

    if not isinstance(record, dict):
        raise fail("a record must be a JSON object")
    missing = [k for k in REQUIRED if k not in record]
    if missing:
        raise fail(f"missing field(s) {', '.join(missing)}; required: {', '.join(REQUIRED)}")
    if not FIELDS.issuperset(record):
        unknown = [k for k in record if k not in FIELDS]
        raise fail(f"unknown field(s) {', '.join(unknown)}; valid: "
                   f"{', '.join(REQUIRED + OPTIONAL)}")
    action = record["action"]
    if not isinstance(action, str) or not action:
        raise fail(f"field 'action' must be a non-empty string, found {action!r}")
    args = record["args"]
    if not isinstance(args, list) or not all(isinstance(a, str) and a for a in args):
        raise fail(f"field 'args' must be a list of names, found {args!r}")
    duration = check_duration(record["duration"], fail)
    for key, value in record.items():
        if not _ascii(value) and not _unicode(value):
            raise fail(f"field '{key}' holds text that is not Unicode (a lone surrogate, "
                       "such as \\ud800)")
    atoms: dict[str, frozenset[Atom]] = {}
    for key in ("before", "after"):
        value = record[key]
        if not isinstance(value, list) or not all(isinstance(a, str) for a in value):
            raise fail(f"field '{key}' must be a list of atoms such as \"at(robot, caddy)\"")
        try:
            atoms[key] = frozenset(parse_atom(a) for a in value)
        except ValueError as exc:
            raise fail(f"field '{key}': {exc}") from None
    for key in OPTIONAL:
        value = record.get(key)
        if key != "domain" and value is not None and not isinstance(value, str):
            raise fail(f"field '{key}' must be a string or null, found {value!r}")
    own = _tag_of(record.get("domain"), fail)
    content = (action.lower(), tuple(a.lower() for a in args), atoms["before"], atoms["after"],
               duration, record.get("time"), record.get("source") or "import",
               record.get("path") or "", record.get("episode"), record.get("tag") or "train")
    uid = record.get("uid") or ""
    if domain is not None and (own is None or own.name == domain.name):
        # A record of another domain is that domain's to check; it is kept, not learned from.
        check_against_domain(Observation(*content), domain, pos)
    mine = own
    if own is None and recorded_for is not None:
        # As stamped() decides: a uid that was its content's hash is hashed with the domain.
        mine = recorded_for
        if uid and uid == _content_hash(*content, None):
            uid = ""
    # Built once, with its uid (a record is read a million times in a large import).
    return Observation(*content, uid or _content_hash(*content, mine), mine)


def check_duration(value: Any, fail: Callable[[str], ExperienceError]) -> float:
    """A record's ``duration``: a number of seconds in [0, :data:`MAX_DURATION`]. An integer
    is compared as it is, since one of 400 digits has no float."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise fail(f"field 'duration' must be a number of seconds, found {value!r}")
    if (isinstance(value, float) and not math.isfinite(value)) or value < 0:
        raise fail(f"field 'duration' must be finite and non-negative, found {value!r}")
    if value > MAX_DURATION:
        shown = f"{value:.6g}" if isinstance(value, float) or value < 10**20 else \
            f"an integer of {len(str(value))} digits"
        raise fail(f"field 'duration' must be at most {MAX_DURATION:g} seconds, found {shown}")
    return float(value)


def _ascii(value: Any) -> bool:
    """Whether a JSON value is plain ASCII text, or a list of it: most fields of most
    records, told apart at the cost of a flag each (no encoding tried)."""
    if isinstance(value, str):
        return value.isascii()
    if isinstance(value, list):
        return all(type(v) is str and v.isascii() for v in value)
    return not isinstance(value, dict)


def _unicode(value: Any) -> bool:
    """Whether every string in a JSON value can be written as UTF-8 (JSON's ``\\ud800``
    reads into a lone surrogate, which no database or file can hold)."""
    if isinstance(value, str):
        if value.isascii():  # a flag of the string's: no encoding to try
            return True
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            return False
        return True
    if isinstance(value, list):
        return all(_unicode(v) for v in value)
    if isinstance(value, dict):
        return all(_unicode(k) and _unicode(v) for k, v in value.items())
    return True


def _tag_of(value: Any, fail: Callable[[str], ExperienceError]) -> DomainTag | None:
    """The record's ``domain`` field: null, or ``{"name": ..., "fingerprint": ...}``."""
    if value is None:
        return None
    if not isinstance(value, dict) or set(value) != {"name", "fingerprint"} \
            or not all(isinstance(v, str) and v for v in value.values()):
        raise fail("field 'domain' must be null or an object with the strings 'name' and "
                   f"'fingerprint', found {value!r}")
    return DomainTag(value["name"].lower(), value["fingerprint"])


def check_against_domain(obs: Observation, domain: Domain, pos: Position | None) -> None:
    """An observation must name a primitive action of the domain, with its arity, and atoms
    of declared predicates with their arity."""
    act = domain.actions.get(obs.action)
    if act is None:
        raise ExperienceError(f"unknown action '{obs.action}'; actions of domain "
                              f"'{domain.name}': {choices(domain.actions)}", pos)
    if len(obs.args) != len(act.params):
        raise ExperienceError(f"arity mismatch: '{obs.action}' takes {len(act.params)} "
                              f"argument(s), the record gives {len(obs.args)}", pos)
    for atom in obs.before | obs.after:
        params = domain.predicates.get(atom.pred)
        if params is None:
            raise ExperienceError(f"unknown predicate '{atom.pred}' in atom '{atom}'; valid: "
                                  f"{choices(domain.predicates)}", pos)
        if len(params) != len(atom.args):
            raise ExperienceError(f"arity mismatch in atom '{atom}': '{atom.pred}' takes "
                                  f"{len(params)} argument(s)", pos)


def _open_text(path: str) -> Any:
    if path.endswith(".gz"):
        return gzip.open(path, "rt", encoding="utf-8")
    return open(path, encoding="utf-8")


def read_text(path: str, what: str) -> str:
    """The text of a file (``.gz`` too); an unreadable or non-UTF-8 file is an error at
    ``path:1:1``."""
    try:
        with _open_text(path) as f:
            return str(f.read())
    except (OSError, EOFError) as exc:
        raise ExperienceError(f"cannot read {what}: {exc}", Position(path, 1, 1)) from exc
    except UnicodeDecodeError as exc:
        raise ExperienceError(f"{what} is not UTF-8 text", Position(path, 1, 1)) from exc


def json_lines(path: str, what: str) -> Iterator[tuple[Position, Any]]:
    """The records of a JSON Lines file (``.gz`` too) with their positions; blank lines are
    skipped, and a line that is not JSON is an error at its ``file:line:col``."""
    return parse_json_lines(read_text(path, what), path)


def parse_json_lines(text: str, name: str) -> Iterator[tuple[Position, Any]]:
    """The records of JSON Lines text read from ``name``, as :func:`json_lines` gives."""
    return json_records(io.StringIO(text), name)


def json_records(lines: Iterable[str], name: str) -> Iterator[tuple[Position, Any]]:
    """The records of JSON Lines read line by line from ``name`` (a file or a stream, never
    held whole), with their positions; blank lines are skipped."""
    source = iter(lines)
    for i, line in enumerate(source, start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            last = next(source, None) is None  # nothing after it, not even a blank line
            hint = " (the last line is cut short: was the log truncated?)" if last else ""
            # json's messages end "... at" (the position, which the error gives itself).
            msg = re.sub(r"\s+(starting\s+)?at$", "", exc.msg)
            raise ExperienceError(f"not valid JSON: {msg}{hint}",
                                  Position(name, i, exc.colno)) from None
        except ValueError:  # Python's bound on the digits of an integer (4,300)
            raise ExperienceError(f"a number of more than {sys.get_int_max_str_digits():,} "
                                  "digits", Position(name, i, 1)) from None
        except RecursionError:
            raise ExperienceError("lists or objects nested too deep for a record",
                                  Position(name, i, 1)) from None
        yield Position(name, i, 1), record


def read_jsonl(path: str, domain: Domain | None) -> list[Observation]:
    """Read and check a whole JSON Lines file (``.gz`` too); the first bad line is an error."""
    return [observation_from_json(record, domain, pos)
            for pos, record in json_lines(path, "experience file")]


def write_jsonl(observations: Iterable[Observation], path: str | None) -> int:
    """Write observations as JSON Lines to ``path`` (atomically) or to standard output."""
    import sys

    n = 0
    if path is None:
        for obs in observations:
            sys.stdout.write(json.dumps(obs.to_json(), sort_keys=True) + "\n")
            n += 1
        return n
    with atomic(path, "the experience") as raw:
        # mtime=0: the same observations give the same bytes, so shipped data is checkable.
        sink: Any = gzip.GzipFile(filename="", fileobj=raw, mode="wb", mtime=0) \
            if path.endswith(".gz") else raw
        for obs in observations:
            sink.write((json.dumps(obs.to_json(), sort_keys=True) + "\n").encode())
            n += 1
        if sink is not raw:
            sink.close()
    return n
