"""The shared executor: local workers and a real local Ray cluster give the same results."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from contactbench.evaluation import episode_seeds, evaluate, strip_timing
from contactbench.executor import ExecutorError, check_executor, run_tasks
from contactbench.policies import OpenLoopPolicy

SMALL = {"geometries": ("rect_12",)}


@pytest.mark.parametrize("workers", [1, 2])
def test_local_workers_run_every_item_once(workers):
    out = list(run_tasks(pow, [(2, i) for i in range(6)], workers))
    assert sorted(out) == [1, 2, 4, 8, 16, 32]
    if workers == 1:
        assert out == [1, 2, 4, 8, 16, 32]  # in this process, in order


@pytest.mark.parametrize("args, message", [
    (("dask", 2, None), "executor must be one of"),
    (("local", 0, None), "workers must be an integer >= 1"),
    (("local", True, None), "workers must be an integer >= 1"),
    (("local", 2, "auto"), "--ray-address needs --executor ray"),
])
def test_bad_executor_set_ups_name_what_to_pass(args, message):
    with pytest.raises(ExecutorError, match=message):
        check_executor(*args)
    with pytest.raises(ExecutorError, match=message):
        list(run_tasks(pow, [(2, 1)], args[1], args[0], args[2]))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def ray_cluster():
    """``ray start --head`` bound to loopback, with the auth token current Ray asks for."""
    pytest.importorskip("ray", reason="Ray is in the dev extra (`make install`)")
    ray_bin = str(Path(sys.executable).with_name("ray"))
    # Ray's socket paths must stay under 108 bytes: a short folder, not pytest's tmp_path.
    tmp = tempfile.mkdtemp(prefix="cbray", dir="/tmp")
    # Ray 2.61 authenticates every cluster with a token; the driver (this process) and
    # the cluster must share it. An env var keeps it out of the user's ~/.ray.
    saved = {k: os.environ.get(k) for k in ("RAY_AUTH_TOKEN", "RAY_USAGE_STATS_ENABLED")}
    os.environ.update(RAY_AUTH_TOKEN=secrets.token_hex(32), RAY_USAGE_STATS_ENABLED="0")
    env = dict(os.environ)
    port = _free_port()
    subprocess.run([ray_bin, "start", "--head", "--node-ip-address", "127.0.0.1",
                    "--port", str(port), "--num-cpus", "2", "--include-dashboard=false",
                    "--temp-dir", tmp, "--disable-usage-stats"],
                   check=True, env=env, capture_output=True, timeout=180)
    try:
        yield f"127.0.0.1:{port}"
    finally:
        import ray

        ray.shutdown()
        # `ray stop` stops every Ray process of this user on the machine, not only this head.
        subprocess.run([ray_bin, "stop", "--force"], env=env, capture_output=True, timeout=120)
        shutil.rmtree(tmp, ignore_errors=True)
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def test_evaluation_on_a_ray_cluster_matches_one_local_worker(ray_cluster):
    seeds = episode_seeds(5, 3)
    local = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), perturbation="wide",
                     seeds=seeds, seed=5, env_kwargs=SMALL)
    remote = evaluate("contactbench/Insert-v0", OpenLoopPolicy(), perturbation="wide",
                      seeds=seeds, seed=5, env_kwargs=SMALL, workers=2, executor="ray",
                      ray_address=ray_cluster)
    assert json.dumps(strip_timing(remote), sort_keys=True) == \
        json.dumps(strip_timing(local), sort_keys=True)
