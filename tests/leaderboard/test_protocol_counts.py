"""The standard (not smoke) protocol's episode counts, and self-reports on exactly its seeds.

The other leaderboard tests use the one-episode smoke protocol, where "all the
development seeds" and "the first one" are the same thing; here a submission is
checked against protocol 1's 50 seeds per condition.
"""

from __future__ import annotations

import hashlib
import hmac
import random
from types import MappingProxyType

import pytest

from contactbench.evaluation import episode_seeds
from contactbench.leaderboard.protocol import (
    CONDITIONS,
    SMOKE,
    STANDARD,
    EnvProtocol,
    _envs,
    _freeze,
    get_protocol,
)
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


# -- the protocol's building blocks, called directly (so mutmut sees them after import) --

def test_the_shipped_env_tables_of_both_protocols():
    std, smoke = _envs(smoke=False), _envs(smoke=True)
    assert isinstance(std, MappingProxyType) and isinstance(smoke, MappingProxyType)
    assert list(std) == list(smoke) == [INSERT, PIVOT]
    # Standard: each family's ProtocolSpec (50 episodes), no kwargs, the 1 h default budget.
    assert std[INSERT] == EnvProtocol(INSERT, 50, 0, {}, 3600.0)
    assert std[PIVOT] == EnvProtocol(PIVOT, 50, 0, {}, 3600.0)
    # Smoke: one episode of the family's smoke variant, the spec's 300 s budget.
    assert smoke[INSERT] == EnvProtocol(INSERT, 1, 0, {"geometries": ("rect_12",)}, 300.0)
    assert smoke[PIVOT] == EnvProtocol(PIVOT, 1, 0, {"objects": ("peg",)}, 300.0)
    assert SMOKE.env(INSERT).verify_time_limit_s == 300.0


def test_freeze_makes_a_read_only_mapping_with_lists_as_tuples():
    frozen = _freeze({"g": ["a", "b"], "n": 3, "t": ("x",)})
    assert isinstance(frozen, MappingProxyType)
    assert dict(frozen) == {"g": ("a", "b"), "n": 3, "t": ("x",)}
    assert type(frozen["g"]) is tuple
    with pytest.raises(TypeError):
        frozen["n"] = 4  # type: ignore[index]


def test_env_protocol_needs_an_episode_and_freezes_its_kwargs():
    with pytest.raises(ValueError, match=r"^episodes_per_condition must be >= 1; got 0$"):
        EnvProtocol(INSERT, 0)
    with pytest.raises(ValueError, match=r"^episodes_per_condition must be >= 1; got -3$"):
        EnvProtocol(INSERT, -3)
    assert EnvProtocol(INSERT, 1).episodes_per_condition == 1        # the smallest allowed
    e = EnvProtocol(INSERT, 2, dev_seed=5, env_kwargs={"geometries": ["rect_12", "c"], "k": 1})
    assert isinstance(e.env_kwargs, MappingProxyType)
    assert dict(e.env_kwargs) == {"geometries": ("rect_12", "c"), "k": 1}
    # Back to lists for JSON; sorted keys, no spaces.
    assert e.plain_env_kwargs() == {"geometries": ["rect_12", "c"], "k": 1}
    assert type(e.plain_env_kwargs()["geometries"]) is list
    assert e.env_kwargs_json() == '{"geometries":["rect_12","c"],"k":1}'
    assert EnvProtocol(INSERT, 1, env_kwargs={"b": 2, "a": 1}).env_kwargs_json() == \
        '{"a":1,"b":2}'
    # Two episodes from --seed 5, as `contactbench eval --seed 5 --episodes 2` runs them.
    assert e.dev_seeds() == episode_seeds(5, 2)
    assert len(e.dev_seeds()) == 2 and e.dev_seeds()[0] != FIRST_DEV_SEEDS[0]


def test_condition_lookup_and_labels():
    assert SMOKE.condition("test/narrow") == CONDITIONS[4]
    assert STANDARD.condition("train/none").label == "ID none"
    assert STANDARD.condition("test/none").label == "OOD none"
    assert CONDITIONS[1].key == "train/narrow"
    with pytest.raises(ValueError) as err:
        STANDARD.condition("test/extreme")
    assert str(err.value) == ("unknown condition 'test/extreme'; pass one of ['train/none', "
                              "'train/narrow', 'train/wide', 'test/none', 'test/narrow', "
                              "'test/wide']")


def test_unknown_env_ids_and_versions_are_value_errors_naming_the_choices():
    want = ("unknown env id 'contactbench/Nope-v0' for protocol 1; pass one of "
            "['contactbench/Insert-v0', 'contactbench/Pivot-v0']")
    with pytest.raises(ValueError) as err:
        STANDARD.env("contactbench/Nope-v0")
    assert str(err.value) == want
    with pytest.raises(ValueError, match=r"^unknown env id \['x'\] for protocol smoke-1"):
        SMOKE.env(["x"])   # unhashable: a TypeError inside, a ValueError outside
    with pytest.raises(ValueError) as err:
        get_protocol("7")
    assert str(err.value) == "unknown protocol version '7'; pass one of ['1', 'smoke-1']"
    with pytest.raises(ValueError, match=r"^unknown protocol version \[1\]; pass one of"):
        get_protocol([1])
    assert get_protocol("smoke-1") is SMOKE and get_protocol("1") is STANDARD


def test_hidden_seeds_message_and_count_follow_the_protocol():
    with pytest.raises(ValueError, match=r"^the hidden-seed secret must be at least 16 bytes$"):
        SMOKE.hidden_seeds(bytes(15), INSERT, CONDITIONS[0])
    # Smoke: one episode per condition, so one hidden seed: the i = 0 draw.
    secret = bytes(range(16))
    (seed,) = SMOKE.hidden_seeds(secret, PIVOT, CONDITIONS[2])
    digest = hmac.new(secret, b"smoke-1/contactbench/Pivot-v0/train/wide/0",
                      hashlib.sha256).digest()
    assert seed == int.from_bytes(digest[:8], "big") % (2**31 - 1)


def test_smoke_eval_commands_pass_the_env_kwargs_quoted():
    cmds = SMOKE.eval_commands(INSERT)
    assert len(cmds) == 6
    assert cmds[0] == ("contactbench eval --env contactbench/Insert-v0 --policy POLICY "
                       "--split train --perturbation none --episodes 1 --seed 0 "
                       "--env-kwargs '{\"geometries\":[\"rect_12\"]}' --out train-none.json")
    assert cmds[4].endswith("--split test --perturbation narrow --episodes 1 --seed 0 "
                            "--env-kwargs '{\"geometries\":[\"rect_12\"]}' "
                            "--out test-narrow.json")
    # The standard protocol has no kwargs: no --env-kwargs at all.
    assert STANDARD.eval_commands(PIVOT)[0] == (
        "contactbench eval --env contactbench/Pivot-v0 --policy POLICY --split train "
        "--perturbation none --episodes 50 --seed 0 --out train-none.json")


def test_the_published_smoke_protocol_in_full():
    pub = SMOKE.public()
    assert set(pub) == {"version", "description", "conditions", "envs"}
    assert pub["version"] == "smoke-1"
    assert pub["description"] == "smoke test: 6 conditions, 1 episode each, one variant"
    assert pub["conditions"][5] == {"key": "test/wide", "split": "test", "perturbation": "wide",
                                    "label": "OOD wide"}
    assert pub["envs"] == {
        INSERT: {"episodes_per_condition": 1, "dev_seed": 0, "dev_seeds": FIRST_DEV_SEEDS[:1],
                 "env_kwargs": {"geometries": ["rect_12"]}},
        PIVOT: {"episodes_per_condition": 1, "dev_seed": 0, "dev_seeds": FIRST_DEV_SEEDS[:1],
                "env_kwargs": {"objects": ["peg"]}}}
    assert type(pub["envs"][PIVOT]["env_kwargs"]["objects"]) is list
