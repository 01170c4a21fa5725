"""A throwaway PostgreSQL cluster for the store tests (standard library only).

The test fixtures and ``.ci/run`` share it::

    URL=$(python3 tests/leaderboard/pg_cluster.py start DIR)   # prints the SQLAlchemy URL
    python3 tests/leaderboard/pg_cluster.py stop DIR

The cluster lives in ``DIR`` (made if missing), listens on a Unix socket in
``DIR`` only (no TCP port to collide with), trusts local connections and
holds one empty database. As root it runs as the ``postgres`` user that
Debian's package creates, since ``initdb`` refuses to run as root.
"""

from __future__ import annotations

import glob
import os
import pwd
import re
import shutil
import subprocess
import sys
from pathlib import Path

DATABASE = "contactbench_test"
SUPERUSER = "contactbench"


def find_bin_dir() -> Path | None:
    """The directory of ``initdb`` and ``pg_ctl`` (newest Debian version first), or ``None``."""

    def version(d: str) -> tuple[int, ...]:
        return tuple(int(x) for x in re.findall(r"\d+", d)) or (0,)

    for d in sorted(glob.glob("/usr/lib/postgresql/*/bin"), key=version, reverse=True):
        if all(os.access(os.path.join(d, b), os.X_OK) for b in ("initdb", "pg_ctl", "createdb")):
            return Path(d)
    initdb = shutil.which("initdb")
    if initdb and shutil.which("pg_ctl") and shutil.which("createdb"):
        return Path(os.path.realpath(initdb)).parent
    return None


def _owner() -> pwd.struct_passwd | None:
    """Who runs the server: this user, or ``postgres`` when this is root."""
    if os.geteuid() != 0:
        return None
    try:
        return pwd.getpwnam("postgres")
    except KeyError:
        raise RuntimeError("running as root, initdb needs an unprivileged user and there is "
                           "no 'postgres' user (install Debian's postgresql package, which "
                           "creates it)") from None


def _run(cmd: list[str], owner: pwd.struct_passwd | None, log: Path | None = None) -> None:
    kw: dict = {}
    if owner is not None:
        kw = {"user": owner.pw_uid, "group": owner.pw_gid, "extra_groups": []}
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                         env={"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "LANG": "C",
                              "LC_ALL": "C"}, cwd="/", **kw)
    if res.returncode != 0:
        tail = log.read_text()[-2000:] if log is not None and log.is_file() else ""
        raise RuntimeError(f"{Path(cmd[0]).name} failed ({res.returncode}): "
                           f"{(res.stderr or res.stdout).strip()[-2000:]}\n{tail}")


def url_of(directory: Path) -> str:
    """The SQLAlchemy URL of the empty database of the cluster in ``directory``."""
    return f"postgresql+psycopg://{SUPERUSER}@/{DATABASE}?host={directory}"


def start(directory: str | Path, bin_dir: Path | None = None) -> str:
    """Create and start a cluster in ``directory``; its database's URL.

    Raises
    ------
    RuntimeError
        No PostgreSQL binaries, no user to run them as, or a step failed
        (with the server log's tail).
    """
    bin_dir = bin_dir or find_bin_dir()
    if bin_dir is None:
        raise RuntimeError("no PostgreSQL server binaries (initdb, pg_ctl) under "
                           "/usr/lib/postgresql/*/bin or on PATH: apt-get install postgresql")
    directory = Path(directory).resolve()
    # A Unix socket path holds at most 107 bytes.
    if len(str(directory / ".s.PGSQL.5432")) > 100:
        raise RuntimeError(f"{directory} is too long a path for the server's socket")
    owner = _owner()
    directory.mkdir(parents=True, exist_ok=True)
    if owner is not None:
        for parent in directory.parents:
            st = parent.stat()
            if st.st_uid != owner.pw_uid and not st.st_mode & 0o001:
                raise RuntimeError(f"the postgres user cannot enter {parent} (mode "
                                   f"{st.st_mode & 0o777:o}); put the cluster in a directory "
                                   "it can reach, e.g. one made by mktemp -d under /tmp")
    if owner is not None:
        os.chown(directory, owner.pw_uid, owner.pw_gid)
    data, log = directory / "data", directory / "server.log"
    _run([str(bin_dir / "initdb"), "-D", str(data), "-U", SUPERUSER, "-A", "trust",
          "-E", "UTF8", "--no-sync"], owner)
    opts = (f"-c listen_addresses='' -c unix_socket_directories='{directory}' "
            "-c max_connections=300")
    _run([str(bin_dir / "pg_ctl"), "-D", str(data), "-l", str(log), "-o", opts, "-w",
          "-t", "60", "start"], owner, log)
    _run([str(bin_dir / "createdb"), "-h", str(directory), "-U", SUPERUSER, DATABASE], owner,
         log)
    return url_of(directory)


def stop(directory: str | Path, bin_dir: Path | None = None, *, remove: bool = True) -> None:
    """Stop the cluster in ``directory`` (if running) and delete it."""
    directory = Path(directory)
    bin_dir = bin_dir or find_bin_dir()
    if bin_dir is not None and (directory / "data" / "postmaster.pid").is_file():
        _run([str(bin_dir / "pg_ctl"), "-D", str(directory / "data"), "-m", "fast", "-w",
              "stop"], _owner())
    if remove:
        shutil.rmtree(directory, ignore_errors=True)


def main(argv: list[str]) -> int:
    if len(argv) != 2 or argv[0] not in ("start", "stop"):
        sys.stderr.write("usage: pg_cluster.py {start|stop} DIR\n")
        return 2
    try:
        if argv[0] == "start":
            print(start(argv[1]))
        else:
            stop(argv[1])
    except RuntimeError as exc:
        sys.stderr.write(f"pg_cluster: {exc}\n")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
