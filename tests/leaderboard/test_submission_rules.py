"""Submission rules: each check's accept / refuse boundary and its named reason, and scoring.

Everything here runs on the one-episode smoke protocol (fast, hand-countable
scores) except where the standard protocol's empty env kwargs matter; the store
tests use a real SQLite file.
"""

from __future__ import annotations

import copy
import hashlib
import json
from types import SimpleNamespace

import pytest
from sqlalchemy import select
from sqlalchemy.orm import Session

from contactbench.leaderboard.protocol import CONDITIONS, SMOKE, STANDARD, Protocol
from contactbench.leaderboard.scoring import RunScores
from contactbench.leaderboard.store import ResultRow, ScoredResult, Store, SubmissionRow
from contactbench.leaderboard.submissions import (
    MAX_RUNS,
    SubmissionError,
    _kwargs_hint,
    _normalise,
    _runs_of,
    check_docs,
    check_method,
    check_payload,
    check_url,
    content_hash,
    finish_verified,
    resolve_protocol,
    start_verified,
    submit_self_reported,
)
from tests.leaderboard.lb_helpers import INSERT, PIVOT, make_docs, make_payload

ACCEPTED = [SMOKE.version]
# One episode per condition: rates are 0 or 1. Sorted 0 0 1 1 1 1, one cut at each
# end -> IQM mean(0, 1, 1, 1) = 0.75; every bootstrap draw is the same: CI (.75, .75).
RATES = [1, 0, 1, 1, 0, 1]
PER_CONDITION = {"train/none": 1.0, "train/narrow": 0.0, "train/wide": 1.0, "test/none": 1.0,
                 "test/narrow": 0.0, "test/wide": 1.0}
SMOKE_HINT = ", with --env-kwargs '{\"geometries\":[\"rect_12\"]}'"


def _refused(fn, *args, **kw) -> SubmissionError:
    with pytest.raises(SubmissionError) as err:
        fn(*args, **kw)
    return err.value


# -- method names and links ----------------------------------------------------------------

@pytest.mark.parametrize("name", ["a", "7", "PPO+residual (v2)", "my-ppo", "x.y_z", "a b",
                                  "a" * 64, "PPO (v2)"])
def test_allowed_method_names_come_back_unchanged(name):
    assert check_method(name) == name


@pytest.mark.parametrize("name", [None, 5, "", "   "])
def test_a_missing_method_name_is_asked_for(name):
    err = _refused(check_method, name)
    assert str(err) == "pass a method name (a non-empty string), e.g. 'my-ppo'"
    assert err.status == 422


@pytest.mark.parametrize("name", ["a" * 65, "-a", "a.", "a..b", "a--b", "a  b", "a<b", " a",
                                  "(a)", "a\nb"])
def test_bad_method_names_are_refused_with_the_rule(name):
    err = _refused(check_method, name)
    assert str(err) == (
        f"method name {name!r} is not allowed: use 1-64 letters, digits, single spaces and "
        ". _ + ( ) -, starting with a letter or digit, without '..' or '--' "
        "(e.g. 'PPO+residual (v2)')")


def test_a_long_bad_method_name_is_quoted_to_80_characters():
    name = "-" + "b" * 99
    assert f"method name {name[:80]!r} is not allowed" in str(_refused(check_method, name))
    assert name[:81] not in str(_refused(check_method, name))


def test_urls_none_empty_or_http():
    assert check_url(None) is None
    assert check_url("") is None
    assert check_url("https://github.com/me/x") == "https://github.com/me/x"
    assert check_url("http://h") == "http://h"
    ok = "https://e.org/" + "a" * 286                       # 14 + 286 = 300 characters
    assert len(ok) == 300 and check_url(ok) == ok


URL_RULE = ("url must be an http(s) link of at most 300 characters without spaces, quotes or "
            "angle brackets, e.g. https://github.com/me/repo")


@pytest.mark.parametrize("url", [5, b"https://x", "https://e.org/" + "a" * 287,
                                 "https://e.org/a b", "https://e.org/\"x\"", "https://e.org/<b>"])
def test_bad_url_text_is_refused(url):
    assert str(_refused(check_url, url)) == URL_RULE


@pytest.mark.parametrize("url", ["ftp://e.org/x", "javascript:alert(1)", "https://", "e.org/x",
                                 "https:///path"])
def test_a_url_without_http_scheme_and_host_is_refused(url):
    assert str(_refused(check_url, url)) == (
        f"url must start with http:// or https:// and name a host; got {url!r}")


def test_a_long_url_is_quoted_to_80_characters():
    url = "ftp://e.org/" + "c" * 200
    msg = str(_refused(check_url, url))
    assert msg.endswith(f"got {url[:80]!r}")


# -- protocol versions ---------------------------------------------------------------------

def test_the_default_protocol_is_the_first_accepted():
    assert resolve_protocol(None, ["smoke-1", "1"]) is SMOKE
    assert resolve_protocol(None, ("1", "smoke-1")) is STANDARD
    assert resolve_protocol("1", ["smoke-1", "1"]) is STANDARD


@pytest.mark.parametrize("version", ["7", 1, "1"])
def test_an_unaccepted_protocol_version_is_refused(version):
    err = _refused(resolve_protocol, version, ("smoke-1",))
    assert str(err) == (f"unknown protocol version {version!r}; this leaderboard scores "
                        "protocol_version ['smoke-1']")


# -- helpers -------------------------------------------------------------------------------

def test_normalise_turns_tuples_into_lists_all_the_way_down():
    out = _normalise((1, ["a", ("b", (2,))], {"k": (3,)}))
    assert out == [1, ["a", ["b", [2]]], {"k": (3,)}]
    assert type(out[1][1]) is list and type(out[1][1][1]) is list
    assert _normalise("ab") == "ab" and _normalise(None) is None


def test_kwargs_hint_names_the_env_kwargs_or_their_absence():
    assert _kwargs_hint(SMOKE.env(INSERT)) == SMOKE_HINT
    assert _kwargs_hint(STANDARD.env(INSERT)) == ", without --env-kwargs"


def _doc(seed_split: tuple[int, str, str], name: str = "p") -> tuple[int, dict]:
    seed, split, perturbation = seed_split
    return seed, {"split": split, "perturbation": perturbation,
                  "policy": {"name": name, "action_mode": "residual"},
                  "episodes": [{"seed": 3, "success": True}], "timing": {"wall_s": seed}}


def test_content_hash_of_a_blob_written_out_by_hand():
    docs = [_doc((9, "train", "none")), _doc((10, "test", "wide"))]
    # Sorted by their JSON text: "[10, ..." < "[9, ..."; dict keys sorted; no spaces.
    blob = ('["contactbench/Insert-v0",[[10,"test","wide",{"action_mode":"residual","name":"p"},'
            '[{"seed":3,"success":true}]],[9,"train","none",{"action_mode":"residual",'
            '"name":"p"},[{"seed":3,"success":true}]]]]')
    want = hashlib.sha256(blob.encode()).hexdigest()
    assert content_hash(INSERT, docs) == want
    assert content_hash(INSERT, docs[::-1]) == want              # order does not matter


def test_content_hash_ignores_timing_but_not_what_the_score_depends_on():
    docs = [_doc((0, "train", "none"))]
    base = content_hash(INSERT, docs)
    retimed = [(0, {**docs[0][1], "timing": {"wall_s": 99}, "versions": {"x": "2"}})]
    assert content_hash(INSERT, retimed) == base
    assert content_hash(PIVOT, docs) != base
    assert content_hash(INSERT, [_doc((1, "train", "none"))]) != base
    assert content_hash(INSERT, [_doc((0, "test", "none"))]) != base
    assert content_hash(INSERT, [_doc((0, "train", "wide"))]) != base
    assert content_hash(INSERT, [_doc((0, "train", "none"), name="q")]) != base


def test_content_hash_does_not_depend_on_key_order_within_a_doc():
    # Same seed and condition (only a direct call can tie): the policy objects decide the
    # order, compared as sorted JSON, '{"a": 1, "z": 1}' < '{"b": 0}', whatever order
    # the first one's keys came in.
    def doc(policy: dict) -> tuple[int, dict]:
        return 0, {"split": "train", "perturbation": "none", "policy": policy, "episodes": []}

    blob = '["e",[[0,"train","none",{"a":1,"z":1},[]],[0,"train","none",{"b":0},[]]]]'
    want = hashlib.sha256(blob.encode()).hexdigest()
    assert content_hash("e", [doc({"z": 1, "a": 1}), doc({"b": 0})]) == want
    assert content_hash("e", [doc({"a": 1, "z": 1}), doc({"b": 0})]) == want
    assert content_hash("e", [doc({"b": 0}), doc({"z": 1, "a": 1})]) == want


# -- the payload's runs --------------------------------------------------------------------

def test_one_run_payload_defaults_to_training_seed_0():
    assert _runs_of({"results": [{"a": 1}]}) == [(0, [{"a": 1}])]
    assert _runs_of({"training_seed": 4, "results": [{}]}) == [(4, [{}])]
    assert _runs_of({"runs": [{"results": [{}]}, {"training_seed": 2, "results": [{}, {}]}]}) \
        == [(0, [{}]), (2, [{}, {}])]


def test_fifty_runs_are_accepted_and_fifty_one_refused_as_too_large():
    assert MAX_RUNS == 50
    runs = [{"training_seed": i, "results": [{}]} for i in range(51)]
    assert len(_runs_of({"runs": runs[:50]})) == 50
    err = _refused(_runs_of, {"runs": runs})
    assert (str(err), err.status) == ("at most 50 training seeds per submission; got 51", 413)


@pytest.mark.parametrize(("payload", "message"), [
    ({"runs": [], "results": []}, "pass either 'runs' or 'training_seed' + 'results', not both"),
    ({"runs": [], "training_seed": 0},
     "pass either 'runs' or 'training_seed' + 'results', not both"),
    ({"runs": []}, "'runs' must be a non-empty list of "
                   "{'training_seed': int, 'results': [results docs]}"),
    ({"runs": {"training_seed": 0}}, "'runs' must be a non-empty list of "
                                     "{'training_seed': int, 'results': [results docs]}"),
    ({"training_seed": 0}, "the payload has no 'results': pass 'results' (a list of "
                           "`contactbench eval` results docs) or 'runs'"),
    ({"runs": [{"results": [{}]}, [1]]},
     "runs[1] must be an object with 'training_seed' and 'results' only"),
    ({"runs": [{"results": [{}]}, {"results": [{}], "method": "x"}]},
     "runs[1] must be an object with 'training_seed' and 'results' only"),
    ({"training_seed": True, "results": [{}]},
     "runs[0]: training_seed must be an integer >= 0; got True"),
    ({"training_seed": "1", "results": [{}]},
     "runs[0]: training_seed must be an integer >= 0; got '1'"),
    ({"runs": [{"results": [{}]}, {"training_seed": -1, "results": [{}]}]},
     "runs[1]: training_seed must be an integer >= 0; got -1"),
    ({"training_seed": 1.0, "results": [{}]},
     "runs[0]: training_seed must be an integer >= 0; got 1.0"),
    ({"results": []}, "runs[0]: 'results' must be a non-empty list of results docs (the files "
                      "`contactbench eval --out` writes)"),
    ({"runs": [{"results": [{}]}, {"training_seed": 1, "results": {"a": 1}}]},
     "runs[1]: 'results' must be a non-empty list of results docs (the files "
     "`contactbench eval --out` writes)"),
    ({"runs": [{"training_seed": 1}]}, "runs[0]: 'results' must be a non-empty list of results "
                                       "docs (the files `contactbench eval --out` writes)"),
    ({"runs": [{"results": [{}]}, {"training_seed": 1, "results": [{}]},
               {"results": [{}]}]}, "training seeds must be distinct; got [0, 1, 0]"),
])
def test_malformed_runs_are_refused_with_the_reason(payload, message):
    err = _refused(_runs_of, payload)
    assert (str(err), err.status) == (message, 422)


# -- results docs against the protocol -----------------------------------------------------

def test_check_docs_scores_each_run_in_protocol_order():
    docs = make_docs(INSERT, RATES)
    other = make_docs(INSERT, [0, 1, 1, 0, 0, 0])
    env_id, runs = check_docs(SMOKE, [(4, docs[::-1]), (2, other)])
    assert env_id == INSERT
    assert [r.training_seed for r in runs] == [4, 2]
    assert [c.key for c in runs[0].conditions] == [c.key for c in CONDITIONS]
    assert [c.successes for c in runs[0].conditions] == RATES
    assert [c.successes for c in runs[1].conditions] == [0, 1, 1, 0, 0, 0]
    assert type(runs) is tuple and isinstance(runs[0], RunScores)


def test_verified_docs_may_be_on_other_seeds_self_reports_may_not():
    docs = make_docs(INSERT, RATES, seeds=[424242])
    _, (run,) = check_docs(SMOKE, [(0, docs)], require_dev_seeds=False)
    assert [c.successes for c in run.conditions] == RATES
    err = _refused(check_docs, SMOKE, [(0, docs)])
    assert str(err) == (
        "runs[0].results[0] (train/none) is not on the protocol's development seeds: protocol "
        "smoke-1 wants 1 episodes from --seed 0, i.e. `contactbench eval --env "
        "contactbench/Insert-v0 --split train --perturbation none --episodes 1 --seed 0`")


def test_an_invalid_results_doc_is_named_by_run_and_position():
    good = make_docs(INSERT, RATES)
    bad = make_docs(INSERT, RATES)
    del bad[2]["policy"]
    err = _refused(check_docs, SMOKE, [(0, good), (1, bad)])
    assert str(err).startswith("runs[1].results[2]: not a contactbench results file: at ")
    assert "'policy' is a required property" in str(err)


def test_results_of_two_envs_or_an_unknown_env_are_refused():
    mixed = make_docs(INSERT, RATES)[:3] + make_docs(PIVOT, RATES)[3:]
    assert str(_refused(check_docs, SMOKE, [(0, mixed)])) == (
        "all results of one submission must be on one env; got ['contactbench/Insert-v0', "
        "'contactbench/Pivot-v0']")
    runs = [(0, make_docs(INSERT, RATES)), (1, make_docs(PIVOT, RATES))]
    assert "on one env" in str(_refused(check_docs, SMOKE, runs))
    nope = make_docs(INSERT, RATES)
    for d in nope:
        d["env_id"] = "contactbench/Nope-v0"
    err = _refused(check_docs, SMOKE, [(0, nope)])
    assert (str(err), err.status) == (
        "unknown env id 'contactbench/Nope-v0' for protocol smoke-1; pass one of "
        "['contactbench/Insert-v0', 'contactbench/Pivot-v0']", 422)


def test_two_docs_of_one_condition_are_refused():
    docs = make_docs(INSERT, RATES)
    docs[3] = copy.deepcopy(docs[0])
    assert str(_refused(check_docs, SMOKE, [(0, make_docs(INSERT, RATES)), (5, docs)])) == (
        "runs[1] has two results for condition train/none; pass one results doc per condition")


@pytest.mark.parametrize(("field", "value"), [("split", "test"), ("perturbation", "wide")])
def test_env_spec_kwargs_must_agree_with_the_file(field, value):
    docs = make_docs(INSERT, RATES)
    docs[1]["env_spec"]["kwargs"][field] = value          # docs[1] is train/narrow
    assert str(_refused(check_docs, SMOKE, [(0, docs)])) == (
        "runs[0].results[1]: env_spec kwargs disagree with the file's split / perturbation")


def test_env_spec_id_must_agree_with_the_files_env_id():
    docs = make_docs(INSERT, RATES)
    docs[2]["env_spec"]["id"] = "contactbench/Pivot-v0"
    assert str(_refused(check_docs, SMOKE, [(0, docs)])) == (
        "runs[0].results[2]: env_spec id 'contactbench/Pivot-v0' disagrees with the file's "
        "env_id 'contactbench/Insert-v0'")


def test_env_spec_without_split_kwargs_or_without_kwargs_is_accepted():
    docs = make_docs(INSERT, RATES)
    for d in docs:
        del d["env_spec"]["kwargs"]["split"], d["env_spec"]["kwargs"]["perturbation"]
    docs[0]["env_spec"]["kwargs"]["render_mode"] = None    # the runner's, not the protocol's
    _, (run,) = check_docs(SMOKE, [(0, docs)])
    assert [c.successes for c in run.conditions] == RATES
    std = make_docs(INSERT, [0.5] * 6, STANDARD)
    for d in std:
        del d["env_spec"]["kwargs"]
    _, (run,) = check_docs(STANDARD, [(0, std)])
    assert [c.successes for c in run.conditions] == [25] * 6


def test_docs_made_with_other_env_kwargs_are_refused_with_the_protocol_s():
    docs = make_docs(INSERT, RATES)
    docs[3]["env_spec"]["kwargs"]["geometries"] = ["rect_16"]
    assert str(_refused(check_docs, SMOKE, [(0, docs)])) == (
        "runs[0].results[3] (test/none) was made with env arguments {'geometries': "
        "['rect_16']}; protocol smoke-1 fixes {'geometries': ['rect_12']} (run the "
        f"protocol's `contactbench eval` commands{SMOKE_HINT})")
    std = make_docs(INSERT, [0.5] * 6, STANDARD)
    std[0]["env_spec"]["kwargs"]["geometries"] = ["rect_12"]
    assert str(_refused(check_docs, STANDARD, [(0, std)])) == (
        "runs[0].results[0] (train/none) was made with env arguments {'geometries': "
        "['rect_12']}; protocol 1 fixes {} (run the protocol's `contactbench eval` commands, "
        "without --env-kwargs)")


def test_a_run_missing_a_condition_is_refused_naming_it():
    docs = make_docs(INSERT, RATES)
    del docs[5], docs[0]
    assert str(_refused(check_docs, SMOKE, [(0, make_docs(INSERT, RATES)), (3, docs)])) == (
        "runs[1] (training seed 3) must cover every condition of protocol smoke-1 once: "
        "missing ['train/none', 'test/wide']; `GET /api/protocols` lists the eval commands")


def test_a_condition_outside_the_protocol_is_refused_naming_it():
    five = Protocol("five", "no test/wide", SMOKE.envs, CONDITIONS[:5])
    docs = make_docs(INSERT, RATES)
    assert str(_refused(check_docs, five, [(0, docs)])) == (
        "runs[0] (training seed 0) must cover every condition of protocol five once: "
        "missing [], not in the protocol ['test/wide']; `GET /api/protocols` lists the eval "
        "commands")
    _, (run,) = check_docs(five, [(0, docs[:5])])
    assert len(run.conditions) == 5


# -- whole payloads ------------------------------------------------------------------------

def test_a_payload_must_be_an_object_with_known_fields():
    assert str(_refused(check_payload, [1], ACCEPTED)) == (
        'the submission must be a JSON object: {"method": ..., "url": ..., "training_seed": 0, '
        '"results": [...]}')
    payload = make_payload("m", RATES)
    payload.update(zzz=1, extra=2)
    assert str(_refused(check_payload, payload, ACCEPTED)) == (
        "unknown field(s) ['extra', 'zzz']; a submission has ['method', 'url', "
        "'protocol_version', 'training_seed', 'results', 'runs']")


@pytest.mark.parametrize(("field", "value", "start"), [
    ("method", "a--b", "method name 'a--b' is not allowed"),
    ("url", "ftp://x", "url must start with http:// or https://"),
    ("protocol_version", "1", "unknown protocol version '1'"),
])
def test_payload_fields_go_through_their_checks(field, value, start):
    payload = make_payload("m", RATES)
    payload[field] = value
    assert str(_refused(check_payload, payload, ACCEPTED)).startswith(start)


def test_a_checked_payload_is_scored_by_hand():
    payload = make_payload("my-ppo", RATES)
    del payload["protocol_version"]                           # the first accepted one
    c = check_payload(payload, ACCEPTED)
    assert (c.protocol, c.env_id, c.method, c.url) == (SMOKE, INSERT, "my-ppo",
                                                       "https://example.org/code")
    assert c.docs == tuple((0, d) for d in payload["results"])
    assert c.content_sha256 == content_hash(INSERT, c.docs)
    assert c.policy_name == "synthetic"
    assert [x.successes for x in c.runs[0].conditions] == RATES
    s = c.score
    assert (s.iqm, s.ci_low, s.ci_high, s.ci_method, s.n_runs) == (0.75, 0.75, 0.75,
                                                                   "episodes", 1)
    assert dict(s.per_condition) == PER_CONDITION
    no_url = make_payload("m", RATES)
    del no_url["url"]
    assert check_payload(no_url, ACCEPTED).url is None


def test_mixed_policy_names_store_no_policy_name():
    payload = make_payload("m", RATES)
    payload["results"][2]["policy"]["name"] = "other"
    assert check_payload(payload, ACCEPTED).policy_name is None


def test_a_several_seed_payload_is_flattened_in_run_order():
    a, b = make_docs(INSERT, RATES), make_docs(INSERT, [1, 1, 1, 1, 0, 0])
    c = check_payload({"method": "m", "runs": [{"training_seed": 7, "results": a},
                                               {"training_seed": 1, "results": b}]}, ACCEPTED)
    assert c.docs == tuple([(7, d) for d in a] + [(1, d) for d in b])
    assert [r.training_seed for r in c.runs] == [7, 1]
    # Matrix rows 1 0 1 1 0 1 / 1 1 1 1 0 0 -> means 1 .5 1 1 0 .5 per condition; IQM of the
    # 12 entries (4 zeros, 8 ones), 3 cut at each end -> 1 zero + 5 ones of 6 -> 5/6.
    assert c.score.ci_method == "runs" and c.score.n_runs == 2
    assert c.score.iqm == pytest.approx(5 / 6)
    assert dict(c.score.per_condition) == {"train/none": 1.0, "train/narrow": 0.5,
                                           "train/wide": 1.0, "test/none": 1.0,
                                           "test/narrow": 0.0, "test/wide": 0.5}
    sub = c.new_submission()
    assert [(r.training_seed, r.condition) for r in sub.results][5:7] == [(7, "test/wide"),
                                                                           (1, "train/none")]


def test_new_submission_carries_every_score_field():
    c = check_payload(make_payload("my-ppo", RATES), ACCEPTED)
    sub = c.new_submission()
    assert (sub.env_id, sub.protocol_version, sub.method, sub.url, sub.kind) == (
        INSERT, "smoke-1", "my-ppo", "https://example.org/code", "self-reported")
    assert (sub.content_sha256, sub.policy_name) == (c.content_sha256, "synthetic")
    assert (sub.iqm, sub.ci_low, sub.ci_high, sub.ci_method, sub.n_runs) == (
        0.75, 0.75, 0.75, "episodes", 1)
    assert dict(sub.per_condition) == PER_CONDITION
    assert sub.status == "scored"
    docs = make_payload("my-ppo", RATES)["results"]
    assert sub.results == [ScoredResult(0, k.key, r, 1, 1, d)
                           for k, r, d in zip(CONDITIONS, RATES, docs, strict=True)]
    assert c.new_submission("verified").kind == "verified"


def test_new_submission_counts_invalid_episodes_apart():
    payload = make_payload("m", RATES, protocol=STANDARD)
    # 50 episodes of train/none: 45 successes first, then 5 failures; mark the first 10
    # invalid -> 35 valid successes of 40 valid episodes, 50 in all.
    payload["results"][0] = make_docs(INSERT, [0.9] * 6, STANDARD,
                                      invalid=[True] * 10 + [False] * 40)[0]
    c = check_payload(payload, [STANDARD.version])
    first = c.new_submission().results[0]
    assert (first.training_seed, first.condition, first.successes, first.valid_episodes,
            first.episodes) == (0, "train/none", 35, 40, 50)


# -- the store -----------------------------------------------------------------------------

def _row(store: Store, entry_id: int) -> SubmissionRow:
    with Session(store.engine) as s:
        row = s.get(SubmissionRow, entry_id)
        s.expunge(row)
        return row


def _results(store: Store, entry_id: int) -> list[tuple]:
    with Session(store.engine) as s:
        rows = s.scalars(select(ResultRow).where(ResultRow.submission_id == entry_id)
                         .order_by(ResultRow.id)).all()
        return [(r.training_seed, r.condition, r.successes, r.valid_episodes, r.episodes)
                for r in rows]


def test_a_self_report_is_stored_scored_and_a_duplicate_refused_with_409(db_url):
    store = Store(db_url)
    payload = make_payload("my-ppo", RATES)
    entry = submit_self_reported(store, payload, ACCEPTED)
    assert (entry.id, entry.method, entry.kind, entry.status) == (1, "my-ppo", "self-reported",
                                                                  "scored")
    assert (entry.iqm, entry.ci_low, entry.ci_high, entry.n_runs) == (0.75, 0.75, 0.75, 1)
    assert dict(entry.per_condition) == PER_CONDITION
    assert _results(store, 1) == [(0, c.key, r, 1, 1) for c, r in zip(CONDITIONS, RATES,
                                                                        strict=True)]
    before = store.counts()
    again = make_payload("other-name", RATES)
    err = _refused(submit_self_reported, store, again, ACCEPTED)
    assert (str(err), err.status) == ("duplicate submission: the same results are already on "
                                      "the board as entry 1 ('my-ppo')", 409)
    bad = make_payload("x", RATES)
    bad["results"].pop()
    assert _refused(submit_self_reported, store, bad, ACCEPTED).status == 422
    assert store.counts() == before
    store.close()


def test_a_verified_entry_is_reserved_pending_with_its_package_hash(db_url):
    store = Store(db_url)
    entry_id, protocol = start_verified(store, env_id=INSERT, method="v-ppo",
                                        url="https://e.org/p", package_sha256="ab12",
                                        accepted=["smoke-1", "1"])
    assert protocol is SMOKE
    row = _row(store, entry_id)
    assert (row.env_id, row.protocol_version, row.method, row.url, row.kind, row.status) == (
        INSERT, "smoke-1", "v-ppo", "https://e.org/p", "verified", "pending")
    assert row.content_sha256 == hashlib.sha256(b"verified/contactbench/Insert-v0/ab12"
                                                ).hexdigest()
    err = _refused(start_verified, store, env_id=INSERT, method="v-ppo-2", url=None,
                   package_sha256="ab12", accepted=ACCEPTED)
    assert err.status == 409 and str(err).startswith("duplicate submission")
    sid, std = start_verified(store, env_id=PIVOT, method="v", url=None, package_sha256="ab12",
                              accepted=["smoke-1", "1"], protocol_version="1")
    assert std is STANDARD and _row(store, sid).protocol_version == "1"
    store.close()


@pytest.mark.parametrize(("kw", "message"), [
    ({"env_id": "contactbench/Nope-v0"}, "unknown env id 'contactbench/Nope-v0' for protocol "
     "smoke-1; pass one of ['contactbench/Insert-v0', 'contactbench/Pivot-v0']"),
    ({"method": "a..b"}, "method name 'a..b' is not allowed"),
    ({"url": "ftp://x"}, "url must start with http:// or https://"),
    ({"protocol_version": "1"}, "unknown protocol version '1'"),
])
def test_a_bad_verification_request_reserves_nothing(db_url, kw, message):
    store = Store(db_url)
    args = {"env_id": INSERT, "method": "v", "url": None, "package_sha256": "ab",
            "accepted": ACCEPTED, **kw}
    err = _refused(start_verified, store, **args)
    assert str(err).startswith(message) and err.status == 422
    assert store.counts()["lb_submissions"] == 0
    store.close()


def test_a_finished_verification_is_scored_from_its_hidden_seed_docs(db_url):
    store = Store(db_url)
    entry_id, protocol = start_verified(store, env_id=INSERT, method="v", url=None,
                                        package_sha256="ab", accepted=ACCEPTED)
    docs = make_docs(INSERT, RATES, seeds=[987654])
    docs[4] = make_docs(INSERT, RATES, seeds=[987654], invalid=[True])[4]  # 0 valid of 1
    outcome = SimpleNamespace(failure=None, docs=tuple(docs), policy_name="pol")
    entry = finish_verified(store, entry_id, protocol, outcome)
    assert (entry.status, entry.kind, entry.iqm, entry.ci_low, entry.ci_high, entry.ci_method,
            entry.n_runs) == ("scored", "verified", 0.75, 0.75, 0.75, "episodes", 1)
    assert dict(entry.per_condition) == PER_CONDITION
    assert _row(store, entry_id).policy_name == "pol"
    assert _results(store, entry_id) == [
        (0, "train/none", 1, 1, 1), (0, "train/narrow", 0, 1, 1), (0, "train/wide", 1, 1, 1),
        (0, "test/none", 1, 1, 1), (0, "test/narrow", 0, 0, 1), (0, "test/wide", 1, 1, 1)]
    assert store.results_docs(entry_id) == json.loads(json.dumps(docs))
    store.close()


def test_a_failed_verification_keeps_its_reason(db_url):
    store = Store(db_url)
    entry_id, protocol = start_verified(store, env_id=INSERT, method="v", url=None,
                                        package_sha256="ab", accepted=ACCEPTED)
    outcome = SimpleNamespace(failure="policy crashed: boom", docs=(), policy_name="crashy")
    entry = finish_verified(store, entry_id, protocol, outcome)
    assert (entry.status, entry.failure_reason, entry.iqm) == ("failed", "policy crashed: boom",
                                                               None)
    assert _row(store, entry_id).policy_name == "crashy"
    assert _results(store, entry_id) == []
    store.close()


def test_verified_docs_off_protocol_leave_the_entry_pending(db_url):
    store = Store(db_url)
    entry_id, protocol = start_verified(store, env_id=INSERT, method="v", url=None,
                                        package_sha256="ab", accepted=ACCEPTED)
    docs = make_docs(INSERT, RATES)[:5]
    outcome = SimpleNamespace(failure=None, docs=tuple(docs), policy_name=None)
    err = _refused(finish_verified, store, entry_id, protocol, outcome)
    assert str(err) == ("runs[0] (training seed 0) must cover every condition of protocol "
                        "smoke-1 once: missing ['test/wide']; `GET /api/protocols` lists the "
                        "eval commands")
    assert store.get(entry_id).status == "pending"
    store.close()
