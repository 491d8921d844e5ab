"""A fleet on one PostgreSQL server, under faults: what survives.

    python tests/helpers/fleet.py [--writers 8] [--records 400] [--kills 12] [--stops 3]
                          [--imports 4] [--seed 7]

On a throwaway server (tests/helpers/pgserver.py), ``--writers`` robot processes record at once, a
record a transaction (``Store.add``, as ``execute`` and ``train`` do), each its own records
and, every fifth, one that every robot records alike (the same content: one uid), with the
store's acknowledgement channel (``SELFASSESS_ACK_FD``) on a pipe. ``--imports`` imports of
a file of their own go on beside them (as ``selfassess experience import`` makes one: read
and checked into a spool, then one transaction), and assessments
read all the while: the experience for FetchIt!, the model learned from its statistics,
and ``Store.verify`` (the statistics against a recount of the records, on one snapshot).

The faults, at random moments (seeded: when the robots have acknowledged a fraction drawn
between 5% and 80% of their records): ``--kills`` SIGKILLs of writers and importers (each
started again at once: a robot records its records again from the first, and the store
keeps each once), and ``--stops`` of the server with ``pg_ctl stop -m immediate`` (every
server process ends at once, nothing is checkpointed), started again after a pause; the
writers and readers wait for it and go on.

Checked: after every stop and at the end, every acknowledged record is there and no uid is
stored twice; an import whose process said it finished left all of its records, a killed
one all or none; every snapshot the readers took had statistics equal to its records; and,
once every writer has been run to its end, the store holds exactly the records of the fleet.
``tests/test_fleet.py`` runs a small share in CI; docs/guides/scale.md has the figures of a run by
hand.
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import pgserver  # noqa: E402

# A robot: its records, one transaction each, as execute and train record them.
ROBOT = """
import sys
from selfassess.assess.experience.observation import read_jsonl
from selfassess.assess.experience.databases import open_store
from selfassess.domains.identity import DomainTag
with open_store(sys.argv[1], domain=DomainTag(sys.argv[3], sys.argv[4])) as store:
    for o in read_jsonl(sys.argv[2], None):
        store.add(o)
"""
# An import, as `selfassess experience import` makes it (a spool, then one transaction),
# without reading the domain's files first.
IMPORT = """
import sys
from selfassess.assess.experience.records import read_experience
from selfassess.assess.experience.databases import open_store
from selfassess.assess.experience.store import spool_records
from selfassess.domains.identity import DomainTag
tag = DomainTag(sys.argv[3], sys.argv[4])
with spool_records(read_experience(sys.argv[2], "jsonl", None, recorded_for=tag), tag,
                   sys.argv[1]) as spool, open_store(sys.argv[1], domain=tag) as store:
    store.import_spool(spool)
"""


def write_records(path: Path, observations: list[Any], domain: Any) -> list[str]:
    """Write records (without uids, as a robot's log leaves them) to ``path``; their uids
    once recorded for ``domain``."""
    from selfassess.assess.experience.observation import write_jsonl
    from selfassess.assess.experience.store import stamp

    write_jsonl(observations, str(path))
    return [stamp(o, domain).uid for o in observations]


def robot_log(robot: int, n: int, robots: int, obs: Any) -> list[Any]:
    """Robot ``robot``'s records, in the order it records them: ``n`` of its own and,
    every fifth, one that every robot records alike."""
    from dataclasses import replace

    mine = [replace(obs[(robot * n + i) % len(obs)], source=f"robot{robot}",
                    episode=f"robot{robot}-{i // 10}", uid="", domain=None) for i in range(n)]
    shared = [replace(obs[(robots * n + i) % len(obs)], source="shared",
                      episode=f"shared-{i}", uid="", domain=None)
              for i in range((n + 4) // 5)]
    return [r for i, o in enumerate(mine) for r in ([o, shared[i // 5]] if i % 5 == 0 else [o])]


def import_log(k: int, n: int, obs: Any) -> list[Any]:
    """Import ``k``'s records."""
    from dataclasses import replace

    return [replace(o, source=f"import{k}", episode=f"import{k}-{i // 10}", uid="",
                    domain=None) for i, o in enumerate(obs[:n])]


@dataclass
class Job:
    """A writer process: a robot, or an import."""

    name: str
    args: list[str]
    proc: subprocess.Popen[bytes] | None = None
    pipe: int = -1
    buf: bytes = b""
    acked: set[str] = field(default_factory=set)
    done: bool = False

    def start(self, env: dict[str, str]) -> None:
        r, w = os.pipe()
        self.proc = subprocess.Popen(self.args, env={**env, "SELFASSESS_ACK_FD": str(w)},
                                     pass_fds=(w,), stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE)
        os.close(w)
        self.pipe, self.buf = r, b""

    def drain(self) -> bool:
        """Read what it acknowledged; False once it has closed its end."""
        chunk = os.read(self.pipe, 65536)
        if not chunk:
            return False
        self.buf += chunk
        *lines, self.buf = self.buf.split(b"\n")
        self.acked |= {line.decode() for line in lines}
        return True

    def end(self) -> int:
        """Wait for it; its exit status."""
        assert self.proc is not None
        while self.pipe >= 0 and self.drain():
            pass
        if self.pipe >= 0:
            os.close(self.pipe)
            self.pipe = -1
        return self.proc.wait()


@dataclass
class Tally:
    """What a fleet run came to."""

    writers: int = 0
    kills: int = 0
    stops: int = 0
    acknowledged: int = 0
    stored: int = 0
    reads: int = 0
    imports_killed_before_commit: int = 0
    imports_killed_after_commit: int = 0
    checks: int = 0
    seconds: float = 0.0


def stored_uids(url: str) -> list[str]:
    import psycopg

    with psycopg.connect(url) as conn:
        return [r[0] for r in conn.execute("SELECT uid FROM observations")]


def check(url: str, acked: set[str], imports: list[list[str]], tally: Tally) -> set[str]:
    """Every acknowledged record present, none stored twice, every import all or none."""
    uids = stored_uids(url)
    assert len(uids) == len(set(uids)), "an observation was stored twice"
    stored = set(uids)
    lost = acked - stored
    assert not lost, f"{len(lost)} acknowledged record(s) lost, e.g. {sorted(lost)[:3]}"
    for records in imports:
        there = len(stored.intersection(records))
        assert there in (0, len(records)), f"an import left {there} of {len(records)}"
    tally.checks += 1
    return stored


class Readers(threading.Thread):
    """Assessments reading while the fleet writes: the experience for FetchIt!, the model
    learned from its statistics, and the statistics against a recount, on one snapshot."""

    def __init__(self, url: str, domain: Any, objects: Any) -> None:
        super().__init__(daemon=True)
        self.url = url
        self.domain = domain
        self.objects = objects
        self.stop = threading.Event()
        self.reads = 0
        self.failure: BaseException | None = None

    def run(self) -> None:
        from selfassess.assess.experience.databases import open_store
        from selfassess.assess.experience.loading import load_experience
        from selfassess.assess.model.learned import LearnedModel

        seen = 0
        try:
            while not self.stop.is_set():
                exp = load_experience(self.url, self.domain)
                model = LearnedModel(self.domain, exp.statistics, self.objects)
                assert exp.statistics.count >= seen, "the statistics went back"
                assert model.used == exp.statistics.count
                seen = exp.statistics.count
                with open_store(self.url, create=False) as store:
                    checked = store.verify()
                assert checked.ok, checked.differences[:3]
                self.reads += 1
        except BaseException as exc:
            self.failure = exc


def main(argv: list[str] | None = None) -> Tally:
    """Run the fleet; returns the tally (and prints it)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--writers", type=int, default=8)
    ap.add_argument("--records", type=int, default=400, help="a robot's own records")
    ap.add_argument("--kills", type=int, default=12)
    ap.add_argument("--stops", type=int, default=3)
    ap.add_argument("--imports", type=int, default=4)
    ap.add_argument("--import-records", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    tally = Tally(writers=args.writers)
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    t0 = time.monotonic()
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem
    from selfassess.domains.identity import domain_tag

    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    tag = domain_tag(domain)
    with tempfile.TemporaryDirectory() as tmp, pgserver.Server() as server:
        url = server.database("fleet")
        from selfassess.assess.experience.databases import open_store
        from selfassess.assess.experience.loading import embedded

        open_store(url).close()  # the tables, before the rush
        obs = embedded("standin").observations
        robots, expected = [], set()
        for r in range(args.writers):
            path = Path(tmp) / f"robot{r}.jsonl"
            expected |= set(write_records(path, robot_log(r, args.records, args.writers, obs),
                                          tag))
            robots.append(Job(f"robot{r}", [sys.executable, "-c", ROBOT, url, str(path),
                                            tag.name, tag.fingerprint]))
        imports: list[tuple[Job, list[str]]] = []
        for k in range(args.imports):
            path = Path(tmp) / f"import{k}.jsonl"
            uids = write_records(path, import_log(k, args.import_records, obs), tag)
            imports.append((Job(f"import{k}", [sys.executable, "-c", IMPORT, url, str(path),
                                                tag.name, tag.fingerprint]), uids))
        jobs = robots + [j for j, _ in imports]
        files = [uids for _, uids in imports]
        readers = Readers(url, domain, problem.objects)
        readers.start()
        # The faults' moments: once the robots have acknowledged a fraction (drawn) of
        # their records, so that every fault lands while they write.
        faults = sorted([(float(rng.uniform(0.05, 0.8)), "kill") for _ in range(args.kills)]
                        + [(float(rng.uniform(0.05, 0.8)), "stop") for _ in range(args.stops)])
        for job in robots:
            job.start(env)
        pending_imports = list(imports)
        import_at = sorted(float(rng.uniform(0.0, 0.5)) for _ in imports)
        finished: dict[str, int] = {}
        acked: set[str] = set()
        while True:
            # How far the robots are: their records acknowledged, once each.
            now = len(acked.union(*(j.acked for j in robots))) / len(expected)
            while pending_imports and import_at and now >= import_at[0]:
                import_at.pop(0)
                job, _ = pending_imports.pop(0)
                job.start(env)
            while faults and now >= faults[0][0]:
                _, what = faults.pop(0)
                if what == "stop":
                    server.stop("immediate")
                    tally.stops += 1
                    time.sleep(float(rng.uniform(0.2, 1.5)))
                    server.start()
                    check(url, acked | {u for j in jobs for u in j.acked}, files, tally)
                    continue
                alive = [j for j in jobs if j.proc is not None and j.proc.poll() is None]
                if alive:
                    victim = alive[int(rng.integers(len(alive)))]
                    time.sleep(float(rng.uniform(0, 0.05)))
                    assert victim.proc is not None
                    victim.proc.send_signal(signal.SIGKILL)
                    victim.end()
                    tally.kills += 1
                    acked |= victim.acked
                    stored = check(url, acked, files, tally)
                    if victim.name.startswith("import"):
                        records = next(u for j, u in imports if j is victim)
                        after = stored.issuperset(records)
                        tally.imports_killed_after_commit += after
                        tally.imports_killed_before_commit += not after
                    victim.start(env)  # at once again: it resumes by recording again
            running = [j for j in jobs if j.proc is not None and j.pipe >= 0]
            if not running and not pending_imports:
                break
            ready, _, _ = select.select([j.pipe for j in running], [], [], 0.05)
            for job in running:
                if job.pipe in ready and not job.drain():
                    code = job.end()
                    if code != 0:
                        assert job.proc is not None and job.proc.stderr is not None
                        raise AssertionError(f"{job.name} failed ({code}): "
                                             f"{job.proc.stderr.read().decode()[-2000:]}")
                    finished[job.name] = code
                    acked |= job.acked
        readers.stop.set()
        readers.join(timeout=300)
        if readers.failure is not None:
            raise readers.failure
        tally.reads = readers.reads
        stored = check(url, acked, files, tally)
        for job, uids in imports:
            assert set(uids) <= stored, f"{job.name} said it finished but lacks records"
        expected |= {u for _, uids in imports for u in uids}
        # Every process ran to its end: the store holds the fleet's records, once each.
        assert stored == expected, (f"{len(expected - stored)} record(s) missing, "
                                    f"{len(stored - expected)} not the fleet's")
        from selfassess.assess.experience.databases import open_store

        with open_store(url, create=False) as store:
            checked = store.verify()
        assert checked.ok and checked.records == len(expected), checked.differences[:3]
        tally.acknowledged = len(acked)
        tally.stored = len(stored)
    tally.seconds = time.monotonic() - t0
    print(json.dumps(tally.__dict__))
    print(f"fleet: {tally.writers} writers, {tally.kills} kills, {tally.stops} immediate "
          f"stops of the server; {tally.acknowledged:,} acknowledged records all present, "
          f"{tally.stored:,} stored once each (the fleet's exactly), {tally.reads} snapshots "
          f"read with statistics equal to a recount, {tally.checks} checks "
          f"({tally.seconds:.0f} s)")
    return tally


if __name__ == "__main__":
    main()
