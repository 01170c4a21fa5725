"""Verified scoring: evaluate an untrusted policy package on the hidden seeds.

Three processes, so that untrusted code can neither take the server down
nor touch the episode outcomes:

- the *caller* (the server's job thread, or ``contactbench leaderboard
  verify --db``) owns the database and the secret;
- the *worker* (trusted, :func:`run_worker`; ``python -m
  contactbench.leaderboard.verify worker``) runs the environments and the
  scoring, so the server never spends its own process (and GIL) on
  simulation. The caller hands it the job, secret included, on stdin; its
  environment has no secret or database URL, and it dies with its caller;
- the *policy sandbox* (untrusted, :func:`_child_main`) imports the package
  and answers ``reset`` / ``act`` requests over a pipe.

The policy sandbox, by default (``SandboxLimits(isolation="bwrap")``), is a
bubblewrap container: new user, pid, ipc, uts, cgroup and network
namespaces (no network at all), the uid ``nobody``, no capabilities, and a
file system of only the read-only Python environment (``/usr``, the
interpreter's prefixes and site-packages, the contactbench package), the
package read-only at ``/policy``, a size-limited scratch tmpfs at ``/tmp``
and a read-only ``/dev``. The database, the secret, the server's files and
the other uploads are not there, and ``/proc`` shows the sandbox's own
processes only. It dies with the worker, and everything in it with it.
Where bubblewrap cannot run (:func:`sandbox_problem`), verification refuses
to start (:class:`SandboxUnavailable`) unless the operator chose
``isolation="none"`` (``--allow-unsandboxed``): the limits below, without
the file system and network isolation.

In both modes the policy process runs under ``RLIMIT_AS`` (memory),
``RLIMIT_CPU``, ``RLIMIT_FSIZE`` and no core dumps, in a fresh session (so a
timeout kills everything it spawned), with a scrubbed environment (no
secret), and, on x86-64 and arm64 Linux, a seccomp filter that lets it
start threads but no processes (so no fork bomb). The worker enforces a
per-call and a total wall-clock limit, never unpickles what the sandbox
sends (JSON only, at most :data:`MAX_REPLY_BYTES`), and checks every
action (the env's dimension, finite, at most :data:`MAX_ABS_ACTION`).

A policy that crashes, hangs, exceeds its memory, attacks its sandbox or
returns garbage ends its verification as a :class:`VerifyOutcome` with a
``failure`` reason, which the store records as a failed evaluation;
nothing is raised.
"""

from __future__ import annotations

import functools
import json
import math
import os
import pickle
import select
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

_HEADER = struct.Struct(">I")
#: The most a sandbox reply may hold; an action is ~100 bytes of JSON.
MAX_REPLY_BYTES = 1 << 16
#: The largest action value accepted. The env clips to [-1, 1]; anything
#: beyond this is no policy's honest output.
MAX_ABS_ACTION = 1e6
#: Isolation modes of the policy process: a bubblewrap sandbox, or limits only.
ISOLATIONS = ("bwrap", "none")
#: Where the package and the scratch space appear inside the bubblewrap sandbox.
SANDBOX_PACKAGE = "/policy"
SANDBOX_SCRATCH = "/tmp"
#: The sandbox's uid and gid: nobody.
SANDBOX_ID = "65534"


@dataclass(frozen=True)
class SandboxLimits:
    """Resource limits of one verification.

    Attributes
    ----------
    memory_mb
        ``RLIMIT_AS`` of the policy process (address space, MiB). Python,
        numpy and the contactbench imports take about 0.4 GiB of it; torch
        about 1.5 GiB more.
    load_timeout_s
        Wall-clock limit for importing and constructing the policy.
    step_timeout_s
        Wall-clock limit of one ``reset()`` or ``act()`` call.
    total_timeout_s
        Wall-clock limit of the whole verification (``None``: the
        protocol's ``verify_time_limit_s``).
    file_size_mb
        ``RLIMIT_FSIZE``: the largest file the policy process may write.
    isolation
        ``"bwrap"`` (default): the bubblewrap sandbox (see the module
        docstring); verification refuses to run where it cannot.
        ``"none"``: the limits only, for trusted packages or an operator's
        explicit ``--allow-unsandboxed``.
    scratch_mb
        Size of the sandbox's scratch ``/tmp`` (``"bwrap"`` only).
    wrapper
        Command prefix for the policy process (or its sandbox), e.g.
        ``("nice", "-n", "10")``.
    """

    memory_mb: int = 4096
    load_timeout_s: float = 120.0
    step_timeout_s: float = 10.0
    total_timeout_s: float | None = None
    file_size_mb: int = 64
    isolation: str = "bwrap"
    scratch_mb: int = 64
    wrapper: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.memory_mb < 256:
            raise ValueError(f"memory_mb must be >= 256 (the interpreter alone needs that); "
                             f"got {self.memory_mb}")
        for name in ("load_timeout_s", "step_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        if self.isolation not in ISOLATIONS:
            raise ValueError(f"isolation must be one of {ISOLATIONS}; got {self.isolation!r}")
        if self.scratch_mb < 1 or self.file_size_mb < 1:
            raise ValueError("scratch_mb and file_size_mb must be >= 1")
        object.__setattr__(self, "wrapper", tuple(self.wrapper))


@dataclass(frozen=True)
class VerifyOutcome:
    """The result of one verification.

    Attributes
    ----------
    docs
        One results document per protocol condition (empty on failure).
    failure
        Why the evaluation failed, or ``None``.
    policy_name
        The name the package gave its policy (untrusted text; escape it).
    wall_s
        Wall-clock seconds, policy start-up included.
    episodes
        Episodes completed.
    """

    docs: tuple[dict[str, Any], ...] = ()
    failure: str | None = None
    policy_name: str | None = None
    wall_s: float = 0.0
    episodes: int = 0

    def to_json(self) -> dict[str, Any]:
        return {"docs": list(self.docs), "failure": self.failure,
                "policy_name": self.policy_name, "wall_s": self.wall_s,
                "episodes": self.episodes}

    @classmethod
    def from_json(cls, raw: Mapping[str, Any]) -> VerifyOutcome:
        return cls(tuple(raw.get("docs", ())), raw.get("failure"), raw.get("policy_name"),
                   float(raw.get("wall_s", 0.0)), int(raw.get("episodes", 0)))


class PolicyFailure(RuntimeError):
    """The sandboxed policy crashed, hung, ran out of memory or misbehaved."""


class SandboxUnavailable(RuntimeError):
    """bubblewrap cannot run here, and unsandboxed verification was not chosen."""


# -- framing ------------------------------------------------------------------------------


def _write_frame(fd: int, payload: bytes) -> None:
    data = _HEADER.pack(len(payload)) + payload
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _read_exact(fd: int, n: int, deadline: float | None) -> bytes | None:
    """``n`` bytes from ``fd``; ``None`` on EOF; ``TimeoutError`` past ``deadline``."""
    chunks, got = [], 0
    while got < n:
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError
            ready, _, _ = select.select([fd], [], [], left)
            if not ready:
                raise TimeoutError
        chunk = os.read(fd, n - got)
        if not chunk:
            return None
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def _read_frame(fd: int, deadline: float | None, limit: int | None) -> bytes | None:
    head = _read_exact(fd, _HEADER.size, deadline)
    if head is None:
        return None
    (n,) = _HEADER.unpack(head)
    if limit is not None and n > limit:
        raise PolicyFailure(f"policy process sent a {n}-byte message (limit {limit})")
    return _read_exact(fd, n, deadline)


# -- the untrusted side -------------------------------------------------------------------

# Classic BPF, as seccomp runs it: opcodes and the offsets in struct seccomp_data.
_BPF_LD_ABS, _BPF_JEQ, _BPF_JGE, _BPF_JSET, _BPF_RET = 0x20, 0x15, 0x35, 0x45, 0x06
_SECCOMP_ALLOW, _SECCOMP_ERRNO = 0x7FFF0000, 0x00050000
_CLONE_THREAD = 0x00010000
# AUDIT_ARCH value, syscall numbers (clone, clone3, fork/vfork) and whether the x32
# ABI (numbers from 0x40000000) must be shut, per machine.
_SECCOMP_ARCHES = {
    "x86_64": (0xC000003E, 56, 435, (57, 58), True),
    "aarch64": (0xC00000B7, 220, 435, (), False),
}


def no_process_filter(machine: str) -> list[tuple[int, int, int, int]] | None:
    """The seccomp program that allows threads but no new processes, or ``None``.

    ``clone`` without ``CLONE_THREAD`` and ``fork`` / ``vfork`` fail with
    ``EAGAIN``, ``clone3`` with ``ENOSYS`` (its flags are out of a filter's
    reach; libc then falls back to ``clone``), and system calls of any
    other ABI (32-bit, x32) with ``EPERM``. ``None`` for an unsupported
    machine.
    """
    if machine not in _SECCOMP_ARCHES:
        return None
    arch, clone, clone3, forks, x32 = _SECCOMP_ARCHES[machine]
    code: list[list] = []
    labels: dict[str, int] = {}

    def emit(op: int, k: int, jt: str | None = None, jf: str | None = None) -> None:
        code.append([op, jt, jf, k])

    emit(_BPF_LD_ABS, 4)                                   # seccomp_data.arch
    emit(_BPF_JEQ, arch, None, "eperm")
    emit(_BPF_LD_ABS, 0)                                   # seccomp_data.nr
    if x32:
        emit(_BPF_JGE, 0x40000000, "eperm", None)
    emit(_BPF_JEQ, clone, "clone", None)
    emit(_BPF_JEQ, clone3, "enosys", None)
    for nr in forks:
        emit(_BPF_JEQ, nr, "eagain", None)
    emit(_BPF_RET, _SECCOMP_ALLOW)
    labels["clone"] = len(code)
    emit(_BPF_LD_ABS, 16)                                  # low half of args[0], the flags
    emit(_BPF_JSET, _CLONE_THREAD, "allow", "eagain")
    for name, ret in (("allow", _SECCOMP_ALLOW), ("eagain", _SECCOMP_ERRNO | 11),
                      ("enosys", _SECCOMP_ERRNO | 38), ("eperm", _SECCOMP_ERRNO | 1)):
        labels[name] = len(code)
        emit(_BPF_RET, ret)
    return [(op, 0 if jt is None else labels[jt] - i - 1, 0 if jf is None else labels[jf] - i - 1,
             k) for i, (op, jt, jf, k) in enumerate(code)]


def _forbid_new_processes() -> bool:
    """Install :func:`no_process_filter` on this process for good; whether it could."""
    import ctypes
    import platform

    program = no_process_filter(platform.machine())
    if program is None or not sys.platform.startswith("linux"):
        return False

    class SockFilter(ctypes.Structure):
        _fields_ = [("code", ctypes.c_ushort), ("jt", ctypes.c_ubyte), ("jf", ctypes.c_ubyte),
                    ("k", ctypes.c_uint32)]

    class SockFprog(ctypes.Structure):
        _fields_ = [("len", ctypes.c_ushort), ("filter", ctypes.POINTER(SockFilter))]

    insns = (SockFilter * len(program))(*[SockFilter(*i) for i in program])
    prog = SockFprog(len(program), insns)
    libc = ctypes.CDLL(None, use_errno=True)
    ulong = ctypes.c_ulong
    # PR_SET_NO_NEW_PRIVS (38) lets an unprivileged process install a filter;
    # PR_SET_SECCOMP (22), SECCOMP_MODE_FILTER (2).
    if libc.prctl(38, ulong(1), ulong(0), ulong(0), ulong(0)) != 0:
        return False
    return libc.prctl(22, ulong(2), ctypes.cast(ctypes.pointer(prog), ctypes.c_void_p),
                      ulong(0), ulong(0)) == 0


def _die_with_parent() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (PR_SET_PDEATHSIG)."""
    if not sys.platform.startswith("linux"):
        return
    import ctypes

    try:
        ctypes.CDLL(None).prctl(1, ctypes.c_ulong(signal.SIGKILL), ctypes.c_ulong(0),
                                ctypes.c_ulong(0), ctypes.c_ulong(0))
    except (OSError, AttributeError):
        pass


def _child_main(argv: Sequence[str]) -> int:
    """The policy sandbox: ``child IN_FD OUT_FD PACKAGE_DIR MEMORY_MB CPU_S FSIZE_MB``."""
    import resource

    in_fd, out_fd = int(argv[0]), int(argv[1])
    package, memory_mb, cpu_s, fsize_mb = Path(argv[2]), int(argv[3]), int(argv[4]), int(argv[5])
    _die_with_parent()
    # Limits first, before a line of the package runs.
    mem = memory_mb * 1024 * 1024
    resource.setrlimit(resource.RLIMIT_AS, (mem, mem))
    resource.setrlimit(resource.RLIMIT_CPU, (cpu_s, cpu_s + 5))
    resource.setrlimit(resource.RLIMIT_FSIZE, (fsize_mb << 20, fsize_mb << 20))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

    def reply(obj: Mapping[str, Any]) -> None:
        _write_frame(out_fd, json.dumps(obj).encode())

    try:
        from contactbench.policies.base import load_policy

        # The trusted imports are done; from here on no new processes.
        no_fork = _forbid_new_processes()
        # 'module:function' entry points may name modules inside the package.
        sys.path.insert(0, str(package))
        policy = load_policy(package)
        reply({"hello": {"name": str(getattr(policy, "name", package.name))[:200],
                         "obs_features": str(getattr(policy, "obs_features", "")),
                         "action_mode": str(getattr(policy, "action_mode", "")),
                         "no_fork": no_fork}})
        while True:
            frame = _read_frame(in_fd, None, None)
            if frame is None:
                return 0
            msg = pickle.loads(frame)  # from the trusted worker
            if msg[0] == "reset":
                policy.reset()
                reply({"ok": True})
            elif msg[0] == "act":
                action = np.asarray(policy.act(msg[1]), dtype=np.float64).reshape(-1)
                reply({"action": [float(a) for a in action[:64]], "size": int(action.size)})
            else:
                return 0
    except MemoryError:
        # Free what we can first: the reply itself needs a little memory.
        policy = None
        reply({"error": f"MemoryError: exceeded the memory limit of {memory_mb} MiB"})
        return 3
    except BaseException as exc:  # the policy's bug, reported, never re-raised
        traceback.print_exc()
        try:
            reply({"error": f"{type(exc).__name__}: {exc}"[:2000]})
        except OSError:
            pass
        return 1


# -- the trusted side ---------------------------------------------------------------------


def _child_env(home: str) -> dict[str, str]:
    """A scrubbed environment: nothing of the server's (no secret, no DB URL)."""
    import contactbench

    root = str(Path(contactbench.__file__).resolve().parent.parent)
    return {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "HOME": home, "TMPDIR": home,
            "LANG": "C.UTF-8", "PYTHONPATH": root, "PYTHONDONTWRITEBYTECODE": "1",
            "PYTHONNOUSERSITE": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1", "MPLBACKEND": "Agg"}


def _is_sensitive(name: str) -> bool:
    """Environment variables the worker does without: the server's secret, URLs, credentials."""
    upper = name.upper()
    return upper.startswith(("CONTACTBENCH_", "PG", "DATABASE")) or \
        any(w in upper for w in ("SECRET", "PASSWORD", "PASSWD", "TOKEN", "CREDENTIAL",
                                 "_KEY"))


def python_roots() -> list[str]:
    """What the sandboxed interpreter needs besides ``/usr``, bound read-only.

    The interpreter's prefixes (a virtualenv and its base installation), its
    site-packages and the contactbench package directory; never the working
    directory or the rest of a source checkout (where a database may lie).
    """
    import site

    import contactbench

    found = {sys.prefix, sys.exec_prefix, sys.base_prefix, sys.base_exec_prefix,
             os.path.dirname(sys.executable),
             os.path.dirname(os.path.realpath(sys.executable)),
             str(Path(contactbench.__file__).resolve().parent), *site.getsitepackages()}
    paths = sorted({os.path.abspath(p) for p in found if p and os.path.isdir(p)} |
                   {os.path.realpath(p) for p in found if p and os.path.isdir(p)})
    roots: list[str] = []
    for path in paths:
        parts = Path(path).parts
        if len(parts) < 2 or parts[1] == "usr" or \
                any(Path(path).is_relative_to(r) for r in roots):
            continue
        roots.append(path)
    return roots


@functools.lru_cache(maxsize=4)
def _bwrap_help(bwrap: str) -> str:
    """``bwrap --help`` (what its options are), once per binary."""
    try:
        return subprocess.run([bwrap, "--help"], capture_output=True, text=True,
                              timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return ""


def bwrap_command(package_dir: str | Path, limits: SandboxLimits) -> list[str]:
    """The bubblewrap command prefix that runs a command in the policy sandbox.

    Raises
    ------
    SandboxUnavailable
        No ``bwrap`` on ``PATH``, or one without ``--size`` (bubblewrap < 0.7).
    """
    bwrap = shutil.which("bwrap")
    if bwrap is None:
        raise SandboxUnavailable("bubblewrap (bwrap) is not installed (Debian: apt-get "
                                 "install bubblewrap)")
    help_text = _bwrap_help(bwrap)
    if "--size" not in help_text:
        raise SandboxUnavailable(f"{bwrap} has no --size option (bubblewrap >= 0.7 needed to "
                                 "cap the scratch space)")
    cmd = [bwrap, "--unshare-all", "--unshare-user", "--uid", SANDBOX_ID, "--gid", SANDBOX_ID,
           "--hostname", "sandbox", "--die-with-parent", "--new-session"]
    if "--disable-userns" in help_text:
        cmd.append("--disable-userns")
    if os.geteuid() == 0:
        cmd += ["--cap-drop", "ALL"]
    # Scratch first: binds below may lie under /tmp on the host.
    cmd += ["--size", str(limits.scratch_mb << 20), "--tmpfs", SANDBOX_SCRATCH,
            "--ro-bind", "/usr", "/usr"]
    for d in ("/bin", "/sbin", "/lib", "/lib32", "/lib64", "/libx32"):
        if os.path.islink(d):
            cmd += ["--symlink", os.readlink(d), d]
        elif os.path.isdir(d):
            cmd += ["--ro-bind", d, d]
    for f in ("/etc/ld.so.cache", "/etc/ld.so.conf", "/etc/ld.so.conf.d", "/etc/localtime"):
        cmd += ["--ro-bind-try", f, f]
    for root in python_roots():
        cmd += ["--ro-bind", root, root]
    cmd += ["--proc", "/proc", "--dev", "/dev", "--remount-ro", "/dev",
            "--ro-bind", str(package_dir), SANDBOX_PACKAGE, "--chdir", SANDBOX_SCRATCH, "--"]
    return cmd


_PROBED: dict[tuple[str | None, int], str | None] = {}


def sandbox_problem(limits: SandboxLimits | None = None) -> str | None:
    """Why the bubblewrap sandbox cannot run here, or ``None`` when it can.

    Runs the interpreter in the sandbox once (``import numpy``) and
    remembers the answer for this process.
    """
    limits = limits or SandboxLimits()
    key = (shutil.which("bwrap"), limits.scratch_mb)
    if key in _PROBED:
        return _PROBED[key]
    with tempfile.TemporaryDirectory(prefix="cb-sandbox-probe-") as empty:
        try:
            cmd = [*bwrap_command(empty, limits), sys.executable, "-c", "import numpy"]
            res = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                                 timeout=60, env=_child_env(SANDBOX_SCRATCH), cwd=empty)
            problem = None if res.returncode == 0 else (
                f"`bwrap ... python -c 'import numpy'` failed with exit code {res.returncode}: "
                f"{(res.stderr or res.stdout).strip()[-600:]}")
        except SandboxUnavailable as exc:
            problem = str(exc)
        except (OSError, subprocess.SubprocessError) as exc:
            problem = f"bwrap could not run: {exc}"
    _PROBED[key] = problem
    return problem


def require_sandbox(limits: SandboxLimits) -> None:
    """Raise :class:`SandboxUnavailable` if ``limits`` ask for a sandbox that cannot run."""
    if limits.isolation == "bwrap":
        problem = sandbox_problem(limits)
        if problem is not None:
            raise SandboxUnavailable(
                f"the policy sandbox cannot run here: {problem}. Install bubblewrap, or, "
                "for packages you trust, pass --allow-unsandboxed (limits without "
                "isolation)")


class SandboxedPolicy:
    """A :class:`~contactbench.policies.Policy` whose code runs in the sandbox process.

    Use as a context manager; ``PolicyFailure`` from any call means the
    sandbox is gone (its reason in the message).
    """

    def __init__(self, package_dir: Path, limits: SandboxLimits, deadline: float, *,
                 action_dim: int = 6) -> None:
        self.package_dir = Path(package_dir).resolve()
        self.limits = limits
        self.deadline = deadline
        self.action_dim = action_dim
        self.name, self.obs_features, self.action_mode = "", "", ""
        self._proc: subprocess.Popen[bytes] | None = None
        self._closed = False
        self._tmp: tempfile.TemporaryDirectory[str] | None = None

    def __enter__(self) -> SandboxedPolicy:
        try:
            self.start()
        except BaseException:
            self.__exit__()
            raise
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
        if self._tmp is not None:
            self._log.close()
            self._tmp.cleanup()
            self._tmp = None

    def start(self) -> None:
        from contactbench.envs.base import ACTION_MODES, FEATURE_PRESETS

        self._tmp = tempfile.TemporaryDirectory(prefix="cb-sandbox-")
        to_child_r, self._to_child = os.pipe()
        self._from_child, from_child_w = os.pipe()
        self._log = open(os.path.join(self._tmp.name, "policy.log"), "w+b")
        cpu_s = max(10, math.ceil(self.deadline - time.monotonic()) + 10)
        sandboxed = self.limits.isolation == "bwrap"
        try:
            prefix = bwrap_command(self.package_dir, self.limits) if sandboxed else []
        except SandboxUnavailable as exc:
            os.close(to_child_r)
            os.close(from_child_w)
            raise PolicyFailure(f"cannot start the policy sandbox: {exc}") from None
        home = SANDBOX_SCRATCH if sandboxed else self._tmp.name
        cmd = [*self.limits.wrapper, *prefix, sys.executable, "-m",
               "contactbench.leaderboard.verify", "child", str(to_child_r), str(from_child_w),
               SANDBOX_PACKAGE if sandboxed else str(self.package_dir),
               str(self.limits.memory_mb), str(cpu_s), str(self.limits.file_size_mb)]
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log,
                                          stderr=self._log, pass_fds=(to_child_r, from_child_w),
                                          cwd=self._tmp.name, env=_child_env(home),
                                          start_new_session=True)
        except OSError as exc:
            raise PolicyFailure(f"cannot start the policy process: {exc}") from None
        finally:
            os.close(to_child_r)
            os.close(from_child_w)
        hello = self._call(None, self.limits.load_timeout_s, "load the policy")["hello"]
        if not isinstance(hello, dict):
            raise PolicyFailure("policy process sent a malformed greeting")
        self.name = str(hello.get("name", ""))[:200] or self.package_dir.name
        self.obs_features = str(hello.get("obs_features"))
        self.action_mode = str(hello.get("action_mode"))
        # Whether the seccomp filter holds (the policy's word; informational).
        self.processes_blocked = hello.get("no_fork") is True
        if self.obs_features not in FEATURE_PRESETS or self.action_mode not in ACTION_MODES:
            raise PolicyFailure(f"policy declares obs_features {self.obs_features!r} / "
                                f"action_mode {self.action_mode!r}; use one of "
                                f"{tuple(FEATURE_PRESETS)} / {ACTION_MODES}")

    def _log_tail(self, n: int = 1500) -> str:
        try:
            self._log.flush()
            self._log.seek(0, os.SEEK_END)
            size = self._log.tell()
            self._log.seek(max(0, size - n))
            return self._log.read().decode("utf-8", "replace").strip()
        except (OSError, ValueError):
            return ""

    def _death_reason(self, what: str) -> str:
        assert self._proc is not None
        try:
            rc = self._proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            rc = None
        self.close()
        rc = self._proc.returncode if rc is None else rc
        if self.limits.isolation == "bwrap" and rc is not None and rc > 128:
            rc = 128 - rc  # bwrap exits 128 + N for a command killed by signal N
        tail = self._log_tail()
        if "MemoryError" in tail or rc == -signal.SIGKILL:
            return (f"policy process ran out of memory while trying to {what} (limit "
                    f"{self.limits.memory_mb} MiB; exit code {rc})")
        if rc == -signal.SIGXCPU:
            return f"policy process exceeded its CPU-time limit while trying to {what}"
        if rc is not None and rc < 0:
            name = signal.Signals(-rc).name if -rc in signal.Signals._value2member_map_ else rc
            return f"policy process was killed by {name} while trying to {what}: {tail[-500:]}"
        return f"policy process exited with code {rc} while trying to {what}: {tail[-500:]}"

    def _call(self, msg: tuple | None, timeout: float, what: str) -> dict[str, Any]:
        if self._proc is None or self._closed:
            raise PolicyFailure("policy process is not running")
        total_left = self.deadline - time.monotonic()
        if total_left <= 0:
            raise PolicyFailure("verification exceeded its total time limit")
        deadline = time.monotonic() + min(timeout, total_left)
        try:
            if msg is not None:
                _write_frame(self._to_child, pickle.dumps(msg, protocol=5))
            frame = _read_frame(self._from_child, deadline, MAX_REPLY_BYTES)
        except TimeoutError:
            self.close()
            limit = ("total" if total_left < timeout else f"{timeout:g} s")
            raise PolicyFailure(f"policy did not {what} within its time limit ({limit}); "
                                "it was stopped") from None
        except (BrokenPipeError, ConnectionResetError):
            raise PolicyFailure(self._death_reason(what)) from None
        if frame is None:
            raise PolicyFailure(self._death_reason(what))
        try:
            reply = json.loads(frame)
        except (ValueError, UnicodeDecodeError):
            raise PolicyFailure("policy process sent a reply that is not JSON") from None
        if not isinstance(reply, dict):
            raise PolicyFailure("policy process sent a malformed reply")
        if "error" in reply:
            self.close()
            error = str(reply["error"])[:2000]
            if error.startswith("MemoryError"):
                raise PolicyFailure(f"policy ran out of memory while trying to {what} (limit "
                                    f"{self.limits.memory_mb} MiB)")
            raise PolicyFailure(f"policy raised while trying to {what}: {error}")
        return reply

    def reset(self) -> None:
        self._call(("reset",), self.limits.step_timeout_s, "reset()")

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        reply = self._call(("act", {k: np.asarray(v) for k, v in obs.items()}),
                           self.limits.step_timeout_s, "act()")
        action = reply.get("action")
        size = reply.get("size")
        n = self.action_dim
        if not isinstance(action, list) or len(action) != n or \
                not all(type(a) in (int, float) for a in action):
            self.close()
            got = f"{size} numbers" if isinstance(size, int) and size != n else \
                str(action)[:200]
            raise PolicyFailure(f"act() must return {n} finite numbers; got {got}")
        bad = [a for a in action if not math.isfinite(a) or abs(a) > MAX_ABS_ACTION]
        if bad:
            self.close()
            raise PolicyFailure(f"act() must return {n} finite numbers of at most "
                                f"{MAX_ABS_ACTION:g} in size (actions are in [-1, 1]; the env "
                                f"clips); got {bad[0]!r}")
        return np.asarray(action, dtype=np.float32)

    def close(self) -> None:
        """Stop the policy process and everything it started (idempotent)."""
        proc = self._proc
        if proc is None or self._closed:
            return
        self._closed = True
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                proc.kill()
        proc.wait()
        for fd in (self._to_child, self._from_child):
            try:
                os.close(fd)
            except OSError:
                pass


def verify_policy(package_dir: str | Path, env_id: str, protocol, secret: bytes, *,
                  limits: SandboxLimits | None = None,
                  progress: Callable[[int, int, int], None] | None = None) -> VerifyOutcome:
    """Evaluate a policy package on the protocol's hidden seeds of ``env_id``.

    Runs the environments in this process and the policy in the sandbox
    (call it from a worker, not from a server). Never raises for the
    policy's faults: they come back as ``VerifyOutcome.failure``.

    Parameters
    ----------
    package_dir
        A policy package (``policy.json`` + code + checkpoint).
    protocol
        A :class:`~contactbench.leaderboard.protocol.Protocol`.
    secret
        The store's hidden-seed secret.
    progress
        Called after every episode with ``(done, total, successes)``.

    Raises
    ------
    SandboxUnavailable
        ``limits.isolation`` is ``"bwrap"`` and bubblewrap cannot run here
        (before anything runs).
    """
    from contactbench.envs.registry import task_spec
    from contactbench.evaluation import evaluate

    limits = limits or SandboxLimits()
    require_sandbox(limits)
    env = protocol.env(env_id)
    action_dim = task_spec(env_id).action.dim
    total = env.episodes_per_condition * len(protocol.conditions)
    budget = limits.total_timeout_s or env.verify_time_limit_s
    t0 = time.monotonic()
    done = ok = 0
    docs: list[dict[str, Any]] = []
    policy_name = None

    def step(r) -> None:
        nonlocal done, ok
        done += 1
        ok += int(r.success)
        if progress is not None:
            progress(done, total, ok)

    package = Path(package_dir)
    if not (package / "policy.json").is_file():
        return VerifyOutcome(failure=f"{package.name} is not a policy package: it has no "
                             "policy.json")
    try:
        with SandboxedPolicy(package, limits, t0 + budget, action_dim=action_dim) as policy:
            policy_name = policy.name
            for c in protocol.conditions:
                seeds = protocol.hidden_seeds(secret, env_id, c)
                docs.append(evaluate(env_id, policy, split=c.split, perturbation=c.perturbation,
                                     seeds=seeds, env_kwargs=dict(env.env_kwargs),
                                     progress=step))
    except PolicyFailure as exc:
        return VerifyOutcome(failure=str(exc), policy_name=policy_name,
                             wall_s=time.monotonic() - t0, episodes=done)
    except Exception as exc:  # e.g. the env rejecting an action: still the policy's run
        return VerifyOutcome(failure=f"evaluation failed: {type(exc).__name__}: {exc}"[:2000],
                             policy_name=policy_name, wall_s=time.monotonic() - t0,
                             episodes=done)
    return VerifyOutcome(tuple(docs), None, policy_name, time.monotonic() - t0, done)


# -- the worker ---------------------------------------------------------------------------


@dataclass(frozen=True)
class VerifyJob:
    """What a worker is told on stdin (JSON)."""

    package_dir: str
    env_id: str
    protocol_version: str
    secret_hex: str
    limits: dict[str, Any] = field(default_factory=dict)


def _worker_main() -> int:
    from contactbench.leaderboard.protocol import get_protocol

    _die_with_parent()
    job = VerifyJob(**json.loads(sys.stdin.read()))
    limits = SandboxLimits(**{k: tuple(v) if k == "wrapper" else v
                              for k, v in job.limits.items()})
    # run_worker probed the sandbox before starting this process.
    _PROBED[(shutil.which("bwrap"), limits.scratch_mb)] = None
    out = sys.stdout

    def progress(done: int, total: int, ok: int) -> None:
        out.write(json.dumps({"progress": [done, total, ok]}) + "\n")
        out.flush()

    outcome = verify_policy(job.package_dir, job.env_id, get_protocol(job.protocol_version),
                            bytes.fromhex(job.secret_hex), limits=limits, progress=progress)
    out.write(json.dumps({"outcome": outcome.to_json()}) + "\n")
    out.flush()
    return 0


def run_worker(package_dir: str | Path, env_id: str, protocol, secret: bytes, *,
               limits: SandboxLimits | None = None,
               progress: Callable[[int, int, int], None] | None = None) -> VerifyOutcome:
    """:func:`verify_policy` in a trusted worker process (what the server uses).

    A worker that dies (it should not: the policy runs a level further
    down) is reported as a failed evaluation too.
    """
    limits = limits or SandboxLimits()
    job = VerifyJob(str(Path(package_dir).resolve()), env_id, protocol.version, secret.hex(),
                    asdict(limits))
    require_sandbox(limits)
    env = {k: v for k, v in os.environ.items() if not _is_sensitive(k)}
    env.setdefault("OMP_NUM_THREADS", "1")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "contactbench.leaderboard.verify", "worker"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=env, text=True)
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps(asdict(job)))
    proc.stdin.close()
    outcome = None
    for line in proc.stdout:
        try:
            msg = json.loads(line)
        except ValueError:
            continue
        if "progress" in msg and progress is not None:
            progress(*msg["progress"])
        elif "outcome" in msg:
            outcome = VerifyOutcome.from_json(msg["outcome"])
    err = proc.stderr.read() if proc.stderr else ""
    proc.wait()
    if outcome is None:
        return VerifyOutcome(failure=f"verification worker exited with code {proc.returncode}:"
                             f" {err.strip()[-500:]}", wall_s=time.monotonic() - t0)
    return outcome


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["child"]:
        return _child_main(argv[1:])
    if argv[:1] == ["worker"]:
        return _worker_main()
    sys.stderr.write("usage: python -m contactbench.leaderboard.verify {child ...|worker}\n")
    return 2


if __name__ == "__main__":
    sys.exit(main())


__all__ = ["ISOLATIONS", "MAX_ABS_ACTION", "SANDBOX_PACKAGE", "SANDBOX_SCRATCH",
           "PolicyFailure", "SandboxLimits", "SandboxUnavailable", "SandboxedPolicy", "VerifyJob",
           "VerifyOutcome", "bwrap_command", "no_process_filter", "python_roots",
           "require_sandbox", "run_worker", "sandbox_problem", "verify_policy"]
