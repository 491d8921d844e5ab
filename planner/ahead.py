"""The ``eliminate`` method's searches of one ground task, run ahead on the other cores.

``eliminate`` (:mod:`selfassess.planner.candidates`) works through a queue of sets of
forbidden actions, a search each, in order. A search's plan is a function of the task and
the set alone (:class:`selfassess.planner.ground_task.GroundTask`), so the next sets in
the queue can be searched before their turn, in other processes, and each result used
when the queue reaches it: the candidates, their order and the count of searches are the
sequential run's, and only searches past the last one used are wasted.

Worker processes are started only once a search has taken long enough to be worth them
(:data:`START`): a small problem's searches take milliseconds and run here, one after the
other. The workers are forked from the planner's isolated worker, in its process group,
and die with it (planner/isolate.py).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from selfassess.planner.engines import Prepared, Solved, task_solved
from selfassess.planner.ground_task import Prior
from selfassess.planner.isolate import watch_parent

# Seconds a search must take before the next ones are run ahead in worker processes.
START = 0.2
# Searches handed to the workers ahead of the one waited for, per worker: more than one, so
# that a worker is not left idle while a long search holds the other (searches of one task
# take from milliseconds to seconds). The ones nobody asks for are ended with the workers.
AHEAD = 4

_task: Any = None  # the ground task, in a worker (forked: not pickled)
_prior: Any = None  # what its first search evaluated, likewise


def _search(forbidden: frozenset[str]) -> tuple[tuple[str, ...] | None, float]:
    t0 = time.perf_counter()
    return _task.solve(forbidden, _prior), time.perf_counter() - t0


def _watch(parent: int) -> None:
    # A worker holds the planner worker's answer pipe open (it was forked with it): should
    # the planner worker die alone, the command would wait on the pipe until its time
    # limit. Each worker watches it and ends the group when it is gone.
    threading.Thread(target=watch_parent, args=(parent,), daemon=True).start()


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class Ahead:
    """The searches of ``prepared``'s ground task, for sets asked for in queue order."""

    def __init__(self, prepared: Prepared, cores: int | None = None) -> None:
        assert prepared.task is not None
        self.prepared = prepared
        self.cores = _cores() if cores is None else cores
        self.pool: ProcessPoolExecutor | None = None
        self.pending: dict[frozenset[str], Future[tuple[tuple[str, ...] | None, float]]] = {}
        self.broken = False  # a worker died (killed, out of memory): search here from then
        self.others: set[Any] = set()
        # The first search's hFF values, lent to the others where they are theirs too.
        self.prior: Prior | None = None

    def solve(self, forbidden: frozenset[str], upcoming: Iterable[frozenset[str]]) -> Solved:
        """The search without ``forbidden``; ``upcoming`` are the sets to be asked for
        next, in order (the queue behind it), which may be searched meanwhile."""
        if self.pool is not None:
            self._submit(forbidden)
            for s in upcoming:
                if len(self.pending) >= AHEAD * self.cores:
                    break
                self._submit(s)
            try:
                names, seconds = self.pending.pop(forbidden).result()
                return task_solved(self.prepared, names, seconds)
            except BrokenProcessPool:
                # A worker process died mid-search: the search is run again here, as it
                # would have been without workers (if it is what kills a process, it ends
                # the planner's worker, which the command reports).
                self.close()
                self.broken = True
        task = self.prepared.task
        assert task is not None
        t0 = time.perf_counter()
        if not forbidden and self.prior is None:
            names, self.prior = task.recording()
        else:
            names = task.solve(forbidden, self.prior)
        seconds = time.perf_counter() - t0
        if seconds >= START and self.cores > 1 and not self.broken and self.pool is None:
            self._start()
        return task_solved(self.prepared, names, seconds)

    def _start(self) -> None:
        global _task, _prior
        _task, _prior = self.prepared.task, self.prior
        self.others = set(mp.active_children())  # the processes that are not the pool's
        # Forked, so the workers have the task without pickling it.
        self.pool = ProcessPoolExecutor(self.cores, mp_context=mp.get_context("fork"),
                                        initializer=_watch, initargs=(os.getpid(),))

    def _submit(self, forbidden: frozenset[str]) -> None:
        if forbidden not in self.pending:
            assert self.pool is not None
            self.pending[forbidden] = self.pool.submit(_search, forbidden)

    def close(self) -> None:
        """End the workers, and any search of theirs nobody will ask for."""
        if self.pool is not None:
            # The executor has no way to stop a running call: its processes, every child
            # started since the pool was (this runs in the planner's worker, where nothing
            # else starts any), are ended. They are in the planner worker's process group,
            # which is killed when the call returns anyway; this spares a caller the wait.
            for proc in set(mp.active_children()) - self.others:
                proc.kill()
            # Then the executor, which sees its workers gone and stops; until it has, it may
            # start one in place of a worker that ended, so the children are swept again.
            self.pool.shutdown(wait=True, cancel_futures=True)
            for proc in set(mp.active_children()) - self.others:
                proc.kill()
                proc.join()
            self.pool = None
        self.pending.clear()
