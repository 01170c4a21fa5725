"""Checks every registered contactbench env gets for free (ids read from the registry)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest

import contactbench  # noqa: F401  (registers the ids)
from contactbench.envs.base import StepInfo
from contactbench.envs.registry import ENVS, REGISTRY
from contactbench.envs.tasks._template import register_template

SHIPPED = sorted(k for k in gym.registry if k.startswith("contactbench/"))
# Every shipped id, and the template family under its test-only id.
IDS = [*SHIPPED, register_template()]


def test_registry_table_is_the_gymnasium_registry():
    assert SHIPPED == sorted(e.id for e in ENVS)
    assert SHIPPED, "no contactbench ids registered"
    assert set(IDS) <= set(REGISTRY)
    for env_id in IDS:
        name, version = env_id.split("/")[1].rsplit("-v", 1)
        assert name and version.isdigit()


def _make(env_id: str, **kwargs):
    smoke = REGISTRY[env_id].task.protocol.smoke_kwargs
    return gym.make(env_id, disable_env_checker=True, **smoke, **kwargs)


def _dim(env) -> int:
    return env.action_space.shape[0]


def _equal_obs(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_checkers(env_id):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = _make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)
        sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_bit_for_bit(env_id):
    envs = [_make(env_id) for _ in range(2)]
    rng = np.random.default_rng(7)
    actions = rng.uniform(-1, 1, size=(100, _dim(envs[0]))).astype(np.float32)
    runs = []
    for env in envs:
        obs, _ = env.reset(seed=123)
        trace = [obs]
        for a in actions:
            obs, reward, term, trunc, info = env.step(a)
            trace.append((obs, reward, info["k_star"]))
            if term or trunc:
                break
        runs.append(trace)
        env.close()
    a, b = runs
    assert len(a) == len(b)
    assert _equal_obs(a[0], b[0])
    for x, y in zip(a[1:], b[1:], strict=True):
        assert _equal_obs(x[0], y[0]) and x[1] == y[1] and x[2] == y[2]


@pytest.mark.parametrize("env_id", IDS)
def test_bad_and_out_of_bounds_actions(env_id):
    env = _make(env_id)
    env.reset(seed=0)
    base = env.unwrapped
    n = _dim(env)
    inf = np.zeros(n)
    inf[2] = np.inf
    for bad in (np.full(n, np.nan), inf, np.zeros(n - 1), np.zeros(n + 1)):
        with pytest.raises(ValueError):
            env.step(bad)
    # Out-of-bounds actions are clipped to [-1, 1]: identical to the clipped action.
    state = base.get_state()
    big = np.resize([5.0, -7.0, 1.0, 0.5, -3.0, 2.0, -4.0], n)
    obs_big = env.step(big)[0]
    base.set_state(state)
    obs_clip = env.step(np.clip(big, -1, 1))[0]
    assert _equal_obs(obs_big, obs_clip)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_state_round_trip(env_id):
    env = _make(env_id)
    env.reset(seed=5)
    base = env.unwrapped
    for _ in range(5):
        env.step(np.zeros(_dim(env)))
    state = base.get_state()
    actions = np.random.default_rng(1).uniform(-1, 1, (20, _dim(env)))
    first = [env.step(a) for a in actions]
    base.set_state(state)
    second = [env.step(a) for a in actions]
    for x, y in zip(first, second, strict=True):
        assert _equal_obs(x[0], y[0]) and x[1] == y[1]
    # A state from an earlier episode cannot be restored into a new one.
    env.reset(seed=6)
    with pytest.raises(ValueError):
        base.set_state(state)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_render(env_id):
    env = _make(env_id, render_mode="rgb_array")
    env.reset(seed=0)
    img = env.render()
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert img.std() > 5  # not a blank frame
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_spec_builds_the_spaces_and_the_info(env_id):
    spec = REGISTRY[env_id].task
    env = _make(env_id)
    base = env.unwrapped
    assert env.action_space.shape == (spec.action.dim,)
    want = [f.key for g in ("standard", "planned_command", "pose", "contact", "wrench",
                            "critic") for f in spec.features if f.group == g]
    assert list(base.feature_keys) == want
    assert set(env.observation_space.spaces) == set(want)
    sizes = {"window": base.fcfg.width, "keypoints": base.fcfg.keypoints,
             "contacts": base.fcfg.contact_points}
    for f in spec.features:
        assert env.observation_space[f.key].shape == f.resolve(sizes), f.key
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros(spec.action.dim))
    missing = set(StepInfo.__annotations__) - set(info)
    assert not missing, f"{env_id} does not emit {sorted(missing)}"
    assert info["variant"] in spec.variants
    assert info["nominal_status"] in ("SUCCESS", "INFEASIBLE", "NOT_CONVERGED", "TIMEOUT")
    assert base.nominal.provenance.planner == spec.planner
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_the_spec_variants_assets_and_kwargs_are_real(env_id):
    from contactbench.geometry.assets import list_assets

    spec = REGISTRY[env_id].task
    missing = set(spec.assets) - set(list_assets())
    assert not missing, sorted(missing)
    assert set(spec.protocol.smoke_kwargs) <= set(spec.context_kwargs)
    if spec.variant_kwarg is not None:
        with pytest.raises(ValueError, match=spec.variant_kwarg):
            gym.make(env_id, disable_env_checker=True, **{spec.variant_kwarg: ("no-such",)})
