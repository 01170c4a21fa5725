"""The JSON API, the pages and the forms against a real SQLite file; every bad input case."""

from __future__ import annotations

import copy
import io
import json
import sqlite3
import stat
import warnings
import zipfile

import pytest

from contactbench.leaderboard.protocol import SMOKE, STANDARD
from contactbench.leaderboard.server import create_app, unpack_package
from contactbench.leaderboard.store import NewSubmission, Store
from contactbench.leaderboard.submissions import SubmissionError
from tests.leaderboard.lb_helpers import INSERT, PIVOT, make_docs, make_payload

with warnings.catch_warnings():
    warnings.simplefilter("ignore")   # starlette's note on httpx versions
    from fastapi.testclient import TestClient

LIMIT = 256 * 1024


@pytest.fixture
def client(db_url):
    app = create_app(db_url, protocols=(SMOKE.version, STANDARD.version), max_json_bytes=LIMIT,
                     max_package_bytes=LIMIT)
    with TestClient(app) as c:
        c.store = app.state.store
        r = c.post("/api/submissions", json=make_payload("baseline", [1, 1, 0, 1, 0, 0]))
        assert r.status_code == 201, r.text
        yield c


def _snapshot(store: Store) -> list:
    """Every row of every table, to prove a refused request wrote nothing."""
    path = store.url.split("///", 1)[1]
    con = sqlite3.connect(path)
    try:
        return [tuple(r) for t in ("lb_submissions", "lb_results", "lb_secrets")
                for r in con.execute(f"SELECT * FROM {t} ORDER BY 1")]
    finally:
        con.close()


# -- the happy path -----------------------------------------------------------------------


def test_submission_is_scored_from_episodes_and_ranked(client):
    r = client.post("/api/submissions", json=make_payload("better", [1, 1, 1, 1, 0, 1]))
    assert r.status_code == 201
    e = r.json()["entry"]
    # rates 1,1,1,1,0,1 -> sorted 0,1,1,1,1,1 -> IQM of the middle four = 1.0
    assert (e["iqm"], e["rank"], e["kind"], e["status"]) == (1.0, None, "self-reported",
                                                              "scored")
    listed = client.get("/api/entries", params={"env": INSERT}).json()
    assert listed["protocol_version"] == SMOKE.version
    assert [(x["method"], x["rank"]) for x in listed["entries"]] == [("better", 1),
                                                                       ("baseline", 2)]
    assert listed["entries"][1]["iqm"] == pytest.approx(0.5)
    assert listed["entries"][0]["url"] == "https://example.org/code"
    assert client.get("/api/entries", params={"env": PIVOT}).json()["entries"] == []
    # The short form of the env id works too; the stored docs never leave the server.
    short = client.get("/api/entries", params={"env": "Insert-v0"}).json()
    assert short["entries"] == listed["entries"]
    assert "max_penetration_m" not in json.dumps(listed)


def test_summary_is_not_trusted(client):
    payload = make_payload("liar", [0, 0, 0, 0, 0, 0])
    for d in payload["results"]:
        d["summary"]["success_rate"] = 1.0
    r = client.post("/api/submissions", json=payload)
    assert r.status_code == 422 and "summary does not match" in r.json()["detail"]


def test_several_training_seeds_use_the_runs_bootstrap(client):
    runs = [{"training_seed": s, "results": make_docs(INSERT, rates)}
            for s, rates in enumerate([[1, 1, 1, 1, 1, 1], [1, 1, 0, 1, 1, 1], [1, 0, 1, 1, 1, 1]])]
    r = client.post("/api/submissions", json={"method": "three-seeds", "runs": runs,
                                              "protocol_version": SMOKE.version})
    assert r.status_code == 201, r.text
    e = r.json()["entry"]
    assert e["training_seeds"] == 3 and e["ci_method"] == "runs"
    assert e["ci95"][0] <= e["iqm"] <= e["ci95"][1]


def test_standard_protocol_submission(client):
    payload = make_payload("std", [0.9, 0.5, 0.3, 0.8, 0.4, 0.2], protocol=STANDARD)
    r = client.post("/api/submissions", json=payload)
    assert r.status_code == 201, r.text
    e = r.json()["entry"]
    assert e["protocol_version"] == "1" and e["ci_method"] == "episodes"
    assert e["ci95"][0] < e["iqm"] < e["ci95"][1]
    got = client.get("/api/entries", params={"env": INSERT, "protocol_version": "1"}).json()
    assert [x["method"] for x in got["entries"]] == ["std"]


def test_protocols_endpoint_publishes_dev_seeds_not_the_secret(client):
    doc = client.get("/api/protocols").json()
    assert doc["current"] == SMOKE.version
    assert client.store.secret().hex() not in json.dumps(doc)
    assert doc["protocols"][0]["envs"][INSERT]["dev_seeds"] == SMOKE.env(INSERT).dev_seeds()


def test_page_shows_ranked_table_with_kind_date_link_and_plot(client):
    client.post("/api/submissions", json=make_payload("better", [1, 1, 1, 1, 0, 1]))
    page = client.get("/env/Insert-v0")
    assert page.status_code == 200
    html = page.text
    assert html.index("better") < html.index("baseline")
    assert 'data-rank="1"' in html and "self-reported" in html
    assert 'href="https://example.org/code"' in html and "1.000" in html
    assert "script-src" not in page.headers["content-security-policy"]   # no scripts at all
    png = client.get("/env/Insert-v0/plot.png")
    assert png.status_code == 200 and png.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert client.get("/").status_code == 200
    assert client.get("/env/Nope-v0").status_code == 404


# -- bad input: 4xx, a clear message, the database unchanged --------------------------------


def _schema_missing_episodes():
    p = make_payload("x1", [1] * 6)
    del p["results"][0]["episodes"]
    return p


def _wrong_type():
    p = make_payload("x2", [1] * 6)
    p["results"][2]["episodes"][0]["success"] = "yes"
    return p


def _unknown_env():
    p = make_payload("x3", [1] * 6)
    for d in p["results"]:
        d["env_id"] = "contactbench/Nope-v0"
    return p


def _missing_condition():
    p = make_payload("x4", [1] * 6)
    p["results"].pop()
    return p


def _not_dev_seeds():
    p = make_payload("x5", [1] * 6)
    p["results"][0]["episodes"][0]["seed"] = 12345
    return p


def _easier_env():
    p = make_payload("x6", [1] * 6)
    p["results"][1]["env_spec"]["kwargs"]["geometries"] = ["round_16"]
    return p


BAD_JSON = [
    ("wrong schema: no episodes", _schema_missing_episodes, 422, "episodes"),
    ("wrong schema: wrong type", _wrong_type, 422, "not a contactbench results file"),
    ("not an object", lambda: [1, 2, 3], 422, "JSON object"),
    ("unknown field", lambda: {**make_payload("x7", [1] * 6), "score": 1.0}, 422,
     "unknown field"),
    ("unknown env id", _unknown_env, 422, "unknown env id"),
    ("unknown protocol", lambda: {**make_payload("x8", [1] * 6), "protocol_version": "9"}, 422,
     "unknown protocol version"),
    ("missing condition", _missing_condition, 422, "missing ['test/wide']"),
    ("not the dev seeds", _not_dev_seeds, 422, "development seeds"),
    ("other env kwargs", _easier_env, 422, "fixes"),
    ("duplicate content", lambda: make_payload("renamed", [1, 1, 0, 1, 0, 0]), 409,
     "duplicate submission"),
    ("duplicate name", lambda: make_payload("BaseLine", [1, 1, 1, 1, 1, 1]), 409,
     "already on the"),
    ("html name", lambda: make_payload("<script>alert(1)</script>", [1] * 6), 422,
     "not allowed"),
    ("sql name", lambda: make_payload("x'); DROP TABLE lb_submissions;--", [1] * 6), 422,
     "not allowed"),
    ("path name", lambda: make_payload("../../etc/passwd", [1] * 6), 422, "not allowed"),
    ("empty name", lambda: make_payload("", [1] * 6), 422, "method name"),
    ("javascript url", lambda: {**make_payload("x9", [1] * 6), "url": "javascript:alert(1)"},
     422, "http"),
    ("quote in url", lambda: {**make_payload("x10", [1] * 6),
                              "url": 'https://a.org/"onmouseover="x'}, 422, "quotes"),
    ("bad training seed", lambda: {**make_payload("x11", [1] * 6), "training_seed": -1}, 422,
     "training_seed"),
]


@pytest.mark.parametrize(("case", "build", "status", "message"), BAD_JSON,
                         ids=[c[0] for c in BAD_JSON])
def test_bad_submission_is_refused_and_writes_nothing(client, case, build, status, message):
    before = _snapshot(client.store)
    r = client.post("/api/submissions", json=build())
    assert r.status_code == status, r.text
    assert message in r.json()["detail"]
    assert _snapshot(client.store) == before


@pytest.mark.parametrize(("body", "headers", "status", "message"), [
    (b'{"method": "x", "results": [', {}, 400, "malformed JSON"),
    (b"\xff\xfe", {}, 400, "malformed JSON"),
    (b"method=x", {"content-type": "application/x-www-form-urlencoded"}, 415, "application/json"),
], ids=["truncated", "not utf-8", "form body"])
def test_malformed_bodies_are_refused(client, body, headers, status, message):
    before = _snapshot(client.store)
    r = client.post("/api/submissions", content=body,
                    headers={"content-type": "application/json", **headers})
    assert r.status_code == status and message in r.json()["detail"]
    assert _snapshot(client.store) == before


def test_oversized_upload_is_refused_declared_or_chunked(client):
    before = _snapshot(client.store)
    payload = make_payload("huge", [1] * 6)
    payload["results"][0]["policy"]["name"] = "x" * 100
    big = json.dumps(payload).encode() + b" " * (LIMIT + 10)
    r = client.post("/api/submissions", content=big, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "too large" in r.json()["detail"]

    def chunks():          # no Content-Length: counted as it arrives
        for i in range(0, len(big), 32768):
            yield big[i:i + 32768]

    r = client.post("/api/submissions", content=chunks(),
                    headers={"content-type": "application/json"})
    assert r.status_code == 413
    assert _snapshot(client.store) == before


def test_unknown_env_and_version_on_reads(client):
    assert client.get("/api/entries", params={"env": "contactbench/Nope-v0"}).status_code == 404
    r = client.get("/api/entries", params={"env": INSERT, "protocol_version": "0"})
    assert r.status_code == 404 and "unknown protocol version" in r.json()["detail"]
    assert client.get("/api/entries").status_code == 422
    assert client.get("/api/entries/999").status_code == 404


def test_output_is_escaped_even_for_names_that_bypassed_validation(client):
    store: Store = client.store
    store.add(NewSubmission(env_id=INSERT, protocol_version=SMOKE.version,
                            method="<script>alert(1)</script>", url=None, kind="self-reported",
                            content_sha256="e" * 64, iqm=0.1, ci_low=0.0, ci_high=0.2,
                            ci_method="runs", n_runs=1))
    store.add(NewSubmission(env_id=INSERT, protocol_version=SMOKE.version, method="failing",
                            url=None, kind="verified", status="failed",
                            failure_reason='<img src=x onerror="alert(2)">',
                            content_sha256="f" * 64))
    html = client.get("/env/Insert-v0").text
    assert "<script>alert(1)" not in html and "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<img src=x" not in html and "&lt;img src=x onerror=" in html
    assert client.get("/").text.count("<script>") == 0


# -- the HTML forms -----------------------------------------------------------------------


def _files(docs):
    return [("results", (f"r{i}.json", json.dumps(d).encode(), "application/json"))
            for i, d in enumerate(docs)]


def test_form_submission_redirects_to_the_highlighted_entry(client):
    r = client.post("/submit", data={"env": INSERT, "method": "form-method",
                                     "url": "https://example.org/f", "training_seed": "0"},
                    files=_files(make_docs(INSERT, [1, 1, 1, 0, 0, 0])),
                    follow_redirects=False)
    assert r.status_code == 303, r.text
    listed = client.get("/api/entries", params={"env": INSERT}).json()["entries"]
    entry = next(e for e in listed if e["method"] == "form-method")
    assert r.headers["location"] == f"/env/Insert-v0?highlight={entry['id']}#entry-{entry['id']}"
    page = client.get(r.headers["location"]).text
    assert f'id="entry-{entry["id"]}" class="entry highlight"' in page


@pytest.mark.parametrize(("data", "docs", "status", "message"), [
    ({"method": "<b>x</b>"}, make_docs(INSERT, [1] * 6), 422, "not allowed"),
    ({"method": "ok"}, make_docs(PIVOT, [1] * 6), 422, "not contactbench/Insert-v0"),
    ({"method": "ok"}, make_docs(INSERT, [1] * 6)[:5], 422, "missing"),
    ({"method": "ok"}, [], 422, "choose one or more results files"),
    ({"method": "ok", "training_seed": "-3"}, make_docs(INSERT, [1] * 6), 422, "whole number"),
], ids=["html name", "other env", "missing condition", "no files", "bad seed"])
def test_bad_form_submission_shows_an_escaped_error_and_writes_nothing(client, data, docs,
                                                                       status, message):
    before = _snapshot(client.store)
    files = _files(docs) or [("results", ("empty.json", b"", "application/json"))]
    r = client.post("/submit", data={"env": INSERT, **data}, files=files)
    assert r.status_code == status
    assert "Nothing was stored" in r.text and message in r.text.replace("&#39;", "'")
    assert "<b>x</b>" not in r.text
    assert _snapshot(client.store) == before


def test_form_with_a_file_that_is_not_json(client):
    before = _snapshot(client.store)
    r = client.post("/submit", data={"env": INSERT, "method": "ok"},
                    files=[("results", ("r.json", b"{nope", "application/json"))])
    assert r.status_code == 400 and "not valid JSON" in r.text
    assert _snapshot(client.store) == before


# -- policy packages ----------------------------------------------------------------------


def _zip(entries: dict[str, bytes], links: tuple[str, ...] = ()) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
        for name in links:
            info = zipfile.ZipInfo(name)
            info.external_attr = (stat.S_IFLNK | 0o777) << 16
            zf.writestr(info, "/etc/passwd")
    return buf.getvalue()


MANIFEST = json.dumps({"entry_point": "policy.py:make"}).encode()


@pytest.mark.parametrize(("archive", "message"), [
    (_zip({"policy.json": MANIFEST, "../evil.py": b"x"}), "unsafe path"),
    (_zip({"policy.json": MANIFEST, "/abs.py": b"x"}), "unsafe path"),
    (_zip({"policy.json": MANIFEST}, links=("link",)), "unsafe path"),
    (_zip({"readme.txt": b"x"}), "no policy.json"),
    (b"not a zip", ".zip"),
], ids=["dotdot", "absolute", "symlink", "no manifest", "not a zip"])
def test_unsafe_packages_are_refused(tmp_path, archive, message):
    with pytest.raises(SubmissionError, match=message):
        unpack_package(archive, tmp_path)
    assert not (tmp_path.parent / "evil.py").exists()


def test_package_in_a_single_folder_is_found(tmp_path):
    root, sha = unpack_package(_zip({"pkg/policy.json": MANIFEST, "pkg/policy.py": b"x"}),
                               tmp_path)
    assert root == tmp_path / "pkg" and len(sha) == 64


def test_bad_verification_upload_writes_nothing(client):
    before = _snapshot(client.store)
    bad = _zip({"policy.json": MANIFEST, "../evil.py": b"x"})
    r = client.post("/api/verifications", data={"env": INSERT, "method": "v"},
                    files={"package": ("p.zip", bad, "application/zip")})
    assert r.status_code == 422 and "unsafe path" in r.json()["detail"]
    ok = _zip({"policy.json": MANIFEST})
    r = client.post("/api/verifications", data={"env": INSERT, "method": "<i>v</i>"},
                    files={"package": ("p.zip", ok, "application/zip")})
    assert r.status_code == 422
    r = client.post("/api/verifications", data={"env": INSERT, "method": "v"},
                    files={"package": ("p.zip", b"\0" * (LIMIT + 1), "application/zip")})
    assert r.status_code == 413
    assert _snapshot(client.store) == before


def test_payload_helpers_build_valid_docs():
    # The synthetic files are real results files (or every test above is moot).
    from contactbench.evaluation import validate_results

    for d in make_docs(INSERT, [1] * 6) + make_docs(PIVOT, [0.5] * 6, STANDARD):
        validate_results(copy.deepcopy(d))
