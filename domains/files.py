"""Writing output files: whole or not at all, never through a predictable name.

Every file selfassess writes (reports, plans, runs, figures, exported experience) is written
to a temporary file that :mod:`tempfile` creates, unpredictably named and readable by its
owner only, in the target's own directory (so the final rename stays on one file system),
and renamed over the target only once it is complete. A target that cannot be written is one
:class:`OutputError` naming it and why.
"""

from __future__ import annotations

import contextlib
import math
import os
import tempfile
from collections.abc import Iterable, Iterator
from typing import IO, Any

from selfassess.domains.errors import OutputError, Position


def finite(data: Any) -> Any:
    """``data`` with every NaN and infinity replaced by None: JSON has no such numbers, and
    where one arises the value is undefined (a race's mean over no rollouts); each schema
    says which fields may be null for that."""
    if isinstance(data, float):
        return data if math.isfinite(data) else None
    if isinstance(data, dict):
        return {k: finite(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [finite(v) for v in data]
    return data


def json_text(data: Any) -> str:
    """The JSON text of a document, indented; never NaN or Infinity (see :func:`finite`)."""
    import json

    return json.dumps(finite(data), indent=2, sort_keys=False, allow_nan=False)


def cannot_write(path: str, exc: OSError, what: str) -> OutputError:
    """The error for ``path`` that the system refused with ``exc``."""
    reason = exc.strerror or type(exc).__name__
    parent = os.path.dirname(os.path.abspath(path))
    if isinstance(exc, FileNotFoundError) and not os.path.isdir(parent):
        reason += f" (the directory {parent} does not exist)"
    return OutputError(f"cannot write {what}: {reason}", Position(path, 1, 1))


def check_writable(path: str, what: str) -> None:
    """Fail now, before any work, when ``path`` could not be written: its directory missing,
    not a directory, or not writable (a temporary file is made and removed to find out)."""
    with atomic(path, what, replace=False):
        pass


@contextlib.contextmanager
def atomic(path: str, what: str, *, replace: bool = True) -> Iterator[IO[bytes]]:
    """A binary file to write ``path``'s new contents to; on leaving the block without an
    error it becomes ``path`` (when ``replace``, else it is removed: a trial), else it is
    removed."""
    directory = os.path.dirname(os.path.abspath(path))
    name = os.path.basename(path)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=directory)
    except OSError as exc:
        raise cannot_write(path, exc, what) from exc
    try:
        with open(fd, "wb") as f:
            yield f
        if replace:
            os.chmod(tmp, 0o666 & ~_umask())
            os.replace(tmp, path)
    except OSError as exc:
        raise cannot_write(path, exc, what) from exc
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def write_text(path: str, text: str, what: str) -> None:
    """Write ``text`` to ``path`` whole (see :func:`atomic`), ending it with a newline."""
    with atomic(path, what) as f:
        f.write((text if text.endswith("\n") else text + "\n").encode("utf-8"))


def write_lines(path: str, lines: Iterable[str], what: str) -> None:
    """Write ``lines`` (each ending in a newline) to ``path`` whole (see :func:`atomic`)."""
    with atomic(path, what) as f:
        for line in lines:
            f.write(line.encode("utf-8"))


def write_bytes(path: str, data: bytes, what: str) -> None:
    """Write ``data`` to ``path`` whole (see :func:`atomic`)."""
    with atomic(path, what) as f:
        f.write(data)


def _umask() -> int:
    """The process's umask: mkstemp makes files 0600, the files written are as open() makes
    them."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def make_dir(path: str, what: str) -> None:
    """Make the directory ``path`` (and its parents) unless it exists; an error names it."""
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot make the directory for {what}: "
                          f"{exc.strerror or type(exc).__name__}", Position(path, 1, 1)) \
            from exc


LOCK_NAME = ".selfassess.lock"


@contextlib.contextmanager
def claim_dir(path: str, what: str) -> Iterator[None]:
    """Make the directory ``path`` and hold it for this process while the block runs: a
    second claim (another ``selfassess run --out`` of the same directory) is refused, not
    interleaved file by file. The lock (``flock`` on ``.selfassess.lock`` in it) goes with
    the process, so a run killed with SIGKILL leaves nothing to clean up."""
    import fcntl

    make_dir(path, what)
    lock = os.path.join(path, LOCK_NAME)
    try:
        fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise cannot_write(lock, exc, what) from exc
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise OutputError(f"another selfassess (pid {holder}) is writing {what} here; "
                              "wait for it to finish, or give another directory",
                              Position(path, 1, 1)) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        yield
    finally:
        os.close(fd)


def _package_root() -> str:
    """The directory holding selfassess's sub-packages (``assess/``, ``domains/``, ...): the
    repository in a checkout, ``site-packages/selfassess`` in an installed copy."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def portable(path: str, base: str | None = None) -> str:
    """How a result names ``path``, so that it reads the same on every machine: a file
    shipped with selfassess by its path in the repository (``assess/data/suites/
    calibration.json``, whether installed or in a checkout), a file under ``base`` (the
    directory a result is written to) relative to it, anything else as it was given."""
    full = os.path.abspath(path)
    for root in ((base,) if base else ()) + (_package_root(),):
        root = os.path.abspath(root)
        with contextlib.suppress(ValueError):  # another drive: not under it
            if os.path.commonpath([full, root]) == root:
                return os.path.relpath(full, root)
    return path
