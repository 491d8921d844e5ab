"""The experience store at scale: importing 10^6 records and assessing from them, and
PostgreSQL against SQLite as writers commit.

    python bench/bench_store.py [--records 1000000] [--keep DIR] [--skip-throughput]
    python bench/bench_store.py throughput [--one 300] [--batches 20]
    python bench/bench_store.py generate N OUT.jsonl.gz

Generates arena-like records (whole episodes of the shipped Drake training, resampled: new
episode names, eight robots as sources, times that run on, each duration the recorded one
times log-normal noise of 5%, so no two are equal), then measures, as whole commands from
the shell under GNU ``time`` (wall seconds and peak RSS):

1. ``selfassess experience import`` of them into a new SQLite database;
2. ``selfassess assess "fetch(robot, largegear, caddy)"`` from that database, beside the same
   command from the embedded default (4,643 observations): the ratio is what the size of the
   store costs an assessment;
3. ``selfassess experience summary --verify`` (the recount of the statistics);
4. in-process, the component figure of 2: reading the store's statistics and learning the
   model from them.

The targets (an import of 10^6 records in at most 60 s and 500 MB, an assessment in at most
2 s) are printed beside the figures.

``throughput``: records per second committed into an SQLite file and into a PostgreSQL
database (a throwaway server, tests/helpers/pgserver.py, with ``fsync=on``: both stores make every
commit durable before it returns), one by one (``Store.add``, as a robot records) and in
batches of 500 (``Store.add_many``), by 1 and by 8 writer processes at once, each its own
records; the time is from the first writer's first commit to the last writer's last. The
ratio PostgreSQL / SQLite is printed beside each pair. docs/guides/scale.md has the tables.
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from typing import Any

import numpy as np

CLI = [sys.executable, "-c", "from selfassess.cli.main import main; main()"]
TASK = "fetch(robot, largegear, caddy)"


def generate(n: int, out: str, seed: int = 2026) -> int:
    """Write ``n`` arena-like records to ``out`` (JSON Lines, gzipped when it ends .gz)."""
    from selfassess.assess.experience.loading import embedded

    rng = np.random.default_rng(seed)
    episodes: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for obs in embedded("default").observations:
        episodes[obs.episode or ""].append(obs.to_json())
    names = sorted(episodes)
    written, k, clock = 0, 0, 0.0
    with (gzip.open(out, "wt", encoding="utf-8", compresslevel=1) if out.endswith(".gz")
          else open(out, "w", encoding="utf-8")) as f:
        while written < n:
            robot = f"robot{k % 8 + 1}"
            for rec in episodes[names[int(rng.integers(len(names)))]]:
                if written == n:
                    break
                d = float(rec["duration"]) * float(rng.lognormal(0.0, 0.05))
                clock += d
                row = dict(rec, duration=d, source=robot, episode=f"bench-{robot}-{k:07d}",
                           time=f"2026-01-01T00:00:00Z+{clock:.3f}s")
                del row["uid"]  # the content's hash, as a robot's log would leave it
                f.write(json.dumps(row) + "\n")
                written += 1
            k += 1
    return written


def timed(args: list[str], env: dict[str, str] | None = None
          ) -> tuple[float, float, float, str]:
    """Wall seconds, CPU seconds (user and system) and peak RSS (MB) of the CLI run with
    ``args`` (GNU time), and its output; a failure stops the bench."""
    r = subprocess.run(["/usr/bin/time", "-v", *CLI, *args], capture_output=True, text=True,
                       env=env, timeout=3600)
    if r.returncode != 0:
        sys.exit(f"{' '.join(args)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    wall = re.search(r"Elapsed \(wall clock\) time.*: (?:(\d+):)?(\d+):([\d.]+)", r.stderr)
    rss = re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr)
    cpu = sum(float(x) for x in re.findall(r"(?:User|System) time \(seconds\): ([\d.]+)",
                                           r.stderr))
    assert wall and rss, r.stderr
    h, m, s = wall.groups()
    return (int(h or 0) * 3600 + int(m) * 60 + float(s), cpu, int(rss.group(1)) / 1024,
            r.stdout)


def component(db: str) -> tuple[float, float]:
    """In-process: seconds to load the store's experience for FetchIt!, and to learn the
    model from it (the part of an assessment the store's size decides)."""
    from selfassess.assess.experience.loading import load_experience
    from selfassess.assess.model.learned import LearnedModel
    from selfassess.domains import bundled_domain_dir, load_domain, load_problem

    domain = load_domain(bundled_domain_dir())
    problem = load_problem(domain, domain.default_problem or "")
    t0 = time.perf_counter()
    exp = load_experience(db, domain)
    t1 = time.perf_counter()
    LearnedModel(domain, exp.statistics, problem.objects)
    return t1 - t0, time.perf_counter() - t1


WRITER = """
import sys, time
from dataclasses import replace
from selfassess.assess.experience.loading import embedded
from selfassess.assess.experience.databases import open_store
db, who, n, batch = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
obs = embedded("standin").observations
mine = [replace(obs[i % len(obs)], source=f"writer{who}", episode=f"w{who}-{i}", uid="")
        for i in range(n)]
with open_store(db) as store:
    start = time.time()
    if batch == 1:
        for o in mine:
            store.add(o)
    else:
        for k in range(0, n, batch):
            store.add_many(mine[k:k + batch])
    print(start, time.time())
"""


def committed(db: str, writers: int, n: int, batch: int) -> float:
    """Records per second that ``writers`` processes commit into ``db``, ``n`` each, in
    transactions of ``batch``."""
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    procs = [subprocess.Popen([sys.executable, "-c", WRITER, db, str(w), str(n), str(batch)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env) for w in range(writers)]
    spans = []
    for p in procs:
        out, err = p.communicate(timeout=3600)
        if p.returncode != 0:
            sys.exit(f"a writer failed:\n{err[-2000:]}")
        spans.append(tuple(map(float, out.split())))
    return writers * n / (max(e for _, e in spans) - min(s for s, _ in spans))


def throughput(one: int, batches: int) -> None:
    """The table of records per second, SQLite and PostgreSQL side by side."""
    here = os.path.dirname(os.path.abspath(__file__))
    sys.path.insert(0, os.path.join(here, "..", "tests", "helpers"))
    import pgserver

    from selfassess.assess.experience.databases import open_store

    rows = []
    with tempfile.TemporaryDirectory() as tmp, pgserver.Server(fsync=True) as server:
        k = 0
        for writers in (1, 8):
            for batch, n in ((1, one), (500, 500 * batches)):
                k += 1
                sqlite = os.path.join(tmp, f"t{k}.db")
                url = server.database(f"t{k}")
                for db in (sqlite, url):
                    open_store(db).close()  # the tables, before the clock
                a = committed(sqlite, writers, n, batch)
                b = committed(url, writers, n, batch)
                rows.append((writers, batch, n, a, b))
                print(rows[-1], flush=True)
    print()
    print("| writers | records a commit | records a writer | SQLite (records/s) | "
          "PostgreSQL (records/s) | PostgreSQL / SQLite |")
    print("|---:|---:|---:|---:|---:|---:|")
    for writers, batch, n, a, b in rows:
        print(f"| {writers} | {batch} | {n:,} | {a:,.0f} | {b:,.0f} | {b / a:.2f} |")


def main() -> None:
    if sys.argv[1:2] == ["generate"]:
        print(generate(int(sys.argv[2]), sys.argv[3]), "records written")
        return
    if sys.argv[1:2] == ["throughput"]:
        tp = argparse.ArgumentParser(prog="bench_store.py throughput")
        tp.add_argument("--one", type=int, default=300, help="records a writer, one by one")
        tp.add_argument("--batches", type=int, default=20, help="batches of 500 a writer")
        targs = tp.parse_args(sys.argv[2:])
        throughput(targs.one, targs.batches)
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--records", type=int, default=1_000_000)
    ap.add_argument("--keep", help="keep the records and database in this folder")
    ap.add_argument("--no-verify", action="store_true", help="skip summary --verify")
    ap.add_argument("--skip-throughput", action="store_true",
                    help="skip PostgreSQL against SQLite (the throughput subcommand)")
    args = ap.parse_args()
    work = args.keep or tempfile.mkdtemp(prefix="bench-store-")
    os.makedirs(work, exist_ok=True)
    log = os.path.join(work, f"records-{args.records}.jsonl.gz")
    db = os.path.join(work, f"store-{args.records}.db")
    if not os.path.exists(log):
        t0 = time.perf_counter()
        generate(args.records, log)
        print(f"generated {args.records:,} records in {time.perf_counter() - t0:.1f} s "
              f"({os.path.getsize(log) / 2**20:.0f} MB gzipped): {log}", flush=True)
    for extra in ("", "-wal", "-shm"):
        if os.path.exists(db + extra):
            os.unlink(db + extra)
    env = {k: v for k, v in os.environ.items() if k != "SELFASSESS_DB"}
    rows: list[tuple[str, float, float, float, str]] = []
    wall, cpu, rss, _ = timed(["experience", "import", log, "--db", db], env)
    rows.append((f"import {args.records:,} records", wall, cpu, rss, "≤ 60 s, ≤ 500 MB"))
    print(rows[-1], flush=True)
    base, base_cpu, base_rss, _ = timed(["assess", TASK, "--db", "default"], env)
    rows.append(("assess from the embedded default (4,643)", base, base_cpu, base_rss, ""))
    wall, cpu, rss, _ = timed(["assess", TASK, "--db", db], env)
    rows.append((f"assess from the store ({args.records:,})", wall, cpu, rss,
                 f"≤ 2 s; {wall / base:.2f}× the default's wall, {cpu / base_cpu:.2f}× its CPU"))
    if not args.no_verify:
        wall, cpu, rss, out = timed(["experience", "summary", "--db", db, "--verify"], env)
        rows.append(("experience summary --verify", wall, cpu, rss,
                     out.strip().splitlines()[-1]))
    load, learn = component(db)
    print()
    print(f"| command ({args.records:,} records) | wall (s) | CPU (s) | peak RSS (MB) | "
          "target |")
    print("|---|---:|---:|---:|---|")
    for name, w, c, r, note in rows:
        print(f"| {name} | {w:.2f} | {c:.2f} | {r:.0f} | {note} |")
    print(f"\nin-process: load the experience {load:.3f} s, learn the model {learn:.3f} s")
    if not args.keep:
        for extra in ("", "-wal", "-shm"):
            if os.path.exists(db + extra):
                os.unlink(db + extra)
    if not args.skip_throughput:
        print()
        throughput(300, 20)


if __name__ == "__main__":
    main()
