"""A throwaway PostgreSQL server for the tests and benchmarks: initdb on a temporary
directory, pg_ctl start on 127.0.0.1 with a free port, stopped (and removed) at the end.

PostgreSQL refuses to run as root: as root, the server's commands run as the ``postgres``
user (Debian's package makes it) or ``nobody``, through ``runuser``, on a directory that
user owns. The tests' server runs with ``fsync=off``: what they stop is the server (``pg_ctl
stop -m immediate``, a crash of every server process), not the machine, and the operating
system keeps what was written either way.
"""

from __future__ import annotations

import glob
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
import time

USER = "selfassess"


def binaries() -> str | None:
    """The folder of PostgreSQL's server commands (initdb, pg_ctl): on PATH, else the
    newest of Debian's /usr/lib/postgresql/*/bin; None when there are none."""
    found = shutil.which("initdb")
    if found and shutil.which("pg_ctl"):
        return os.path.dirname(found)
    folders = sorted(glob.glob("/usr/lib/postgresql/*/bin"),
                     key=lambda p: int(p.split("/")[-2]) if p.split("/")[-2].isdigit() else 0)
    for folder in reversed(folders):
        if os.path.exists(os.path.join(folder, "initdb")):
            return folder
    return None


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Server:
    """One PostgreSQL server on a temporary directory (see the module's text)."""

    def __init__(self, *, fsync: bool = False) -> None:
        folder = binaries()
        if folder is None:
            raise RuntimeError("no PostgreSQL server commands (initdb, pg_ctl) on PATH or in "
                               "/usr/lib/postgresql/*/bin")
        self.bin = folder
        self.fsync = fsync
        self.root = tempfile.mkdtemp(prefix="selfassess-pg-")
        self.data = os.path.join(self.root, "data")
        self.port = _free_port()
        self.runner: list[str] = []
        if os.geteuid() == 0:
            who = next(u for u in ("postgres", "nobody") if _exists(u))
            entry = pwd.getpwnam(who)
            os.chown(self.root, entry.pw_uid, entry.pw_gid)
            self.runner = ["runuser", "-u", who, "--"]
        self._run("initdb", "-D", self.data, "-U", USER, "--auth=trust", "-E", "UTF8",
                  "--no-sync", "--no-instructions")
        self.start()

    @property
    def url(self) -> str:
        """The URL of its ``postgres`` database."""
        return f"postgresql://{USER}@127.0.0.1:{self.port}/postgres"

    def _run(self, command: str, *args: str) -> str:
        r = subprocess.run([*self.runner, os.path.join(self.bin, command), *args],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise RuntimeError(f"{command} failed ({r.returncode}): {r.stderr or r.stdout}")
        return r.stdout

    def start(self) -> None:
        """Start it (again) and wait until it takes connections."""
        fsync = "on" if self.fsync else "off"
        options = (f"-c listen_addresses=127.0.0.1 -c port={self.port} "
                   f"-c unix_socket_directories={self.root} -c fsync={fsync} "
                   "-c max_connections=60")
        self._run("pg_ctl", "start", "-D", self.data, "-w", "-t", "60", "-s",
                  "-l", os.path.join(self.root, "log"), "-o", options)

    def stop(self, mode: str = "fast") -> None:
        """Stop it: ``fast`` (a clean shutdown) or ``immediate`` (every server process
        ends at once; the next start recovers from the WAL)."""
        self._run("pg_ctl", "stop", "-D", self.data, "-m", mode, "-w", "-t", "60", "-s")

    def running(self) -> bool:
        """Whether it is running."""
        r = subprocess.run([*self.runner, os.path.join(self.bin, "pg_ctl"), "status", "-D",
                            self.data], capture_output=True, text=True, timeout=60)
        return r.returncode == 0

    def database(self, name: str) -> str:
        """A new, empty database ``name`` on it; its URL."""
        import psycopg

        with psycopg.connect(self.url, autocommit=True) as conn:
            conn.execute(f"DROP DATABASE IF EXISTS {name}")  # type: ignore[arg-type]
            conn.execute(f"CREATE DATABASE {name}")  # type: ignore[arg-type]
        return f"postgresql://{USER}@127.0.0.1:{self.port}/{name}"

    def close(self) -> None:
        """Stop it and remove its directory."""
        if self.running():
            self.stop("immediate")
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> Server:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _exists(user: str) -> bool:
    try:
        pwd.getpwnam(user)
    except KeyError:
        return False
    return True


def wait_until_up(url: str, timeout: float = 60.0) -> None:
    """Wait until the server at ``url`` takes connections."""
    import psycopg

    deadline = time.monotonic() + timeout
    while True:
        try:
            psycopg.connect(url, connect_timeout=2).close()
            return
        except psycopg.OperationalError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
