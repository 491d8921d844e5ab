"""Run planner calls in a worker process whose whole process group dies with the command.

Planner engines start their own processes (Fast Downward's and SymK's search binaries,
forbiditerative's driver); a search kept running after its Python parent was killed is a
leak a robot cannot afford. The worker is forked (so unified-planning is not imported twice),
leads its own process group, and watches its parent: when the parent is gone (killed, even
with SIGKILL) or the call times out or is interrupted, the group is killed, searches and all.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, TypeVar

T = TypeVar("T")
GRACE = 5.0  # seconds past the engine's own timeout before the worker is killed


class WorkerTimeout(Exception):
    """The worker did not answer within its time limit."""


def watch_parent(parent: int) -> None:
    """Kill this process's group once the process ``parent`` is gone (run in a thread)."""
    while True:
        if os.getppid() != parent:
            os.killpg(0, signal.SIGKILL)
        time.sleep(0.2)


def _worker(conn: Any, parent: int, fn: Callable[..., Any], args: tuple[Any, ...]) -> None:
    os.setpgid(0, 0)
    threading.Thread(target=watch_parent, args=(parent,), daemon=True).start()
    try:
        conn.send(("ok", fn(*args)))
    except BaseException as exc:
        conn.send(("error", exc))
    finally:
        conn.close()


def run_isolated(fn: Callable[..., T], *args: Any, timeout: float | None,
                 grace: float = GRACE) -> T:
    """``fn(*args)`` in a forked worker; its process group is killed when this returns.

    The worker gets ``timeout`` plus ``grace`` seconds (engines take the timeout themselves
    and should answer before); past that it is killed and :class:`WorkerTimeout` raised.
    """
    ctx = mp.get_context("fork")
    ours, theirs = ctx.Pipe(duplex=False)
    # Not a daemon: a daemon may not start processes, and the eliminate method's searches
    # run ahead in processes of the worker's (planner/ahead.py). The worker is ended all the
    # same: its group is killed below when the call returns, and by its own watch when this
    # process is gone.
    proc = ctx.Process(target=_worker, args=(theirs, os.getpid(), fn, args))
    proc.start()
    theirs.close()
    try:
        limit = None if timeout is None else timeout + grace
        if not ours.poll(limit):
            raise WorkerTimeout(f"no answer within {limit:.0f} s")
        kind, value = ours.recv()
    except EOFError:
        raise WorkerTimeout("the planner process ended without an answer") from None
    finally:
        _kill_group(proc.pid)
        proc.join(1.0)
    if kind == "error":
        raise value
    return value  # type: ignore[no-any-return]


def _kill_group(pid: int | None) -> None:
    if pid is None:
        return
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(pid, signal.SIGKILL)


@contextlib.contextmanager
def own_directory(prefix: str = "selfassess-engine-") -> Iterator[str]:
    """Work in a fresh temporary directory, removed afterwards, and come back.

    Planner engines leave files in the working directory: Fast Downward and SymK translate
    the problem to ``output.sas`` there and search what they read back from it, and
    forbiditerative keeps its ``found_plans/``. Two searches started in one directory (two
    commands, two pytest workers) read each other's task: a solvable problem came back
    proven unsolvable. The directory changes for the whole process, so this is for the
    isolated worker, where nothing else runs; paths are to be resolved before.
    """
    here = os.getcwd()
    with tempfile.TemporaryDirectory(prefix=prefix) as work:
        os.chdir(work)
        try:
            yield work
        finally:
            os.chdir(here)
