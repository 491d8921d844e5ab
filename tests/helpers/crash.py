"""SIGKILL at random moments while selfassess writes experience, and what survives.

    python tests/helpers/crash.py [--train 24] [--imports 24] [--executes 12] [--seed 7]

Three jobs, each the real command in its own process, with the store's acknowledgement
channel (``SELFASSESS_ACK_FD``: the uid of every committed observation, written after its
commit) on a pipe:

- **train**: ``selfassess train --backend standin`` (65 episodes, 449 observations), killed
  after a random number of acknowledgements plus a random delay, then run again on the same
  database, which resumes it, and killed again; in the end run to completion.
- **import**: ``selfassess experience import`` of the training's export, killed at a random
  moment of the whole run (reading, checking, the one transaction), then imported again.
- **execute**: ``selfassess execute fetch(robot, largegear, caddy) --backend drake``, a run in
  the Drake arena, killed after a random number of its observations.

After every kill: ``PRAGMA integrity_check`` is ok, every acknowledged record is in the
database, no uid is stored twice, and the learner's statistics equal a recount of the
records (``Store.verify``). An import leaves all of its records or none. After the
final runs, the trained and imported databases hold exactly what an uninterrupted run writes:
resuming duplicated nothing and lost nothing. ``tests/test_crash.py`` runs a share in CI;
the closing figures in docs/guides/experience.md come from running this by hand.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import sqlite3
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

CLI = [sys.executable, "-c", "from selfassess.cli.main import main; main()"]
TRAIN = ["train", "--backend", "standin", "--fetches", "10", "--assembles", "5"]
EXECUTE = ["execute", "fetch(robot, largegear, caddy)", "--backend", "drake"]


@dataclass
class Tally:
    """What the kills came to, per job."""

    kills: int = 0
    acknowledged: int = 0  # acknowledged records checked present after the kills
    checks: int = 0  # integrity checks passed
    finished: int = 0  # runs that ended before the moment drawn for their kill
    after_commit: int = 0  # imports killed after their one transaction committed


def run(args: list[str], env: dict[str, str], *, after_acks: int | None = None,
        then: float = 0.0, after_s: float | None = None, timeout: float = 600
        ) -> tuple[list[str], bool]:
    """Run the CLI with ``args``; SIGKILL it ``then`` seconds after it has acknowledged
    ``after_acks`` records, or ``after_s`` seconds from its start. Returns the uids
    acknowledged (including those in the pipe when it died) and whether it was killed."""
    r, w = os.pipe()
    proc = subprocess.Popen(CLI + args, env={**env, "SELFASSESS_ACK_FD": str(w)},
                            pass_fds=(w,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(w)
    start = time.monotonic()
    buf = b""
    killed = False
    deadline = None if after_s is None else start + after_s
    while True:
        wait = 0.5 if deadline is None else max(0.0, deadline - time.monotonic())
        ready, _, _ = select.select([r], [], [], wait)
        if ready:
            chunk = os.read(r, 65536)
            if not chunk:
                break  # the process closed its end: it ended
            buf += chunk
        if after_acks is not None and buf.count(b"\n") >= after_acks and not killed:
            deadline = time.monotonic() + then
            after_acks = None
        if deadline is not None and time.monotonic() >= deadline and not killed:
            os.kill(proc.pid, signal.SIGKILL)
            killed = True
        if time.monotonic() - start > timeout:
            proc.kill()
            raise RuntimeError(f"{args[0]} did not end in {timeout} s")
    proc.wait()
    os.close(r)
    # Only whole lines are acknowledgements (a write is never cut, but the reader holds to
    # what it got). A kill that lands after the last write still counts as a kill.
    return buf.decode().split("\n")[:-1], killed and proc.returncode == -signal.SIGKILL


def check(db: Path, acked: set[str], tally: Tally) -> set[str]:
    """The database after a kill: sound, holding every acknowledged record, once."""
    if not db.exists():
        assert not acked, "records were acknowledged but there is no database"
        return set()
    with sqlite3.connect(db) as con:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        n, distinct = con.execute("SELECT count(*), count(DISTINCT uid) FROM observations"
                                  ).fetchone()
        stored = {r[0] for r in con.execute("SELECT uid FROM observations")}
    assert n == distinct, "an observation was stored twice"
    # The statistics are written in each record's transaction: a kill leaves them equal to
    # the records it left.
    from selfassess.assess.experience.sqlite import ExperienceStore

    with ExperienceStore(str(db), create=False) as store:
        checked = store.verify()
    assert checked.ok, f"statistics differ from the records: {checked.differences[:3]}"
    lost = acked - stored
    assert not lost, f"{len(lost)} acknowledged record(s) lost, e.g. {sorted(lost)[:3]}"
    tally.checks += 1
    tally.acknowledged += len(acked)
    return stored


def uids(db: Path) -> list[str]:
    with sqlite3.connect(db) as con:
        return sorted(r[0] for r in con.execute("SELECT uid FROM observations"))


def kill_train(work: Path, kills: int, rng: np.random.Generator, env: dict[str, str],
               reference: Path) -> Tally:
    tally = Tally()
    db = work / "train.db"
    acked: set[str] = set()
    total = len(uids(reference))
    while tally.kills < kills:
        got, killed = run([*TRAIN, "--db", str(db)], env,
                          after_acks=int(rng.integers(1, total // 3)),
                          then=float(rng.uniform(0, 0.02)))
        acked |= set(got)
        check(db, acked, tally)
        tally.kills += killed
        if not killed:
            tally.finished += 1
            db.unlink()  # it finished before the kill: start over, to kill it again
            for extra in ("-wal", "-shm"):
                Path(f"{db}{extra}").unlink(missing_ok=True)
            acked = set()
    run([*TRAIN, "--db", str(db)], env)
    check(db, acked, tally)
    assert uids(db) == uids(reference), "resumed training differs from an uninterrupted one"
    return tally


def kill_import(work: Path, kills: int, rng: np.random.Generator, env: dict[str, str],
                log: Path, reference: Path) -> Tally:
    tally = Tally()
    t0 = time.monotonic()
    run(["experience", "import", str(log), "--db", str(work / "timing.db")], env)
    span = time.monotonic() - t0
    want = set(uids(reference))
    k = 0
    while tally.kills < kills:
        k += 1
        db = work / f"import-{k}.db"
        got, killed = run(["experience", "import", str(log), "--db", str(db)], env,
                          after_s=float(rng.uniform(0, 1.1 * span)))
        stored = check(db, set(got), tally)
        assert stored in (set(), want), f"an import left {len(stored)} of {len(want)} records"
        tally.kills += killed
        tally.finished += not killed
        tally.after_commit += killed and stored == want
        run(["experience", "import", str(log), "--db", str(db)], env)
        check(db, set(got), tally)
        assert uids(db) == sorted(want), "a repeated import differs from one import"
    return tally


def kill_execute(work: Path, kills: int, rng: np.random.Generator,
                 env: dict[str, str]) -> Tally:
    tally = Tally()
    db = work / "execute.db"
    acked: set[str] = set()
    while tally.kills < kills:
        got, killed = run([*EXECUTE, "--db", str(db), "--seed", str(tally.kills)], env,
                          after_acks=int(rng.integers(0, 7)),
                          then=float(rng.uniform(0, 1.0)))
        acked |= set(got)
        check(db, acked, tally)
        tally.kills += killed
        tally.finished += not killed
    return tally


def main(argv: list[str] | None = None) -> dict[str, Tally]:
    """Run the kills; returns the tallies (and prints them)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--train", type=int, default=24)
    ap.add_argument("--imports", type=int, default=24)
    ap.add_argument("--executes", type=int, default=12)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    out: dict[str, Tally] = {}
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        reference = work / "reference.db"
        run([*TRAIN, "--db", str(reference)], env)
        log = work / "reference.jsonl"
        run(["experience", "export", "--db", str(reference), "--out", str(log)], env)
        t0 = time.monotonic()
        if args.train:
            out["train"] = kill_train(work, args.train, rng, env, reference)
        if args.imports:
            out["import"] = kill_import(work, args.imports, rng, env, log, reference)
        if args.executes:
            out["execute"] = kill_execute(work, args.executes, rng, env)
        wall = time.monotonic() - t0
    print(f"{'job':<8} {'kills':>6} {'acknowledged records checked':>29} "
          f"{'integrity checks':>17} {'runs not killed':>16} {'killed after commit':>20}")
    for job, t in out.items():
        print(f"{job:<8} {t.kills:>6} {t.acknowledged:>29,} {t.checks:>17} {t.finished:>16} "
              f"{t.after_commit if job == 'import' else '':>20}")
    print(f"all: {sum(t.kills for t in out.values())} kills, nothing acknowledged lost, "
          f"integrity ok, resumed runs equal to uninterrupted ones ({wall:.0f} s)")
    return out


if __name__ == "__main__":
    main()
