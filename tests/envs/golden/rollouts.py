"""Golden rollouts of the registered tasks: record once, compare after every refactor.

``python -m tests.envs.golden.rollouts --write`` records them into this folder;
``--check`` reruns them and compares bit for bit (same machine only: another
CPU may round differently); ``--sensitivity 1e-12`` measures how far a
rounding-level nudge of the actions moves each case. ``tests/envs/test_golden.py`` compares with a
tolerance that lets rounding through but no behaviour change.

Each case is a fixed env, seed and action sequence; per step it keeps the
reward, every numeric ``info`` value, a SHA-256 of the observation's bytes
(for the bit-exact check) and, every :data:`KEEP_EVERY` steps, the whole
observation (for the tolerance check), and the nominal trajectory at every
:data:`NOMINAL_EVERY`-th knot.
"""

from __future__ import annotations

import argparse
import hashlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import contactbench  # noqa: F401  (registers the ids)

HERE = Path(__file__).resolve().parent
# info keys the task contract added after the recording (StepInfo: every env emits the
# guard and the nominal status); a run may have them where the golden file does not.
ADDED_KEYS = frozenset({"str.nominal_status", "info.drop_step", "info.invalid_episode",
                        "info.reward_scale"})
KEEP_EVERY = 20
NOMINAL_EVERY = 5
NOMINAL_FIELDS = ("ee_poses", "command_poses", "command_twists", "object_poses",
                  "wrenches", "contact_mask", "goal")


@dataclass(frozen=True)
class Case:
    name: str
    env_id: str
    seed: int
    steps: int
    action_scale: float  # actions ~ U[-s, s], from default_rng(seed + 1)
    kwargs: dict[str, Any] = field(default_factory=dict)
    # Steps the tolerance test compares. The pivot's first contact is a discrete event: a
    # 1e-12 nudge of every action moves the rollout by 1e-2 from step 16 on (measured),
    # so only the steps before it can be compared across CPUs.
    tolerance_steps: int | None = None


CASES = (
    Case("insert_s3", "contactbench/Insert-v0", 3, 120, 0.3),
    Case("insert_s11_wide", "contactbench/Insert-v0", 11, 120, 0.0,
         {"perturbation": "wide", "action_mode": "residual"}),
    Case("insert_s5_absolute", "contactbench/Insert-v0", 5, 40, 0.5,
         {"obs_features": "rl", "action_mode": "absolute"}),
    Case("pivot_s0", "contactbench/Pivot-v0", 0, 120, 0.3, {"objects": ("peg", "box")}, 14),
    Case("pivot_s4_test", "contactbench/Pivot-v0", 4, 120, 0.0,
         {"split": "test", "objects": ("peg", "box")}, 14),
    Case("pivot_s2_peg", "contactbench/Pivot-v0", 2, 120, 0.0, {"objects": ("peg",)}, 14),
)


def _scalar_items(info: dict[str, Any]) -> dict[str, float]:
    out = {}
    for k, v in info.items():
        if isinstance(v, bool | int | float | np.bool_ | np.integer | np.floating):
            out[k] = float(v)
    return out


def rollout(case: Case, nudge: float = 0.0) -> dict[str, np.ndarray]:
    """Run ``case``; arrays keyed ``reward``, ``info.<key>``, ``obs_sha``, ``obs.<key>``.

    ``nudge`` perturbs every action by a relative ``nudge`` (and ``0.1 nudge``
    absolute): what another CPU's rounding might do.
    """
    env = gym.make(case.env_id, disable_env_checker=True, **case.kwargs)
    rng = np.random.default_rng(case.seed + 1)
    actions = rng.uniform(-1.0, 1.0, size=(case.steps, 6)) * case.action_scale
    actions = actions * (1.0 + nudge) + 0.1 * nudge
    obs, info = env.reset(seed=case.seed)
    rows: list[dict[str, float]] = [_scalar_items(info) | {"reward": 0.0}]
    strings = {k: str(v) for k, v in info.items() if isinstance(v, str)}
    shas = [_sha(obs)]
    kept = {k: [v] for k, v in obs.items()}
    for t, a in enumerate(actions, start=1):
        obs, reward, _, _, info = env.step(a)
        rows.append(_scalar_items(info) | {"reward": float(reward)})
        shas.append(_sha(obs))
        if t % KEEP_EVERY == 0:
            for k, v in obs.items():
                kept[k].append(v)
    nominal = env.unwrapped.nominal
    env.close()
    keys = sorted(set().union(*rows))
    out: dict[str, np.ndarray] = {
        f"info.{k}": np.array([r.get(k, np.nan) for r in rows]) for k in keys}
    out["reward"] = out.pop("info.reward")
    out["obs_sha"] = np.array(shas)
    out.update({f"obs.{k}": np.stack(v) for k, v in kept.items()})
    out.update({f"str.{k}": np.array(v) for k, v in strings.items()})
    for name in NOMINAL_FIELDS:
        arr = np.asarray(getattr(nominal, name))
        out[f"nominal.{name}"] = arr if name == "goal" else arr[::NOMINAL_EVERY]
    return out


def _sha(obs: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for k in sorted(obs):
        h.update(k.encode())
        h.update(np.ascontiguousarray(obs[k]).tobytes())
    return h.hexdigest()[:16]


def path(case: Case) -> Path:
    return HERE / f"{case.name}.npz"


def load(case: Case) -> dict[str, np.ndarray]:
    with np.load(path(case), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = ap.add_mutually_exclusive_group(required=True)
    mode.add_argument("--write", action="store_true", help="record the golden files")
    mode.add_argument("--check", action="store_true", help="compare bit for bit")
    mode.add_argument("--sensitivity", type=float, metavar="NUDGE",
                      help="rerun with every action nudged by NUDGE (e.g. 1e-12) and print how "
                           "far each case moves from its golden file, and from which step")
    args = ap.parse_args(argv)
    if args.sensitivity is not None:
        for case in CASES:
            want, got = load(case), rollout(case, args.sensitivity)
            steps = np.zeros(len(want["reward"]))
            worst = 0.0
            for k, a in want.items():
                if a.dtype.kind != "f" or k not in got:
                    continue
                d = np.nan_to_num(np.abs(a - got[k]))
                worst = max(worst, float(d.max(initial=0.0)))
                if k == "reward" or k.startswith("info."):
                    steps = np.maximum(steps, d)
            first = int(np.argmax(steps > 1e-5)) if (steps > 1e-5).any() else None
            print(f"{case.name}: max |diff| {worst:.3g}; first step beyond 1e-5: {first}")
        return 0
    bad = 0
    for case in CASES:
        got = rollout(case)
        if args.write:
            np.savez_compressed(path(case), **got)
            print(f"wrote {path(case).name}: {len(got['reward'])} steps")
            continue
        want = load(case)
        diff = sorted(k for k in set(want) | (set(got) - ADDED_KEYS)
                      if k not in want or k not in got
                      or not np.array_equal(want[k], got[k], equal_nan=want[k].dtype.kind == "f"))
        print(f"{case.name}: {'identical' if not diff else 'DIFFERS in ' + ', '.join(diff)}")
        bad += bool(diff)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
