"""The standard (not smoke) protocol's episode counts, and self-reports on exactly its seeds.

The other leaderboard tests use the one-episode smoke protocol, where "all the
development seeds" and "the first one" are the same thing; here a submission is
checked against protocol 1's 50 seeds per condition.
"""

from __future__ import annotations

import hashlib
import hmac
import random

import pytest

from contactbench.leaderboard.protocol import CONDITIONS, SMOKE, STANDARD
from contactbench.leaderboard.submissions import SubmissionError, check_payload
from tests.leaderboard.lb_helpers import INSERT, PIVOT, make_doc, make_payload

ACCEPTED = [STANDARD.version]
RATES = [0.9, 0.8, 0.6, 0.7, 0.5, 0.3]
# `contactbench eval --seed 0 --episodes 50`'s episode seeds (SeedSequence(0)), by hand.
FIRST_DEV_SEEDS = [1733175440, 73040512, 1594451996]
LAST_DEV_SEED = 1485461979


@pytest.mark.parametrize("env_id", [INSERT, PIVOT])
def test_standard_protocol_runs_50_episodes_per_condition_on_the_full_task(env_id):
    e = STANDARD.env(env_id)
    assert STANDARD.version == "1"
    assert (e.episodes_per_condition, e.dev_seed, dict(e.env_kwargs)) == (50, 0, {})
    assert e.verify_time_limit_s == 3600.0
    seeds = e.dev_seeds()
    assert len(seeds) == 50 and len(set(seeds)) == 50
    assert seeds[:3] == FIRST_DEV_SEEDS and seeds[-1] == LAST_DEV_SEED
    assert len(STANDARD.conditions) == 6
    cmds = STANDARD.eval_commands(env_id)
    assert len(cmds) == 6
    assert all(" --episodes 50 --seed 0 " in c for c in cmds)
    assert cmds[5].endswith("--split test --perturbation wide --episodes 50 --seed 0 "
                            "--out test-wide.json")
    pub = STANDARD.public()["envs"][env_id]
    assert pub["episodes_per_condition"] == 50 and len(pub["dev_seeds"]) == 50
    assert STANDARD.description == ("6 conditions (ID/OOD x none/narrow/wide), 50 episodes "
                                    "each, full task")


def test_standard_hidden_seeds_are_50_hmac_draws_per_condition():
    secret = bytes(range(16))  # the shortest secret allowed
    seeds = STANDARD.hidden_seeds(secret, INSERT, CONDITIONS[0])
    assert len(seeds) == 50 and len(set(seeds)) == 50
    # HMAC-SHA256(secret, "<version>/<env>/<condition>/<i>"), first 8 bytes big-endian,
    # modulo 2**31 - 1, as the docstring has it.
    digest = hmac.new(secret, b"1/contactbench/Insert-v0/train/none/0", hashlib.sha256).digest()
    assert seeds[0] == int.from_bytes(digest[:8], "big") % (2**31 - 1)
    assert seeds[:3] == [1393828032, 1718553611, 921441810]
    assert STANDARD.hidden_seeds(secret, PIVOT, CONDITIONS[5])[:2] == [113404423, 671776622]
    with pytest.raises(ValueError, match="at least 16 bytes"):
        STANDARD.hidden_seeds(secret[:15], INSERT, CONDITIONS[0])


def test_the_published_standard_protocol():
    pub = STANDARD.public()
    assert (pub["version"], pub["description"]) == ("1", STANDARD.description)
    assert pub["conditions"][:2] == [
        {"key": "train/none", "split": "train", "perturbation": "none", "label": "ID none"},
        {"key": "train/narrow", "split": "train", "perturbation": "narrow",
         "label": "ID narrow"}]
    assert [c["label"] for c in pub["conditions"]] == [
        "ID none", "ID narrow", "ID wide", "OOD none", "OOD narrow", "OOD wide"]
    for env_id in (INSERT, PIVOT):
        assert pub["envs"][env_id] == {"episodes_per_condition": 50, "dev_seed": 0,
                                       "dev_seeds": STANDARD.env(env_id).dev_seeds(),
                                       "env_kwargs": {}}
    assert SMOKE.public()["envs"][INSERT]["env_kwargs"] == {"geometries": ["rect_12"]}


def test_smoke_protocol_is_one_episode_of_one_variant():
    assert SMOKE.env(INSERT).episodes_per_condition == 1
    assert SMOKE.env(INSERT).dev_seeds() == FIRST_DEV_SEEDS[:1]
    assert dict(SMOKE.env(INSERT).env_kwargs) == {"geometries": ("rect_12",)}
    assert dict(SMOKE.env(PIVOT).env_kwargs) == {"objects": ("peg",)}


def test_a_full_standard_submission_is_accepted_and_scored_on_300_episodes():
    payload = make_payload("full-std", RATES, protocol=STANDARD)
    checked = check_payload(payload, ACCEPTED)
    assert checked.protocol.version == "1" and checked.env_id == INSERT
    (run,) = checked.runs
    assert [c.episodes for c in run.conditions] == [50] * 6
    assert sum(c.episodes for c in run.conditions) == 300
    assert [c.successes for c in run.conditions] == [45, 40, 30, 35, 25, 15]


def test_the_dev_seeds_may_come_in_any_order():
    payload = make_payload("shuffled", RATES, protocol=STANDARD)
    doc = payload["results"][2]
    random.Random(0).shuffle(doc["episodes"])
    assert [e["seed"] for e in doc["episodes"]] != STANDARD.env(INSERT).dev_seeds()
    check_payload(payload, ACCEPTED)


def _seeds_case(name: str) -> list[int]:
    dev = STANDARD.env(INSERT).dev_seeds()
    return {
        "first 3 of 50": dev[:3],
        "47 of 50": dev[3:],
        "49 of 50": dev[:-1],
        "one foreign seed": [*dev[:-1], 12345],
        "a seed twice for a missing one": [*dev[:-1], dev[0]],
        "50 and one more": [*dev, 12345],
    }[name]


@pytest.mark.parametrize("case", ["first 3 of 50", "47 of 50", "49 of 50", "one foreign seed",
                                  "a seed twice for a missing one", "50 and one more"])
def test_a_submission_not_on_all_50_dev_seeds_is_refused_with_the_reason(case):
    payload = make_payload("short", RATES, protocol=STANDARD)
    seeds = _seeds_case(case)
    payload["results"][4] = make_doc(INSERT, "test", "narrow", [True] * len(seeds), STANDARD,
                                     seeds=seeds)
    with pytest.raises(SubmissionError) as err:
        check_payload(payload, ACCEPTED)
    msg = str(err.value)
    assert err.value.status == 422
    assert "runs[0].results[4] (test/narrow) is not on the protocol's development seeds" in msg
    assert "protocol 1 wants 50 episodes from --seed 0" in msg
    assert ("`contactbench eval --env contactbench/Insert-v0 --split test --perturbation "
            "narrow --episodes 50 --seed 0`") in msg


def test_a_smoke_sized_run_is_refused_by_the_standard_protocol():
    # One episode per condition (what the smoke tests submit), named as protocol 1.
    payload = make_payload("smoke-as-std", RATES, protocol=SMOKE)
    payload["protocol_version"] = STANDARD.version
    for doc in payload["results"]:
        doc["env_spec"]["kwargs"].pop("geometries")
    with pytest.raises(SubmissionError, match=r"results\[0\] \(train/none\) is not on the "
                                              r"protocol's development seeds"):
        check_payload(payload, ACCEPTED)
