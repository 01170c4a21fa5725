"""Env integration: nominal="bank:..." gives the online nominal, rng stream and episode."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import contactbench  # noqa: F401  (registers the envs)
from contactbench.datasets import bank, load
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.evaluation import episode_seeds

INSERT = {"geometries": ("rect_12",)}
PIVOT = {"objects": ("peg",)}


def _make(env_id: str, nominal: str, **kwargs):
    return gym.make(env_id, nominal=nominal, obs_features="pcip", **kwargs)


def _same_reset(online, banked, seed: int, steps: int = 5) -> None:
    oa, ia = online.reset(seed=seed)
    ob, ib = banked.reset(seed=seed)
    a, b = online.unwrapped, banked.unwrapped
    for name, x in a.nominal.arrays().items():
        np.testing.assert_array_equal(x, b.nominal.arrays()[name], err_msg=name)
    assert a.np_random.bit_generator.state == b.np_random.bit_generator.state
    assert ia.keys() == ib.keys()
    assert {k: v for k, v in ia.items() if not isinstance(v, np.ndarray)} == \
        {k: v for k, v in ib.items() if not isinstance(v, np.ndarray)}
    for _ in range(steps):
        for k in oa:
            np.testing.assert_array_equal(oa[k], ob[k], err_msg=k)
        oa, ra, *_ = online.step(np.zeros(6, np.float32))
        ob, rb, *_ = banked.step(np.zeros(6, np.float32))
        assert ra == rb


@pytest.fixture(scope="module")
def insert_bank(tmp_path_factory):
    root = tmp_path_factory.mktemp("insert") / "bank"
    generate(GenerateSpec("contactbench/Insert-v0", episodes=2, env_kwargs=INSERT), root,
             progress=False)
    return root


def test_insert_bank_equals_online(insert_bank) -> None:
    online = _make("contactbench/Insert-v0", "online", **INSERT)
    banked = _make("contactbench/Insert-v0", f"bank:{insert_bank}", **INSERT)
    for seed in load(insert_bank).seeds:
        _same_reset(online, banked, seed)


def test_pivot_bank_equals_online_and_reports_the_planner_status(tmp_path) -> None:
    root = tmp_path / "pivot"
    generate(GenerateSpec("contactbench/Pivot-v0", episodes=1, env_kwargs=PIVOT), root,
             progress=False)
    ep = load(root)[0]
    assert ep.planner.name == "stocs-pivot-2d" and ep.planner.iterations >= 1
    assert ep.planner.params["object"] == "peg" and ep.planner.time_s > 0
    online = _make("contactbench/Pivot-v0", "online", **PIVOT)
    banked = _make("contactbench/Pivot-v0", f"bank:{root}", **PIVOT)
    _same_reset(online, banked, ep.seed, steps=3)
    prov = banked.unwrapped.nominal.provenance
    assert prov.status == ep.planner.status and prov.planner == ep.planner.name
    assert prov.source == f"bank {root}" and dict(prov.stats) == ep.planner.stats


def test_a_reset_the_bank_lacks_is_a_clear_error(insert_bank) -> None:
    env = _make("contactbench/Insert-v0", f"bank:{insert_bank}", **INSERT)
    with pytest.raises(ValueError, match=r"has no nominal for this reset \(seed 12345.*"
                                         r"contactbench dataset generate.*nominal='online'"):
        env.reset(seed=12345)


def test_a_bank_for_another_setup_is_refused(insert_bank, tmp_path) -> None:
    env = _make("contactbench/Insert-v0", f"bank:{insert_bank}", perturbation="wide", **INSERT)
    with pytest.raises(ValueError, match="perturbation 'narrow' there, 'wide' here"):
        env.reset(seed=0)
    with pytest.raises(ValueError, match="does not exist"):
        _make("contactbench/Insert-v0", f"bank:{tmp_path}/none", **INSERT).reset(seed=0)
    with pytest.raises(ValueError, match="uses 'bank:insert-v0-train-narrow'"):
        _make("contactbench/Insert-v0", "bank:pivot-v0-train-narrow", **INSERT).reset(seed=0)


def test_named_bank_is_generated_on_first_use(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("CONTACTBENCH_HOME", str(tmp_path))
    monkeypatch.setattr(bank, "NAMED_BANK_EPISODES", 1)
    env = _make("contactbench/Insert-v0", "bank:default", **INSERT)
    seed = episode_seeds(bank.NAMED_BANK_SEED, 1)[0]
    env.reset(seed=seed)
    folders = list((tmp_path / "banks").iterdir())
    assert [f.name.split("-")[:4] for f in folders] == [["insert", "v0", "train", "narrow"]]
    assert load(folders[0]).seeds == [seed]
    assert "nominal contactbench/Insert-v0" in capsys.readouterr().err  # the progress bar
    online = _make("contactbench/Insert-v0", "online", **INSERT)
    again = _make("contactbench/Insert-v0", "bank:insert-v0-train-narrow", **INSERT)
    _same_reset(online, again, seed, steps=1)  # second use: loads, does not regenerate
    assert list((tmp_path / "banks").iterdir()) == folders


def test_bad_bank_strings() -> None:
    with pytest.raises(ValueError, match="needs a path or a name"):
        bank.BankProvider("bank:")
    with pytest.raises(ValueError, match="not a folder and not a bank name"):
        _make("contactbench/Insert-v0", "bank:nonsense", **INSERT).reset(seed=0)
