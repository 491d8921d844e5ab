"""Items of work in parallel: local worker processes, or actors on a Ray cluster.

Each worker builds its state once (``init(*initargs)``: a domain loaded, a Drake arena's
stations built) and then runs item after item on it (``work(state, item)``); every result
comes back to the process that was started, which handles it (``done``: commits an
episode's observations in one transaction, writes its line) as it arrives. ``init`` and
``work`` are module-level functions, so that a worker can import them by name.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

S = TypeVar("S")
T = TypeVar("T")
R = TypeVar("R")

RAY_NEEDED = "--ray needs Ray: pip install 'selfassess[ray]'"

# This worker process's state, made once by its initializer (_start).
_STATE: list[Any] = []


def run_parallel(items: Sequence[T], work: Callable[[S, T], R], done: Callable[[R], None],
                 *, init: Callable[..., S], initargs: tuple[Any, ...] = (), workers: int = 2,
                 ray: str | None = None) -> None:
    """Run ``work(state, item)`` for every item in ``workers`` processes (each with its
    ``state = init(*initargs)``, made once), calling ``done(result)`` here as each ends, in
    the order they end.

    Local processes are spawned, not forked (a fork would copy this process's Drake and its
    threads mid-state), with two items queued a worker: enough to keep each busy, few enough
    that an interruption loses little queued work. On an exception (a worker's, ``done``'s,
    Ctrl-C) what was handled stays handled, what is queued is cancelled, and the exception
    goes on.

    ``ray`` runs them on a Ray cluster instead: ``auto`` joins the cluster ``$RAY_ADDRESS``
    names or starts a local one on this machine, else the cluster at that address; in
    ``workers`` actors (1: one a CPU the cluster has) of one CPU each, one item in flight an
    actor. Ray is shut down after only if it was started here.
    """
    if ray is not None:
        _on_ray(items, work, done, init, initargs, workers, ray)
    elif items:
        _local(items, work, done, init, initargs, workers)


def _start(init: Callable[..., Any], initargs: tuple[Any, ...]) -> None:
    threading.Thread(target=_end_with, args=(os.getppid(),), daemon=True).start()
    _STATE[:] = [init(*initargs)]


def _end_with(parent: int) -> None:
    """End this worker when the process that started it is gone. A worker in the middle of
    an episode does not notice its parent dying (killed, even with SIGKILL) until it sends
    the result: without this, workers of a killed training kept simulating, for hours, what
    nobody would receive."""
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def _call(work: Callable[[Any, T], R], item: T) -> R:
    return work(_STATE[0], item)


def _local(items: Sequence[T], work: Callable[[S, T], R], done: Callable[[R], None],
           init: Callable[..., S], initargs: tuple[Any, ...], workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

    n = max(1, min(workers, len(items)))
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n, mp_context=ctx, initializer=_start,
                             initargs=(init, initargs)) as pool:
        queue = iter(items)
        pending: set[Future[R]] = set()
        for item in queue:
            pending.add(pool.submit(_call, work, item))
            if len(pending) >= 2 * n:
                break
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    done(fut.result())
                    nxt = next(queue, None)
                    if nxt is not None:
                        pending.add(pool.submit(_call, work, nxt))
        except BaseException:
            # What finished is handled; what is queued is dropped, not waited for.
            pool.shutdown(wait=False, cancel_futures=True)
            raise


class _Runner:
    """A Ray actor: one worker's state, made once, and the items it runs on it."""

    def __init__(self, init: Callable[..., Any], initargs: tuple[Any, ...]) -> None:
        self.state = init(*initargs)

    def run(self, work: Callable[[Any, Any], Any], item: Any) -> Any:
        """Run one item."""
        return work(self.state, item)


def _on_ray(items: Sequence[T], work: Callable[[S, T], R], done: Callable[[R], None],
            init: Callable[..., S], initargs: tuple[Any, ...], workers: int,
            address: str) -> None:
    try:
        import ray
    except ImportError:
        raise RuntimeError(RAY_NEEDED) from None
    if not items:
        return
    started = not ray.is_initialized()
    if started:
        # auto: the cluster $RAY_ADDRESS names, or a new local one; else that address.
        ray.init(address=None if address == "auto" else address, log_to_driver=False,
                 include_dashboard=False)
    runners: list[Any] = []
    try:
        n = workers if workers > 1 else max(1, int(ray.cluster_resources().get("CPU", 1)))
        actor = ray.remote(num_cpus=1)(_Runner)
        runners = [actor.remote(init, initargs) for _ in range(min(n, len(items)))]
        queue = iter(items)
        pending: dict[Any, Any] = {}
        for runner in runners:  # one item in flight an actor, the next sent as it ends
            item = next(queue, None)
            if item is not None:
                pending[runner.run.remote(work, item)] = runner
        while pending:
            [ref], _ = ray.wait(list(pending), num_returns=1)
            runner = pending.pop(ref)
            done(ray.get(ref))
            nxt = next(queue, None)
            if nxt is not None:
                pending[runner.run.remote(work, nxt)] = runner
    finally:
        # On a cluster we joined, the actors would outlive an interrupted call.
        for runner in runners:
            ray.kill(runner)
        if started:
            ray.shutdown()
