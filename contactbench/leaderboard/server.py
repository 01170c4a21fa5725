"""The leaderboard web app: one page per env, a JSON API and an upload form.

``create_app(db_url)`` builds the FastAPI app; ``contactbench leaderboard
serve`` runs it with uvicorn on 127.0.0.1. Routes:

- ``GET /``: the boards; ``GET /env/<Task>-v<N>``: a board (ranked table,
  CI-bar plot ``/env/<Task>-v<N>/plot.png``, upload forms);
- ``GET /api/entries?env=ID``: the ranked entries as JSON;
  ``GET /api/entries/{id}``: one entry (with progress while verifying);
- ``POST /api/submissions``: a self-reported payload (JSON, see
  :mod:`contactbench.leaderboard.submissions`), 201 on success;
- ``POST /api/verifications``: a zipped policy package (multipart fields
  ``package``, ``env``, ``method``, ``url``), 202; it is evaluated in a
  background worker process on the hidden seeds, the policy in the
  bubblewrap sandbox of :mod:`~contactbench.leaderboard.verify` (503 where
  the sandbox cannot run, unless the app allows unsandboxed verification);
- ``POST /submit`` and ``POST /verify``: the HTML forms of the same two;
- ``GET /api/protocols``: the public protocols (conditions, dev seeds).

Bad input gets a 4xx with ``{"detail": message}`` (an HTML page for the
forms) and writes nothing. All HTML is rendered by Jinja2 with autoescape
on, under a Content-Security-Policy that allows no scripts.
"""

from __future__ import annotations

import io
import json
import logging
import os
import shutil
import tempfile
import threading
from collections import OrderedDict
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from jinja2 import Environment, PackageLoader
from starlette.concurrency import run_in_threadpool

from contactbench.leaderboard.packages import unpack_package, zip_package
from contactbench.leaderboard.protocol import Protocol, get_protocol
from contactbench.leaderboard.store import DEFAULT_DB, Entry, Store
from contactbench.leaderboard.submissions import (
    SubmissionError,
    finish_verified,
    start_verified,
    submit_self_reported,
)
from contactbench.leaderboard.verify import (
    SandboxLimits,
    VerifyOutcome,
    run_worker,
    sandbox_problem,
)

log = logging.getLogger("contactbench.leaderboard")

MAX_JSON_BYTES = 4 << 20
MAX_PACKAGE_BYTES = 64 << 20
SECURITY_HEADERS = {
    "Content-Security-Policy": "default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; "
                               "form-action 'self'; base-uri 'none'; frame-ancestors 'none'",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",
}


# -- request size limit -------------------------------------------------------------------


class _TooLarge(Exception):
    pass


class BodyLimitMiddleware:
    """Answer 413 to a request body over the limit, whether it says so up front or not.

    ``Content-Length`` is checked before anything is read; a chunked body
    is counted as it arrives and cut off at the limit.
    """

    def __init__(self, app, default: int, per_path: dict[str, int]) -> None:
        self.app, self.default, self.per_path = app, default, per_path

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        limit = self.per_path.get(scope["path"], self.default)
        headers = dict(scope.get("headers") or [])
        declared = headers.get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > limit:
            await self._reject(send, limit)
            return
        seen = 0
        started = False

        async def limited_receive():
            nonlocal seen
            msg = await receive()
            if msg["type"] == "http.request":
                seen += len(msg.get("body", b""))
                if seen > limit:
                    raise _TooLarge
            return msg

        async def tracking_send(msg):
            nonlocal started
            if msg["type"] == "http.response.start":
                started = True
            await send(msg)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _TooLarge:
            if not started:
                await self._reject(send, limit)

    @staticmethod
    async def _reject(send, limit: int) -> None:
        body = json.dumps({"detail": f"upload too large: the limit is {limit} bytes "
                                     f"({limit / 2**20:.0f} MiB); split it or ask the "
                                     "operator"}).encode()
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})


# -- job directories ----------------------------------------------------------------------

JOBS_PREFIX = "cb-leaderboard-jobs-"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def make_jobs_dir() -> Path:
    """This process's directory of unpacked uploads, named after its pid."""
    return Path(tempfile.mkdtemp(prefix=f"{JOBS_PREFIX}{os.getpid()}-"))


def sweep_jobs_dirs(tmp: str | Path | None = None) -> int:
    """Delete the upload directories of servers that died without cleaning up; how many.

    Only directories of this user whose server process is gone; a pid that
    has been reused keeps its directory (it is swept once that process ends).
    """
    n = 0
    for d in Path(tmp or tempfile.gettempdir()).glob(f"{JOBS_PREFIX}*-*"):
        pid = d.name[len(JOBS_PREFIX):].split("-", 1)[0]
        try:
            mine = d.is_dir() and not d.is_symlink() and d.stat().st_uid == os.geteuid()
        except OSError:
            continue
        if mine and pid.isdigit() and int(pid) != os.getpid() and not _pid_alive(int(pid)):
            shutil.rmtree(d, ignore_errors=True)
            n += 1
    return n


# -- the CI plot --------------------------------------------------------------------------


def plot_png(entries: Sequence[Entry], title: str) -> bytes:
    """A horizontal bar per scored entry: IQM with its 95% CI, best at the top."""
    from matplotlib.figure import Figure

    scored = [e for e in entries if e.status == "scored"]
    fig = Figure(figsize=(7.0, max(1.6, 0.38 * len(scored) + 1.0)), dpi=100)
    ax = fig.add_subplot(1, 1, 1)
    if scored:
        y = list(range(len(scored)))[::-1]
        iqm = [e.iqm or 0.0 for e in scored]
        err = [[(e.iqm or 0.0) - (e.ci_low or 0.0) for e in scored],
               [(e.ci_high or 0.0) - (e.iqm or 0.0) for e in scored]]
        colors = ["#2b7bba" if e.kind == "verified" else "#9aa5b1" for e in scored]
        ax.barh(y, iqm, xerr=err, color=colors, capsize=3, height=0.6,
                error_kw={"elinewidth": 1.2})
        ax.set_yticks(y)
        # Labels are plain text in a raster; no markup reaches a browser.
        ax.set_yticklabels([f"{e.rank}. {e.method}" for e in scored], fontsize=8)
    else:
        ax.text(0.5, 0.5, "no entries yet", ha="center", va="center", transform=ax.transAxes)
        ax.set_yticks([])
    ax.set_xlim(0, 1)
    ax.set_xlabel("IQM success rate (95% stratified-bootstrap CI); blue = verified")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return buf.getvalue()


# -- the app ------------------------------------------------------------------------------


def _task(env_id: str) -> str:
    return env_id.split("/", 1)[1]


def create_app(db_url: str = DEFAULT_DB, *, protocols: Sequence[str] = ("1",),
               store: Store | None = None, max_json_bytes: int = MAX_JSON_BYTES,
               max_package_bytes: int = MAX_PACKAGE_BYTES,
               verify_limits: SandboxLimits | None = None, verify_workers: int = 1,
               recover_pending: bool = True, allow_unsandboxed: bool = False,
               heartbeat_s: float = 10.0, stale_after_s: float = 60.0) -> FastAPI:
    """The leaderboard app.

    Parameters
    ----------
    db_url
        SQLAlchemy URL of the store (ignored when ``store`` is given).
    protocols
        Protocol versions accepted; the first is the one the pages show and
        submissions default to.
    max_json_bytes, max_package_bytes
        Upload limits of a submission and of a zipped policy package.
    verify_limits
        Sandbox limits of verified evaluations.
    verify_workers
        Verifications run at once (each is a worker process).
    recover_pending
        Mark verifications left pending by a previous run failed ("submit
        again"). Turn off when several server processes share one database:
        their heartbeats then tell a dead server's verifications from live ones.
    allow_unsandboxed
        Where the bubblewrap sandbox cannot run, verify packages without it
        (the limits only) instead of refusing every upload with a 503. For
        an operator who trusts every uploader.
    heartbeat_s, stale_after_s
        While the app runs, every ``heartbeat_s`` it vouches for the
        verifications it has queued or running, and marks failed any pending
        verification no server has vouched for in ``stale_after_s`` (its
        server died), so none stays pending for ever, whether or not that
        server restarts and however many servers share the database.
    """
    if not (0 < heartbeat_s and stale_after_s >= 2 * heartbeat_s):
        raise ValueError(f"need 0 < heartbeat_s and stale_after_s >= 2 * heartbeat_s; got "
                         f"{heartbeat_s} and {stale_after_s}")
    accepted = tuple(protocols)
    if not accepted:
        raise ValueError("pass at least one protocol version, e.g. ('1',)")
    for v in accepted:
        get_protocol(v)
    current: Protocol = get_protocol(accepted[0])
    db = store if store is not None else Store(db_url)
    db.secret()  # create it now, not in the first request's transaction
    if recover_pending:
        db.fail_pending("interrupted: the leaderboard restarted during this verification; "
                        "submit the package again")
    limits = verify_limits or SandboxLimits()
    verify_refusal: str | None = None
    if limits.isolation == "bwrap":
        problem = sandbox_problem(limits)
        if problem is not None and allow_unsandboxed:
            log.warning("the policy sandbox cannot run here (%s); verifying packages WITHOUT "
                        "it, as --allow-unsandboxed asks", problem)
            limits = replace(limits, isolation="none")
        elif problem is not None:
            verify_refusal = (f"verified evaluation is off on this leaderboard: the policy "
                              f"sandbox cannot run on the server ({problem}). The operator can "
                              "install bubblewrap; self-reported submissions still work")
            log.warning("%s", verify_refusal)
    pool = ThreadPoolExecutor(max_workers=verify_workers, thread_name_prefix="lb-verify")
    progress: dict[int, tuple[int, int, int]] = {}
    # Pending entries this app has queued or is running (what its heartbeat vouches for).
    verifying: set[int] = set()
    verifying_lock = threading.Lock()
    stop_beat = threading.Event()
    stale_reason = (f"interrupted: the server running this verification stopped (no heartbeat "
                    f"for {stale_after_s:g} s); submit the package again")

    def beat() -> None:
        while not stop_beat.wait(heartbeat_s):
            try:
                with verifying_lock:
                    mine = sorted(verifying)
                db.heartbeat(mine)
                db.fail_stale(stale_after_s, stale_reason)
            except Exception:  # a database hiccup: the next beat tries again
                log.exception("verification heartbeat failed")

    sweep_jobs_dirs()
    jobs_dir = make_jobs_dir()
    plot_cache: OrderedDict[Any, bytes] = OrderedDict()
    plot_lock = threading.Lock()
    templates = Environment(loader=PackageLoader("contactbench.leaderboard", "templates"),
                            autoescape=True, trim_blocks=True, lstrip_blocks=True)

    @asynccontextmanager
    async def lifespan(_app: FastAPI):
        beater = threading.Thread(target=beat, name="lb-heartbeat", daemon=True)
        beater.start()
        yield
        stop_beat.set()
        pool.shutdown(wait=False, cancel_futures=True)
        shutil.rmtree(jobs_dir, ignore_errors=True)

    app = FastAPI(title="contactbench leaderboard", lifespan=lifespan, docs_url="/api/docs",
                  redoc_url=None)
    app.state.store, app.state.protocol, app.state.pool = db, current, pool
    app.state.verify_limits, app.state.verify_refusal = limits, verify_refusal
    app.state.verifying = verifying
    app.add_middleware(BodyLimitMiddleware, default=max_json_bytes,
                       per_path={"/api/verifications": max_package_bytes,
                                 "/verify": max_package_bytes})

    @app.middleware("http")
    async def security_headers(request: Request, call_next):
        response = await call_next(request)
        for k, v in SECURITY_HEADERS.items():
            response.headers.setdefault(k, v)
        return response

    @app.exception_handler(SubmissionError)
    async def _bad_input(_request: Request, exc: SubmissionError):
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    def env_of(task_or_id: str | None) -> str:
        if not task_or_id:
            raise SubmissionError(f"pass env=ID, one of {sorted(current.envs)}", 422)
        env_id = task_or_id if task_or_id.startswith("contactbench/") else \
            f"contactbench/{task_or_id}"
        if env_id not in current.envs:
            raise SubmissionError(f"unknown env id {task_or_id[:100]!r}; pass one of "
                                  f"{sorted(current.envs)}", 404)
        return env_id

    def version_of(version: str | None) -> str:
        if version is None:
            return current.version
        if version not in accepted:
            raise SubmissionError(f"unknown protocol version {version[:40]!r}; this "
                                  f"leaderboard scores {list(accepted)}", 404)
        return version

    def entry_json(e: Entry) -> dict[str, Any]:
        d = e.to_json()
        d["page"] = f"/env/{_task(e.env_id)}#entry-{e.id}"
        if e.status == "pending" and e.id in progress:
            d["progress"] = dict(zip(("done", "total", "successes"), progress[e.id],
                                     strict=True))
        return d

    def render(name: str, status: int = 200, **ctx: Any) -> HTMLResponse:
        html = templates.get_template(name).render(protocol=current, envs=sorted(current.envs),
                                                   task=_task, **ctx)
        return HTMLResponse(html, status_code=status)

    # -- pages ----------------------------------------------------------------------------

    @app.get("/", response_class=HTMLResponse)
    def index():
        boards = [(env_id, db.entries(env_id, current.version)) for env_id in
                  sorted(current.envs)]
        return render("index.html", boards=boards)

    page_cache: OrderedDict[Any, str] = OrderedDict()

    @app.get("/env/{task}", response_class=HTMLResponse)
    def board(task: str, highlight: int | None = None):
        try:
            env_id = env_of(task)
        except SubmissionError as exc:
            return render("error.html", status=exc.status, message=str(exc))
        fingerprint, entries = db.board(env_id, current.version)
        # Rendering is most of a page's cost; the page only changes with the board.
        key = (env_id, fingerprint, highlight)
        html = page_cache.get(key)
        if html is None:
            html = templates.get_template("board.html").render(
                protocol=current, envs=sorted(current.envs), task=_task, env_id=env_id,
                entries=entries, highlight=highlight, conditions=current.conditions,
                env_protocol=current.env(env_id), eval_commands=current.eval_commands(env_id))
            page_cache[key] = html
            while len(page_cache) > 64:
                page_cache.popitem(last=False)
        return HTMLResponse(html)

    @app.get("/env/{task}/plot.png")
    def plot(task: str):
        env_id = env_of(task)
        entries = db.entries(env_id, current.version)
        key = (env_id, tuple((e.id, e.status, e.iqm, e.ci_low, e.ci_high, e.rank)
                             for e in entries))
        with plot_lock:  # matplotlib's font cache is not thread-safe
            png = plot_cache.get(key)
            if png is None:
                png = plot_png(entries, f"{env_id} (protocol {current.version})")
                plot_cache[key] = png
                while len(plot_cache) > 32:
                    plot_cache.popitem(last=False)
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-cache"})

    # -- JSON API -------------------------------------------------------------------------

    @app.get("/api/protocols")
    def api_protocols():
        return {"current": current.version,
                "protocols": [get_protocol(v).public() for v in accepted],
                "eval_commands": {e: current.eval_commands(e) for e in sorted(current.envs)}}

    @app.get("/api/entries")
    def api_entries(env: str | None = None, protocol_version: str | None = None):
        env_id = env_of(env)
        version = version_of(protocol_version)
        entries = db.entries(env_id, version)
        body = {"env_id": env_id, "protocol_version": version,
                "entries": [entry_json(e) for e in entries]}
        # Plain json.dumps: FastAPI's generic encoder costs more than the query here.
        return Response(json.dumps(body), media_type="application/json")

    @app.get("/api/entries/{entry_id}")
    def api_entry(entry_id: int):
        e = db.get(entry_id)
        if e is None:
            raise SubmissionError(f"no entry {entry_id}", 404)
        ranked = next((x for x in db.entries(e.env_id, e.protocol_version) if x.id == e.id), e)
        return entry_json(ranked)

    async def read_json(request: Request) -> Any:
        ctype = request.headers.get("content-type", "application/json").split(";")[0].strip()
        if ctype != "application/json":
            raise SubmissionError(f"send the submission as application/json (got {ctype!r}); "
                                  "the HTML form posts to /submit", 415)
        body = await request.body()
        try:
            return json.loads(body)
        except UnicodeDecodeError:
            raise SubmissionError("malformed JSON: the body is not UTF-8", 400) from None
        except json.JSONDecodeError as exc:
            raise SubmissionError(f"malformed JSON: {exc.msg} at line {exc.lineno} column "
                                  f"{exc.colno}", 400) from None

    @app.post("/api/submissions", status_code=201)
    async def api_submit(request: Request):
        payload = await read_json(request)
        # In a thread: the write waits for the database lock, not the event loop.
        entry = await run_in_threadpool(submit_self_reported, db, payload, accepted)
        return JSONResponse({"entry": entry_json(entry)}, status_code=201)

    def run_verification(entry_id: int, protocol: Protocol, env_id: str, root: Path,
                         workdir: Path) -> None:
        def step(done: int, total: int, ok: int) -> None:
            progress[entry_id] = (done, total, ok)

        try:
            outcome = run_worker(root, env_id, protocol, db.secret(), limits=limits,
                                 progress=step)
        except Exception as exc:  # the worker itself could not run: still recorded
            outcome = VerifyOutcome(failure=f"verification could not run: {exc}"[:2000])
        try:
            finish_verified(db, entry_id, protocol, outcome)
        except Exception as exc:
            try:
                db.finish_verification(entry_id, failure_reason=f"scoring failed: {exc}"[:2000])
            except Exception:  # no longer pending (e.g. swept as stale): nothing to record
                log.exception("could not record the outcome of entry %d", entry_id)
        finally:
            progress.pop(entry_id, None)
            with verifying_lock:
                verifying.discard(entry_id)
            shutil.rmtree(workdir, ignore_errors=True)

    async def accept_package(form) -> Entry:
        if verify_refusal is not None:
            raise SubmissionError(verify_refusal, 503)
        upload = form.get("package")
        if upload is None or not hasattr(upload, "read"):
            raise SubmissionError("attach the zipped policy package as the 'package' file "
                                  "field", 422)
        data = await upload.read()
        env_id = env_of(str(form.get("env") or ""))
        workdir = Path(tempfile.mkdtemp(dir=jobs_dir))
        try:
            root, sha = unpack_package(data, workdir)
            entry_id, protocol = await run_in_threadpool(
                start_verified,
                db, env_id=env_id, method=form.get("method"), url=form.get("url") or None,
                package_sha256=sha, accepted=accepted,
                protocol_version=form.get("protocol_version") or None)
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise
        with verifying_lock:
            verifying.add(entry_id)
        pool.submit(run_verification, entry_id, protocol, env_id, root, workdir)
        entry = db.get(entry_id)
        assert entry is not None
        return entry

    @app.post("/api/verifications", status_code=202)
    async def api_verify(request: Request):
        form = await request.form()
        entry = await accept_package(form)
        return JSONResponse({"entry": entry_json(entry)}, status_code=202)

    # -- HTML forms -----------------------------------------------------------------------

    def form_error(exc: SubmissionError, env_id: str | None) -> HTMLResponse:
        return render("error.html", status=exc.status, message=str(exc), env_id=env_id)

    def entry_page(entry: Any) -> RedirectResponse:
        """303 to the env's page with the new entry highlighted (post/redirect/get)."""
        return RedirectResponse(f"/env/{_task(entry.env_id)}?highlight={entry.id}"
                                f"#entry-{entry.id}", status_code=303)

    @app.post("/submit")
    async def form_submit(request: Request):
        env_id = None
        try:
            form = await request.form()
            env_id = env_of(str(form.get("env") or ""))
            docs: list[Any] = []
            payload: dict[str, Any] | None = None
            files = [f for f in form.getlist("results") if hasattr(f, "read")]
            if not files:
                raise SubmissionError("choose one or more results files (`contactbench eval "
                                      "--out`), one per condition", 422)
            for f in files:
                raw = await f.read()
                if not raw:
                    raise SubmissionError("choose one or more results files (`contactbench "
                                          "eval --out`), one per condition", 422)
                try:
                    parsed = json.loads(raw)
                except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                    raise SubmissionError(f"{str(f.filename)[:80]!r} is not valid JSON: "
                                          f"{exc}", 400) from None
                if isinstance(parsed, dict) and ("results" in parsed or "runs" in parsed):
                    if payload is not None or len(files) > 1:
                        raise SubmissionError("upload either one submission file or several "
                                              "results files, not both", 422)
                    payload = parsed
                elif isinstance(parsed, list):
                    docs.extend(parsed)
                else:
                    docs.append(parsed)
            if payload is None:
                seed = str(form.get("training_seed") or "0")
                if not seed.isdigit():
                    raise SubmissionError("training seed must be a whole number >= 0", 422)
                payload = {"training_seed": int(seed), "results": docs}
            payload = {**payload, "method": form.get("method"),
                       "url": form.get("url") or None}
            for d in (payload.get("results") or []):
                if isinstance(d, dict) and d.get("env_id") not in (None, env_id):
                    raise SubmissionError(f"these results are for {str(d.get('env_id'))[:60]!r}"
                                          f", not {env_id}; use that env's page", 422)
            entry = await run_in_threadpool(submit_self_reported, db, payload, accepted)
        except SubmissionError as exc:
            return form_error(exc, env_id)
        return entry_page(entry)

    @app.post("/verify")
    async def form_verify(request: Request):
        env_id = None
        try:
            form = await request.form()
            env_id = env_of(str(form.get("env") or ""))
            entry = await accept_package(form)
        except SubmissionError as exc:
            return form_error(exc, env_id)
        return entry_page(entry)

    @app.get("/healthz")
    def healthz():
        return {"ok": True}

    return app


__all__ = ["BodyLimitMiddleware", "create_app", "make_jobs_dir", "plot_png", "sweep_jobs_dirs",
           "unpack_package", "zip_package"]
