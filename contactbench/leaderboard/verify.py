"""Verified scoring: evaluate an untrusted policy package on the hidden seeds.

Three processes, so that untrusted code can neither take the server down
nor touch the episode outcomes:

- the *caller* (the server's job thread, or ``contactbench leaderboard
  verify --db``) owns the database and the secret;
- the *worker* (trusted, :func:`run_worker`; ``python -m
  contactbench.leaderboard.verify worker``) runs the environments and the
  scoring, so the server never spends its own process (and GIL) on
  simulation. The caller hands it the job, secret included, on stdin;
- the *policy sandbox* (untrusted, :func:`_child_main`) imports the package
  and answers ``reset`` / ``act`` requests over a pipe. It runs under
  ``RLIMIT_AS`` (memory), ``RLIMIT_CPU``, ``RLIMIT_FSIZE`` and no core
  dumps, in a fresh session (so a timeout kills everything it spawned), in
  an empty working directory, with a scrubbed environment (no secret). The
  worker enforces a per-call and a total wall-clock limit. It never
  unpickles what the sandbox sends (JSON only), and checks every action.

A policy that crashes, hangs, exceeds its memory or returns garbage ends
its verification as a :class:`VerifyOutcome` with a ``failure`` reason,
which the store records as a failed evaluation; nothing is raised.

What the sandbox does not do: it does not stop the policy process from
reading files its user can read. Deploy the server under a user of its own,
and pass ``SandboxLimits(wrapper=(...))`` a command prefix that isolates
further (``("unshare", "-rn")`` drops the network; a container or
``bwrap`` also hides the file system).
"""

from __future__ import annotations

import json
import math
import os
import pickle
import select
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
    wrapper
        Command prefix for the policy process, e.g. ``("unshare", "-rn")``.
    """

    memory_mb: int = 4096
    load_timeout_s: float = 120.0
    step_timeout_s: float = 10.0
    total_timeout_s: float | None = None
    file_size_mb: int = 64
    wrapper: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.memory_mb < 256:
            raise ValueError(f"memory_mb must be >= 256 (the interpreter alone needs that); "
                             f"got {self.memory_mb}")
        for name in ("load_timeout_s", "step_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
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


def _child_main(argv: Sequence[str]) -> int:
    """The policy sandbox: ``child IN_FD OUT_FD PACKAGE_DIR MEMORY_MB CPU_S FSIZE_MB``."""
    import resource

    in_fd, out_fd = int(argv[0]), int(argv[1])
    package, memory_mb, cpu_s, fsize_mb = Path(argv[2]), int(argv[3]), int(argv[4]), int(argv[5])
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

        # 'module:function' entry points may name modules inside the package.
        sys.path.insert(0, str(package))
        policy = load_policy(package)
        reply({"hello": {"name": str(getattr(policy, "name", package.name))[:200],
                         "obs_features": str(getattr(policy, "obs_features", "")),
                         "action_mode": str(getattr(policy, "action_mode", ""))}})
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
                reply({"action": [float(a) for a in action]})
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
            "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
            "MPLBACKEND": "Agg"}


class SandboxedPolicy:
    """A :class:`~contactbench.policies.Policy` whose code runs in the sandbox process.

    Use as a context manager; ``PolicyFailure`` from any call means the
    sandbox is gone (its reason in the message).
    """

    def __init__(self, package_dir: Path, limits: SandboxLimits, deadline: float) -> None:
        self.package_dir = Path(package_dir).resolve()
        self.limits = limits
        self.deadline = deadline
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
        cmd = [*self.limits.wrapper, sys.executable, "-m", "contactbench.leaderboard.verify",
               "child", str(to_child_r), str(from_child_w), str(self.package_dir),
               str(self.limits.memory_mb), str(cpu_s), str(self.limits.file_size_mb)]
        try:
            self._proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=self._log,
                                          stderr=self._log, pass_fds=(to_child_r, from_child_w),
                                          cwd=self._tmp.name, env=_child_env(self._tmp.name),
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
        if not isinstance(action, list) or len(action) != 6 or \
                not all(isinstance(a, (int, float)) and math.isfinite(a) for a in action):
            self.close()
            raise PolicyFailure(f"act() must return 6 finite numbers; got "
                                f"{str(action)[:200]}")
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
    """
    from contactbench.evaluation import evaluate

    limits = limits or SandboxLimits()
    env = protocol.env(env_id)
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
        with SandboxedPolicy(package, limits, t0 + budget) as policy:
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

    job = VerifyJob(**json.loads(sys.stdin.read()))
    limits = SandboxLimits(**{k: tuple(v) if k == "wrapper" else v
                              for k, v in job.limits.items()})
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
    env = dict(os.environ)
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


__all__ = ["PolicyFailure", "SandboxLimits", "SandboxedPolicy", "VerifyJob", "VerifyOutcome",
           "run_worker", "verify_policy"]
