"""JSON Schemas (draft 2020-12) of every JSON document selfassess writes (docs/reference/json.md).

Every document names its schema in its ``"schema"`` key, ``selfassess.NAME/VERSION``; the
schema is the file ``NAME-vVERSION.schema.json`` beside this module. The records of an
experience file carry no such key: their schema is ``selfassess.experience-record/1``.
Numbers are finite everywhere, as in JSON: a NaN or an infinity that reached Python is not a
``number`` here either.

    >>> from selfassess import schemas
    >>> schemas.validate_document({"schema": "selfassess.race/1"})
    Traceback (most recent call last):
    ...
    selfassess.schemas.SchemaError: selfassess.race/1: 'task' is a required property
"""

from __future__ import annotations

import json
import math
import re
from functools import cache
from importlib import resources
from typing import Any

from jsonschema import Draft202012Validator, validators
from jsonschema.exceptions import ValidationError, best_match
from jsonschema.protocols import Validator
from referencing import Registry, Resource

from selfassess.domains.errors import Position, SelfAssessError

EXPERIENCE_RECORD = "selfassess.experience-record/1"
_NAME = re.compile(r"^selfassess\.([a-z][a-z-]*)/([1-9][0-9]*)$")
_FILE = re.compile(r"^([a-z][a-z-]*)-v([1-9][0-9]*)\.schema\.json$")


class SchemaError(SelfAssessError):
    """A document does not fit its schema, or names no schema selfassess has."""


def _number(_checker: Any, value: Any) -> bool:
    # JSON has no NaN or Infinity: a number that reached Python as one is not a number.
    return isinstance(value, int | float) and not isinstance(value, bool) and \
        math.isfinite(value)


_Finite = validators.extend(  # type: ignore[no-untyped-call]
    Draft202012Validator,
    type_checker=Draft202012Validator.TYPE_CHECKER.redefine("number", _number))


def file_name(name: str) -> str:
    """The schema file of ``selfassess.NAME/VERSION``: ``NAME-vVERSION.schema.json``."""
    m = _NAME.match(name)
    if m is None:
        raise SchemaError(f"'{name}' is not a selfassess schema name; names look like "
                          "selfassess.assessment/1")
    return f"{m.group(1)}-v{m.group(2)}.schema.json"


def _files() -> dict[str, str]:
    """Every schema file's text by file name, ``common.schema.json`` included."""
    return {f.name: f.read_text(encoding="utf-8")
            for f in resources.files(__name__).iterdir() if f.name.endswith(".schema.json")}


@cache
def _registry() -> tuple[Registry, dict[str, dict[str, Any]]]:
    loaded = {name: json.loads(text) for name, text in _files().items()}
    registry: Registry = Registry().with_resources(
        (name, Resource.from_contents(body)) for name, body in loaded.items())
    return registry, loaded


def names() -> tuple[str, ...]:
    """The name of every document schema shipped, sorted."""
    found = (_FILE.match(f) for f in _registry()[1])
    return tuple(sorted(f"selfassess.{m.group(1)}/{m.group(2)}" for m in found if m))


def schema(name: str) -> dict[str, Any]:
    """The schema named ``name`` (``selfassess.assessment/1``), as a dict."""
    body = _registry()[1].get(file_name(name))
    if body is None:
        raise SchemaError(f"no schema '{name}'; schemas: {', '.join(names())}")
    copy: dict[str, Any] = json.loads(json.dumps(body))  # the cached one stays as shipped
    return copy


@cache
def validator(name: str) -> Validator:
    """A validator for the schema ``name``, its references resolved among the shipped
    schemas; numbers must be finite."""
    registry, loaded = _registry()
    file = file_name(name)
    if file not in loaded:
        raise SchemaError(f"no schema '{name}'; schemas: {', '.join(names())}")
    return _Finite(loaded[file], registry=registry)  # type: ignore[no-any-return]


def problem(name: str, data: Any) -> str | None:
    """Why ``data`` does not fit the schema ``name`` (the most relevant error, with where
    in the document it is), or None when it fits."""
    error: ValidationError | None = best_match(validator(name).iter_errors(data))
    if error is None:
        return None
    where = error.json_path
    return error.message if where == "$" else f"at {where}: {error.message}"


def validate(name: str, data: Any, where: Position | None = None) -> None:
    """Raise :class:`SchemaError` unless ``data`` fits the schema ``name``."""
    why = problem(name, data)
    if why is not None:
        raise SchemaError(f"{name}: {why}", where)


def validate_document(data: Any, where: Position | None = None) -> str:
    """Check a document against the schema its ``"schema"`` key names; returns the name."""
    name = data.get("schema") if isinstance(data, dict) else None
    if not isinstance(name, str):
        raise SchemaError("not a selfassess document: it has no 'schema' key naming its "
                          f"schema (one of: {', '.join(names())})", where)
    validate(name, data, where)
    return name


def _no_constant(token: str) -> Any:
    raise ValueError(f"{token} is not JSON (JSON numbers are finite)")


def loads(text: str) -> Any:
    """Parse JSON as JSON is written: ``NaN``, ``Infinity`` and ``-Infinity`` (which
    Python's json module accepts) are errors, raised as :class:`ValueError`."""
    return json.loads(text, parse_constant=_no_constant)
