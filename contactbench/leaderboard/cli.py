"""``contactbench leaderboard``: serve, submit, verify, show and seed.

Every command that writes takes ``--server URL`` (a running leaderboard,
over its JSON API) or ``--db URL`` (the store itself, for the operator);
both end in the same submission functions, so an entry is checked and
scored the same way whichever way it arrives.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from contactbench.console import fail, make_console, requires_extra
from contactbench.leaderboard.store import DEFAULT_DB

leaderboard_app = typer.Typer(help="The leaderboard: serve it, submit to it, show it.",
                              no_args_is_help=True)
console = make_console(140)

DB_ENV = "CONTACTBENCH_LEADERBOARD_DB"
_Server = Annotated[str | None, typer.Option(
    "--server", help="A running leaderboard, e.g. http://127.0.0.1:8000.")]
_Db = Annotated[str | None, typer.Option(
    "--db", help="The store itself (SQLAlchemy URL), e.g. sqlite:///leaderboard.db.")]
_Protocol = Annotated[str, typer.Option("--protocol", help="Protocol version (1, or smoke-1).")]
_Env = Annotated[str, typer.Option("--env", help="Env id, e.g. contactbench/Insert-v0.")]




def _target(server: str | None, db: str | None) -> None:
    if (server is None) == (db is None):
        fail("pass exactly one of --server URL (a running leaderboard) or --db URL (the store)")


def _http(server: str, method: str, path: str, **kw: Any) -> Any:
    import httpx

    try:
        r = httpx.request(method, server.rstrip("/") + path, timeout=60.0, **kw)
    except httpx.HTTPError as exc:
        fail(f"cannot reach the leaderboard at {server}: {exc}")
    if r.status_code >= 400:
        try:
            detail = r.json().get("detail")
        except ValueError:
            detail = r.text[:500]
        fail(f"the leaderboard answered {r.status_code}: {detail}")
    return r.json()


def _read_json_file(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except OSError as exc:
        fail(f"cannot read {path}: {exc}")
    except json.JSONDecodeError as exc:
        fail(f"{path} is not valid JSON: {exc}")


def build_payload(files: list[Path], method: str, url: str | None, training_seed: int,
                  protocol: str | None) -> dict[str, Any]:
    """Results files (each a doc, a list of docs, or a whole payload) -> one payload."""
    docs: list[Any] = []
    payload: dict[str, Any] | None = None
    for f in files:
        raw = _read_json_file(f)
        if isinstance(raw, dict) and ("results" in raw or "runs" in raw):
            if len(files) > 1:
                fail(f"{f} is a whole submission; pass it alone, not with other files")
            payload = dict(raw)
        elif isinstance(raw, list):
            docs.extend(raw)
        else:
            docs.append(raw)
    if payload is None:
        payload = {"training_seed": training_seed, "results": docs}
    payload["method"] = method
    if url is not None:
        payload["url"] = url
    if protocol is not None:
        payload["protocol_version"] = protocol
    return payload


def _print_entry(e: dict[str, Any], where: str) -> None:
    if e["status"] == "scored":
        lo, hi = e["ci95"]
        console.print(f"[green]stored[/green] {e['method']!r} on {e['env_id']} ({e['kind']}): "
                      f"IQM {e['iqm']:.3f} [{lo:.3f}, {hi:.3f}], rank {e['rank']} — {where}",
                      markup=True, highlight=False)
    elif e["status"] == "failed":
        console.print(f"[red]failed evaluation[/red] {e['method']!r}: {e['failure_reason']}",
                      markup=True, highlight=False)
    else:
        console.print(f"[yellow]pending[/yellow] {e['method']!r} (entry {e['id']}) — {where}",
                      markup=True, highlight=False)


def _ranked(store, env_id: str, version: str, entry_id: int) -> dict[str, Any]:
    for e in store.entries(env_id, version):
        if e.id == entry_id:
            return e.to_json()
    raise AssertionError("entry vanished")


# -- serve --------------------------------------------------------------------------------


@leaderboard_app.command()
def serve(
    db: Annotated[str, typer.Option("--db", envvar=DB_ENV, help="SQLAlchemy URL of the store.")]
    = DEFAULT_DB,
    host: Annotated[str, typer.Option(help="Interface to bind (localhost by default).")]
    = "127.0.0.1",
    port: Annotated[int, typer.Option(min=1, max=65535, help="TCP port.")] = 8000,
    protocol: Annotated[list[str] | None, typer.Option(
        "--protocol", help="Accepted protocol version(s); the first is shown (default 1).")]
    = None,
    memory_mb: Annotated[int, typer.Option(min=256, help="Verified policies' memory limit.")]
    = 4096,
    verify_workers: Annotated[int, typer.Option(
        min=1, help="Verifications run at once (a worker process each).")] = 1,
    allow_unsandboxed: Annotated[bool, typer.Option(
        "--allow-unsandboxed", help="Where bubblewrap cannot run, verify uploads without the "
        "sandbox (trusted uploaders only); by default they are refused.")] = False,
) -> None:
    """Run the leaderboard web app (pages, JSON API, upload forms)."""
    from contactbench.leaderboard.verify import SandboxLimits

    with requires_extra("server"):
        import uvicorn

        from contactbench.leaderboard.server import create_app

    try:
        app = create_app(db, protocols=tuple(protocol or ("1",)),
                         verify_limits=SandboxLimits(memory_mb=memory_mb),
                         verify_workers=verify_workers, allow_unsandboxed=allow_unsandboxed)
    except ValueError as exc:
        fail(str(exc))
    if host not in ("127.0.0.1", "localhost", "::1"):
        console.print(f"[yellow]warning:[/yellow] binding {host}: the leaderboard is reachable "
                      "from other machines", markup=True)
    uvicorn.run(app, host=host, port=port, log_level="info")


# -- submit -------------------------------------------------------------------------------


@leaderboard_app.command()
def submit(
    files: Annotated[list[Path], typer.Argument(
        help="Results JSON file(s) from `contactbench eval --out`, one per condition (or a "
             "submission payload file).")],
    method: Annotated[str, typer.Option(help="Method name shown on the board.")],
    url: Annotated[str | None, typer.Option(help="Link to the code.")] = None,
    training_seed: Annotated[int, typer.Option(min=0, help="Training seed of these results.")]
    = 0,
    protocol: Annotated[str | None, typer.Option(
        "--protocol", help="Protocol version (default: the board's current one).")] = None,
    server: _Server = None,
    db: _Db = None,
) -> None:
    """Submit self-reported results (scored from their episodes, marked self-reported)."""
    _target(server, db)
    payload = build_payload(files, method, url, training_seed, protocol)
    if server is not None:
        e = _http(server, "POST", "/api/submissions", json=payload)["entry"]
        _print_entry(e, f"{server.rstrip('/')}{e['page']}")
        return
    from contactbench.leaderboard.store import Store
    from contactbench.leaderboard.submissions import SubmissionError, submit_self_reported

    try:
        store = Store(db)
        entry = submit_self_reported(store, payload, (protocol or "1",))
    except ValueError as exc:  # SubmissionError included
        fail(str(exc) if isinstance(exc, SubmissionError) else f"--db: {exc}")
    _print_entry(_ranked(store, entry.env_id, entry.protocol_version, entry.id), db)


# -- verify -------------------------------------------------------------------------------


def _progress_bar():
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TextColumn("{task.fields[ok]} ok"), TimeElapsedColumn(), console=console,
                    transient=True)


@leaderboard_app.command()
def verify(
    policy_dir: Annotated[Path, typer.Argument(help="Policy-package directory (policy.json).")],
    env_id: _Env,
    method: Annotated[str, typer.Option(help="Method name shown on the board.")],
    url: Annotated[str | None, typer.Option(help="Link to the code.")] = None,
    protocol: Annotated[str | None, typer.Option(
        "--protocol", help="Protocol version (default: the board's current one).")] = None,
    memory_mb: Annotated[int, typer.Option(min=256, help="Policy memory limit (--db).")] = 4096,
    step_timeout: Annotated[float, typer.Option(min=0.1, help="Seconds per act() (--db).")]
    = 10.0,
    wait: Annotated[bool, typer.Option(help="With --server: wait for the score.")] = True,
    allow_unsandboxed: Annotated[bool, typer.Option(
        "--allow-unsandboxed", help="With --db, where bubblewrap cannot run: evaluate the "
        "package without the sandbox (only a package you trust).")] = False,
    server: _Server = None,
    db: _Db = None,
) -> None:
    """Have the leaderboard evaluate a policy package on its hidden seeds (verified entry).

    With --db the policy runs in the bubblewrap sandbox (no network, only its
    package and the Python environment visible); where that cannot run the
    command refuses, unless --allow-unsandboxed.
    """
    _target(server, db)
    if not (policy_dir / "policy.json").is_file():
        fail(f"{policy_dir} is not a policy package: it has no policy.json")
    if server is not None:
        _verify_remote(server, policy_dir, env_id, method, url, protocol, wait)
        return
    from contactbench.leaderboard.packages import unpack_package, zip_package
    from contactbench.leaderboard.store import Store
    from contactbench.leaderboard.submissions import (
        SubmissionError,
        finish_verified,
        start_verified,
    )
    from contactbench.leaderboard.verify import (
        SandboxLimits,
        SandboxUnavailable,
        require_sandbox,
        verify_policy,
    )

    limits = SandboxLimits(memory_mb=memory_mb, step_timeout_s=step_timeout)
    try:
        require_sandbox(limits)
    except SandboxUnavailable as exc:
        if not allow_unsandboxed:
            fail(str(exc))
        console.print(f"[yellow]warning:[/yellow] {exc}; evaluating WITHOUT the sandbox, as "
                      "--allow-unsandboxed asks", markup=True, highlight=False)
        limits = SandboxLimits(memory_mb=memory_mb, step_timeout_s=step_timeout,
                               isolation="none")
    version = protocol or "1"
    try:
        store = Store(db)
        with tempfile.TemporaryDirectory() as tmp:
            # The same hashing as an upload, so the same package is a duplicate either way.
            _, sha = unpack_package(zip_package(policy_dir), Path(tmp))
        entry_id, proto = start_verified(store, env_id=env_id, method=method, url=url,
                                         package_sha256=sha, accepted=(version,),
                                         protocol_version=version)
    except ValueError as exc:
        fail(str(exc) if isinstance(exc, SubmissionError) else f"{exc}")
    with _progress_bar() as bar:
        total = proto.env(env_id).episodes_per_condition * len(proto.conditions)
        task = bar.add_task(f"verify {method} on {env_id}", total=total, ok=0)
        with store.vouching([entry_id]):
            outcome = verify_policy(policy_dir, env_id, proto, store.secret(), limits=limits,
                                    progress=lambda d, _t, ok: bar.update(task, completed=d,
                                                                          ok=ok))
    finish_verified(store, entry_id, proto, outcome)
    console.print(f"verification took {outcome.wall_s:.1f} s for {outcome.episodes} episodes")
    _print_entry(_ranked(store, env_id, proto.version, entry_id), db)
    if outcome.failure is not None:
        raise typer.Exit(1)


def _verify_remote(server: str, policy_dir: Path, env_id: str, method: str, url: str | None,
                   protocol: str | None, wait: bool) -> None:
    from contactbench.leaderboard.packages import zip_package

    try:
        data = zip_package(policy_dir)
    except ValueError as exc:
        fail(str(exc))
    fields = {"env": env_id, "method": method, "url": url or ""}
    if protocol:
        fields["protocol_version"] = protocol
    e = _http(server, "POST", "/api/verifications", data=fields,
              files={"package": (f"{policy_dir.name}.zip", data, "application/zip")})["entry"]
    if not wait:
        _print_entry(e, f"{server.rstrip('/')}{e['page']}")
        return
    with _progress_bar() as bar:
        task = bar.add_task(f"verify {method} on {env_id}", total=None, ok=0)
        while e["status"] == "pending":
            time.sleep(1.0)
            e = _http(server, "GET", f"/api/entries/{e['id']}")
            p = e.get("progress")
            if p:
                bar.update(task, total=p["total"], completed=p["done"], ok=p["successes"])
    _print_entry(e, f"{server.rstrip('/')}{e['page']}")
    if e["status"] == "failed":
        raise typer.Exit(1)


# -- show ---------------------------------------------------------------------------------


def entries_table(env_id: str, version: str, entries: list[dict[str, Any]],
                  conditions: list[tuple[str, str]]) -> Table:
    """The terminal table of one board (entries as the JSON API gives them)."""
    t = Table(title=f"{env_id} — protocol {version}")
    for col in ("#", "method", "IQM", "95% CI", "kind", *[lbl for _, lbl in conditions],
                "seeds", "date", "code"):
        # Method, interval and date stay on one line; the link folds if it must.
        t.add_column(col, justify="right" if col in ("#", "IQM", "seeds") else "left",
                     no_wrap=col in ("method", "95% CI", "kind", "date"),
                     overflow="fold" if col == "code" else "ellipsis")
    for e in entries:
        if e["status"] == "scored":
            lo, hi = e["ci95"]
            t.add_row(str(e["rank"]), e["method"], f"{e['iqm']:.3f}", f"[{lo:.3f}, {hi:.3f}]",
                      e["kind"], *[f"{e['per_condition'].get(k, 0):.2f}" for k, _ in conditions],
                      str(e["training_seeds"]), e["created_at"][:10], e["url"] or "—")
        else:
            t.add_row("—", e["method"], e["status"], (e.get("failure_reason") or "")[:60],
                      e["kind"], *["" for _ in conditions], "", e["created_at"][:10],
                      e["url"] or "—")
    return t


@leaderboard_app.command()
def show(
    env_id: _Env,
    protocol: Annotated[str | None, typer.Option(
        "--protocol", help="Protocol version (default: the board's current one).")] = None,
    server: _Server = None,
    db: Annotated[str | None, typer.Option(
        "--db", envvar=DB_ENV, help="The store (SQLAlchemy URL); default sqlite:///leaderboard.db.")]
    = None,
) -> None:
    """Print one board as a terminal table."""
    from contactbench.leaderboard.protocol import get_protocol

    if server is not None:
        params = {"env": env_id, **({"protocol_version": protocol} if protocol else {})}
        doc = _http(server, "GET", "/api/entries", params=params)
        version, entries = doc["protocol_version"], doc["entries"]
    else:
        from contactbench.leaderboard.store import Store

        version = protocol or "1"
        try:
            proto = get_protocol(version)
            proto.env(env_id)
            store = Store(db or DEFAULT_DB)
        except ValueError as exc:
            fail(str(exc))
        entries = [e.to_json() for e in store.entries(env_id, version)]
    try:
        proto = get_protocol(version)
    except ValueError as exc:
        fail(str(exc))
    conditions = [(c.key, c.label) for c in proto.conditions]
    console.print(entries_table(env_id, version, entries, conditions))


# -- seed ---------------------------------------------------------------------------------

OPEN_LOOP_PACKAGE = '''"""The open-loop baseline as a policy package."""

from contactbench.policies.base import OpenLoopPolicy


def make(directory):
    return OpenLoopPolicy()
'''


def write_open_loop_package(directory: Path) -> Path:
    """A policy package of the open-loop baseline (zero residual on the nominal)."""
    directory.mkdir(parents=True, exist_ok=True)
    (directory / "policy.py").write_text(OPEN_LOOP_PACKAGE)
    (directory / "policy.json").write_text(json.dumps(
        {"entry_point": "policy.py:make", "obs_features": "rl", "action_mode": "residual",
         "name": "open-loop"}, indent=2))
    return directory


@leaderboard_app.command()
def seed(
    env_ids: Annotated[list[str] | None, typer.Option(
        "--env", help="Env id(s) to seed (default: every env of the protocol).")] = None,
    protocol: _Protocol = "1",
    results_dir: Annotated[Path | None, typer.Option(
        help="Write the open-loop results files here (and reuse any already there).")] = None,
    verified: Annotated[bool, typer.Option(
        help="Also submit the open-loop package for verification on the hidden seeds.")]
    = False,
    server: _Server = None,
    db: _Db = None,
) -> None:
    """Put the open-loop baseline on the boards through the ordinary submission path."""
    from contactbench.evaluation import evaluate
    from contactbench.leaderboard.protocol import get_protocol
    from contactbench.policies import OpenLoopPolicy

    _target(server, db)
    try:
        proto = get_protocol(protocol)
        envs = [proto.env(e).env_id for e in (env_ids or sorted(proto.envs))]
    except ValueError as exc:
        fail(str(exc))
    for env_id in envs:
        e = proto.env(env_id)
        docs = []
        with _progress_bar() as bar:
            task = bar.add_task(f"open loop on {env_id}", ok=0,
                                total=e.episodes_per_condition * len(proto.conditions))
            ok = 0

            def step(r, task=task) -> None:
                nonlocal ok
                ok += int(r.success)
                bar.update(task, advance=1, ok=ok)

            for c in proto.conditions:
                cached = results_dir / f"{env_id.split('/')[1]}-{c.split}-{c.perturbation}.json" \
                    if results_dir else None
                if cached is not None and cached.is_file():
                    docs.append(json.loads(cached.read_text()))
                    bar.update(task, advance=e.episodes_per_condition)
                    continue
                doc = evaluate(env_id, OpenLoopPolicy(), split=c.split,
                               perturbation=c.perturbation, seeds=e.dev_seeds(),
                               env_kwargs=dict(e.env_kwargs), seed=e.dev_seed, progress=step)
                docs.append(doc)
                if cached is not None:
                    cached.parent.mkdir(parents=True, exist_ok=True)
                    cached.write_text(json.dumps(doc, indent=1))
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "open-loop.json"
            path.write_text(json.dumps({"training_seed": 0, "results": docs,
                                        "protocol_version": proto.version}))
            try:
                submit([path], method="open-loop", url=None, training_seed=0,
                       protocol=proto.version, server=server, db=db)
            except typer.Exit as exc:
                if exc.exit_code != 0:
                    raise
            if verified:
                package = write_open_loop_package(Path(tmp) / "open-loop")
                verify(package, env_id=env_id, method="open-loop (verified)", url=None,
                       protocol=proto.version, server=server, db=db)


__all__ = ["build_payload", "entries_table", "leaderboard_app", "write_open_loop_package"]
