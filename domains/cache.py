"""A cache of what reading a file produces, keyed by the files' content.

Reading the FetchIt! domain goes through unified-planning, whose set-up alone (it imports
every installed engine) takes seconds; its result, our :class:`~selfassess.domains.model.
Domain`, depends on nothing but the files read, the code that read them and a few limits.
So a command stores it, and the next command that reads the same bytes with the same code
takes it back in milliseconds.

An entry is found by a SHA-256 of everything its value depends on: the files' contents and
the paths they were read under (positions name them), the source of the code that made it
(:func:`code_digest`), the limits in force, the Python version. A changed file, another
version of selfassess or of unified-planning, another ``$SELFASSESS_MAX_DISJUNCTS``: another
key, so an entry is never the answer to a question it was not made for. An entry holds its
own key and is checked against it when read; one that cannot be read (truncated, written by
another version of pickle, anything) is ignored, and the value is made again and stored
over it. Entries are written to a temporary file in the cache's own directory and renamed
into place, so two processes that store one entry at once leave one whole file (the last),
and a reader never sees half of one. Nothing here ever fails a command: a cache that cannot
be written is a cache not written.

The cache lives in the user cache directory (``platformdirs``: ``$XDG_CACHE_HOME/selfassess``,
else ``~/.cache/selfassess`` on Linux), readable by its owner only; ``$SELFASSESS_CACHE``
names another directory, or ``off`` for none.
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import pickle
import sys
import tempfile
from collections.abc import Iterable
from typing import Any

ENV = "SELFASSESS_CACHE"
FORMAT = b"selfassess-cache/1"

_digests: dict[tuple[str, ...], str] = {}


def directory() -> str | None:
    """The cache directory, or None when ``$SELFASSESS_CACHE`` is ``off``."""
    env = os.environ.get(ENV, "").strip()
    if env.lower() == "off":
        return None
    if env:
        return env
    import platformdirs

    return platformdirs.user_cache_dir("selfassess", appauthor=False)


def key(*parts: object) -> str:
    """A hex SHA-256 of ``parts`` (bytes as they are, anything else by its ``repr``, which
    must say all of its value: strings, numbers, tuples and lists of them, dataclasses of
    them), each length-prefixed so that no two lists of parts run together into one key."""
    h = hashlib.sha256(FORMAT)
    h.update(f"{sys.version_info[0]}.{sys.version_info[1]}".encode())
    for p in parts:
        b = p if isinstance(p, bytes) else repr(p).encode()
        h.update(len(b).to_bytes(8, "little"))
        h.update(b)
    return h.hexdigest()


def code_digest(*modules: str) -> str:
    """A digest of the source of ``modules`` (dotted names of packages or modules; a
    package of selfassess counts with every ``.py`` file in it and below it, another with
    those directly in it), found without importing them.
    Computed once a process."""
    cached = _digests.get(modules)
    if cached is not None:
        return cached
    import importlib.util

    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = spec.origin if spec is not None else None
        if origin is None:
            h.update(f"{name}: not found".encode())
            continue
        if spec is not None and spec.submodule_search_locations:
            folder = os.path.dirname(origin)
            # Our packages with their sub-packages (assess/ has rooms); another package by
            # the modules directly in it, which change with its version (numpy's whole tree
            # is two thousand files: a tenth of a second to read each time).
            walked = os.walk(folder) if name.split(".")[0] == "selfassess" else \
                [(folder, [], os.listdir(folder))]
            files: Iterable[str] = sorted(os.path.join(d, f) for d, _, names in walked
                                          for f in names if f.endswith(".py"))
        else:
            files = (origin,)
        for path in files:
            h.update(os.path.basename(path).encode())
            with open(path, "rb") as f:
                h.update(hashlib.sha256(f.read()).digest())
    out = _digests[modules] = h.hexdigest()
    return out


def _path(kind: str, k: str) -> str | None:
    root = directory()
    return None if root is None else os.path.join(root, kind, f"{k}.pickle")


def load(kind: str, k: str) -> Any | None:
    """The value stored under ``kind``/``k``, or None when there is none that reads back
    whole with its own key."""
    path = _path(kind, k)
    if path is None:
        return None
    try:
        with open(path, "rb") as f:
            entry = pickle.load(f)
    except Exception:  # missing, truncated, from another pickle: the same as no entry
        return None
    if not (isinstance(entry, tuple) and len(entry) == 3 and entry[0] == FORMAT
            and entry[1] == k):
        return None
    return entry[2]


def store(kind: str, k: str, value: Any) -> None:
    """Store ``value`` under ``kind``/``k``: whole or not at all, never an error."""
    path = _path(kind, k)
    if path is None:
        return
    folder = os.path.dirname(path)
    tmp = None
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{k[:16]}.", suffix=".tmp", dir=folder)
        with open(fd, "wb") as f:
            pickle.dump((FORMAT, k, value), f, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(tmp, path)
        tmp = None
    except Exception:  # read-only, full, not picklable: the next command reads anew
        pass
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
