"""Submissions: the one path by which entries reach the store.

The server's ``POST /api/submissions``, its upload form, ``contactbench
leaderboard submit --db`` and ``seed`` all call :func:`submit_self_reported`;
verified entries go through :func:`start_verified` and
:func:`finish_verified`. Everything is checked before anything is written,
so bad input leaves the database as it was.

A self-reported submission payload (JSON)::

    {"method": "my-ppo",                 # required, see check_method
     "url": "https://github.com/me/x",   # optional code link (http/https)
     "protocol_version": "1",            # optional, the board's current version
     "training_seed": 0,                 # with "results": one training seed
     "results": [<results doc>, ...]}    # one `contactbench eval` file per condition

or, for several training seeds, ``"runs": [{"training_seed": 0, "results":
[...]}, ...]`` in place of ``training_seed`` and ``results``. Each run must
cover every condition of the protocol exactly once, on the protocol's
public development seeds with the protocol's env arguments.
"""

from __future__ import annotations

import hashlib
import json
import re
import shlex
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import urlsplit

from contactbench.evaluation import validate_results
from contactbench.leaderboard.protocol import EnvProtocol, Protocol, get_protocol
from contactbench.leaderboard.scoring import Aggregate, RunScores, aggregate, condition_score
from contactbench.leaderboard.store import (
    DuplicateSubmission,
    Entry,
    NewSubmission,
    ScoredResult,
    Store,
)

MAX_RUNS = 50
PAYLOAD_FIELDS = ("method", "url", "protocol_version", "training_seed", "results", "runs")
# Env kwargs every results file records that are not the protocol's to fix.
_PER_DOC_KWARGS = ("split", "perturbation", "obs_features", "action_mode", "render_mode")

_METHOD_RE = re.compile(r"[A-Za-z0-9](?:[A-Za-z0-9 ._+()\-]{0,62}[A-Za-z0-9)])?")
_URL_CHARS = re.compile(r"[A-Za-z0-9\-._~:/?#\[\]@!$&()*+,;=%]+")


class SubmissionError(ValueError):
    """Bad input, with the HTTP status the server answers with (4xx)."""

    def __init__(self, message: str, status: int = 422) -> None:
        super().__init__(message)
        self.status = status


def _kwargs_hint(env: EnvProtocol) -> str:
    """How the eval commands must pass the protocol's env kwargs."""
    if not env.env_kwargs:
        return ", without --env-kwargs"
    return f", with --env-kwargs {shlex.quote(env.env_kwargs_json())}"


def check_method(method: Any) -> str:
    """A method name that is safe in HTML, SQL and file paths, or ``SubmissionError``.

    Letters, digits, spaces and ``. _ + ( ) -``; starts with a letter or a
    digit; at most 64 characters; no ``..`` or ``--``. Everything is
    escaped on output anyway; the rule keeps names readable and rejects
    names built to be something else.
    """
    if not isinstance(method, str) or not method.strip():
        raise SubmissionError("pass a method name (a non-empty string), e.g. 'my-ppo'")
    if not _METHOD_RE.fullmatch(method) or ".." in method or "--" in method or \
            "  " in method:
        raise SubmissionError(
            f"method name {method[:80]!r} is not allowed: use 1-64 letters, digits, single "
            "spaces and . _ + ( ) -, starting with a letter or digit, without '..' or '--' "
            "(e.g. 'PPO+residual (v2)')")
    return method


def check_url(url: Any) -> str | None:
    """``None`` or an ``http(s)://host/...`` link of at most 300 characters."""
    if url is None or url == "":
        return None
    if not isinstance(url, str) or len(url) > 300 or not _URL_CHARS.fullmatch(url):
        raise SubmissionError("url must be an http(s) link of at most 300 characters without "
                              "spaces, quotes or angle brackets, e.g. https://github.com/me/repo")
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.netloc:
        raise SubmissionError(f"url must start with http:// or https:// and name a host; "
                              f"got {url[:80]!r}")
    return url


def resolve_protocol(version: Any, accepted: Sequence[str]) -> Protocol:
    """The protocol a submission names (default: the first accepted one)."""
    if version is None:
        version = accepted[0]
    if not isinstance(version, str) or version not in accepted:
        raise SubmissionError(f"unknown protocol version {version!r}; this leaderboard scores "
                              f"protocol_version {list(accepted)}")
    return get_protocol(version)


def _normalise(value: Any) -> Any:
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    return value


@dataclass(frozen=True)
class CheckedSubmission:
    """A payload that passed every check, scored, ready for :meth:`Store.add`."""

    protocol: Protocol
    env_id: str
    method: str
    url: str | None
    runs: tuple[RunScores, ...]
    docs: tuple[tuple[int, Mapping[str, Any]], ...]
    content_sha256: str
    score: Aggregate
    policy_name: str | None

    def new_submission(self, kind: str = "self-reported") -> NewSubmission:
        results = []
        for seed, doc in self.docs:
            c = condition_score(doc)
            results.append(ScoredResult(seed, c.key, c.successes, c.valid_episodes,
                                        c.episodes, doc))
        return NewSubmission(
            env_id=self.env_id, protocol_version=self.protocol.version, method=self.method,
            url=self.url, kind=kind, content_sha256=self.content_sha256,
            policy_name=self.policy_name, iqm=self.score.iqm, ci_low=self.score.ci_low,
            ci_high=self.score.ci_high, ci_method=self.score.ci_method,
            n_runs=self.score.n_runs, per_condition=self.score.per_condition, results=results)


def content_hash(env_id: str, docs: Sequence[tuple[int, Mapping[str, Any]]]) -> str:
    """SHA-256 of what a score depends on: env, training seeds, conditions, policy, episodes.

    Timings, versions and commits are left out, so re-running the same
    rollouts elsewhere is still a duplicate.
    """
    core = sorted(([seed, d["split"], d["perturbation"], d["policy"], d["episodes"]]
                   for seed, d in docs), key=lambda x: json.dumps(x, sort_keys=True))
    blob = json.dumps([env_id, core], sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


def _runs_of(payload: Mapping[str, Any]) -> list[tuple[int, list[Any]]]:
    if "runs" in payload and ("results" in payload or "training_seed" in payload):
        raise SubmissionError("pass either 'runs' or 'training_seed' + 'results', not both")
    if "runs" in payload:
        runs = payload["runs"]
        if not isinstance(runs, list) or not runs:
            raise SubmissionError("'runs' must be a non-empty list of "
                                  "{'training_seed': int, 'results': [results docs]}")
    else:
        if "results" not in payload:
            raise SubmissionError("the payload has no 'results': pass 'results' (a list of "
                                  "`contactbench eval` results docs) or 'runs'")
        runs = [{"training_seed": payload.get("training_seed", 0),
                 "results": payload["results"]}]
    if len(runs) > MAX_RUNS:
        raise SubmissionError(f"at most {MAX_RUNS} training seeds per submission; got "
                              f"{len(runs)}", 413)
    out: list[tuple[int, list[Any]]] = []
    for i, run in enumerate(runs):
        if not isinstance(run, dict) or set(run) - {"training_seed", "results"}:
            raise SubmissionError(f"runs[{i}] must be an object with 'training_seed' and "
                                  "'results' only")
        seed, docs = run.get("training_seed", 0), run.get("results")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise SubmissionError(f"runs[{i}]: training_seed must be an integer >= 0; "
                                  f"got {seed!r}")
        if not isinstance(docs, list) or not docs:
            raise SubmissionError(f"runs[{i}]: 'results' must be a non-empty list of results "
                                  "docs (the files `contactbench eval --out` writes)")
        out.append((seed, docs))
    seeds = [s for s, _ in out]
    if len(set(seeds)) != len(seeds):
        raise SubmissionError(f"training seeds must be distinct; got {seeds}")
    return out


def check_docs(protocol: Protocol, runs: Sequence[tuple[int, Sequence[Any]]],
               *, require_dev_seeds: bool = True) -> tuple[str, tuple[RunScores, ...]]:
    """Check results docs against the protocol; the env id and the per-run scores.

    Parameters
    ----------
    runs
        ``(training_seed, [results docs])`` per training seed.
    require_dev_seeds
        Self-reports must be on the public development seeds; verified runs
        (scored on hidden seeds) skip this check.
    """
    env_ids: set[str] = set()
    for i, (_, docs) in enumerate(runs):
        for j, doc in enumerate(docs):
            try:
                validate_results(doc)
            except ValueError as exc:
                raise SubmissionError(f"runs[{i}].results[{j}]: {exc}") from None
            env_ids.add(doc["env_id"])
    if len(env_ids) != 1:
        raise SubmissionError(f"all results of one submission must be on one env; got "
                              f"{sorted(env_ids)}")
    env_id = env_ids.pop()
    try:
        env = protocol.env(env_id)
    except ValueError as exc:
        raise SubmissionError(str(exc)) from None
    want_kwargs = {k: _normalise(v) for k, v in env.env_kwargs.items()}
    dev = sorted(env.dev_seeds())
    scored: list[RunScores] = []
    for i, (seed, docs) in enumerate(runs):
        by_key: dict[str, Mapping[str, Any]] = {}
        for j, doc in enumerate(docs):
            key = f"{doc['split']}/{doc['perturbation']}"
            if key in by_key:
                raise SubmissionError(f"runs[{i}] has two results for condition {key}; pass "
                                      "one results doc per condition")
            if doc["env_spec"].get("id", env_id) != env_id:
                raise SubmissionError(f"runs[{i}].results[{j}]: env_spec id "
                                      f"{doc['env_spec']['id']!r} disagrees with the file's "
                                      f"env_id {env_id!r}")
            kwargs = dict(doc["env_spec"].get("kwargs", {}))
            if kwargs.get("split", doc["split"]) != doc["split"] or \
                    kwargs.get("perturbation", doc["perturbation"]) != doc["perturbation"]:
                raise SubmissionError(f"runs[{i}].results[{j}]: env_spec kwargs disagree with "
                                      "the file's split / perturbation")
            extra = {k: _normalise(v) for k, v in kwargs.items() if k not in _PER_DOC_KWARGS}
            if extra != want_kwargs:
                raise SubmissionError(
                    f"runs[{i}].results[{j}] ({key}) was made with env arguments {extra}; "
                    f"protocol {protocol.version} fixes {want_kwargs} (run the protocol's "
                    f"`contactbench eval` commands{_kwargs_hint(env)})")
            if require_dev_seeds and sorted(e["seed"] for e in doc["episodes"]) != dev:
                raise SubmissionError(
                    f"runs[{i}].results[{j}] ({key}) is not on the protocol's development "
                    f"seeds: protocol {protocol.version} wants {env.episodes_per_condition} "
                    f"episodes from --seed {env.dev_seed}, i.e. `contactbench eval --env "
                    f"{env_id} --split {doc['split']} --perturbation {doc['perturbation']} "
                    f"--episodes {env.episodes_per_condition} --seed {env.dev_seed}`")
            by_key[key] = doc
        missing = [c.key for c in protocol.conditions if c.key not in by_key]
        unknown = sorted(set(by_key) - {c.key for c in protocol.conditions})
        if missing or unknown:
            raise SubmissionError(
                f"runs[{i}] (training seed {seed}) must cover every condition of protocol "
                f"{protocol.version} once: missing {missing}" +
                (f", not in the protocol {unknown}" if unknown else "") +
                "; `GET /api/protocols` lists the eval commands")
        scored.append(RunScores(seed, tuple(condition_score(by_key[c.key])
                                            for c in protocol.conditions)))
    return env_id, tuple(scored)


def check_payload(payload: Any, accepted: Sequence[str]) -> CheckedSubmission:
    """Validate and score a self-reported payload without touching the store."""
    if not isinstance(payload, dict):
        raise SubmissionError("the submission must be a JSON object: {\"method\": ..., "
                              "\"url\": ..., \"training_seed\": 0, \"results\": [...]}")
    unknown = sorted(set(payload) - set(PAYLOAD_FIELDS))
    if unknown:
        raise SubmissionError(f"unknown field(s) {unknown}; a submission has "
                              f"{list(PAYLOAD_FIELDS)}")
    method = check_method(payload.get("method"))
    url = check_url(payload.get("url"))
    protocol = resolve_protocol(payload.get("protocol_version"), accepted)
    runs = _runs_of(payload)
    env_id, scored = check_docs(protocol, runs)
    docs = tuple((seed, doc) for seed, ds in runs for doc in ds)
    names = {d["policy"]["name"] for _, d in docs}
    return CheckedSubmission(protocol, env_id, method, url, scored, docs,
                             content_hash(env_id, docs), aggregate(scored),
                             next(iter(names)) if len(names) == 1 else None)


def submit_self_reported(store: Store, payload: Any, accepted: Sequence[str]) -> Entry:
    """Check, score and store a self-reported payload; the stored entry.

    Raises
    ------
    SubmissionError
        4xx-worthy bad input (status 409 for a duplicate); nothing is written.
    """
    checked = check_payload(payload, accepted)
    try:
        entry_id = store.add(checked.new_submission())
    except DuplicateSubmission as exc:
        raise SubmissionError(str(exc), 409) from None
    entry = store.get(entry_id)
    assert entry is not None
    return entry


def start_verified(store: Store, *, env_id: str, method: Any, url: Any, package_sha256: str,
                   accepted: Sequence[str], protocol_version: Any = None) -> tuple[int, Protocol]:
    """Reserve a pending verified entry (checks name, url, env, protocol, duplicates)."""
    method = check_method(method)
    url = check_url(url)
    protocol = resolve_protocol(protocol_version, accepted)
    try:
        protocol.env(env_id)
    except ValueError as exc:
        raise SubmissionError(str(exc)) from None
    sub = NewSubmission(env_id=env_id, protocol_version=protocol.version, method=method,
                        url=url, kind="verified", status="pending",
                        content_sha256=hashlib.sha256(
                            f"verified/{env_id}/{package_sha256}".encode()).hexdigest())
    try:
        return store.add(sub), protocol
    except DuplicateSubmission as exc:
        raise SubmissionError(str(exc), 409) from None


def finish_verified(store: Store, entry_id: int, protocol: Protocol, outcome) -> Entry:
    """Record a :class:`~contactbench.leaderboard.verify.VerifyOutcome` on a pending entry."""
    if outcome.failure is not None:
        store.finish_verification(entry_id, failure_reason=outcome.failure,
                                  policy_name=outcome.policy_name)
    else:
        runs = [(0, list(outcome.docs))]
        _, scored = check_docs(protocol, runs, require_dev_seeds=False)
        score = aggregate(scored)
        results = []
        for doc in outcome.docs:
            c = condition_score(doc)
            results.append(ScoredResult(0, c.key, c.successes, c.valid_episodes, c.episodes,
                                        doc))
        store.finish_verification(entry_id, results=results, iqm=score.iqm,
                                  ci=(score.ci_low, score.ci_high), ci_method=score.ci_method,
                                  n_runs=score.n_runs, per_condition=score.per_condition,
                                  policy_name=outcome.policy_name)
    entry = store.get(entry_id)
    assert entry is not None
    return entry


__all__ = ["PAYLOAD_FIELDS", "CheckedSubmission", "SubmissionError", "check_docs",
           "check_method", "check_payload", "check_url", "content_hash", "finish_verified",
           "resolve_protocol", "start_verified", "submit_self_reported"]
