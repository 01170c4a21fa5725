"""Generation: determinism across worker counts and executors, kill-and-resume, CLI errors."""

from __future__ import annotations

import importlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
from typer.testing import CliRunner

from contactbench.datasets import DatasetCorrupt, load
from contactbench.datasets.cli import dataset_app
from contactbench.datasets.generate import GenerateSpec, generate
from contactbench.datasets.schema import DATA_PATH, MANIFEST_PATH, WORK_DIR
from contactbench.datasets.verify import verify
from contactbench.datasets.writer import checksums, dataset_files, digest_path, shard_path
from contactbench.evaluation import episode_seeds

from .faults import flip, truncate

# The module (the package's ``generate`` attribute is the function).
generate_module = importlib.import_module("contactbench.datasets.generate")

ENV = "contactbench/Insert-v0"
KWARGS = {"geometries": ["rect_12"]}
N = 3
SPEC = GenerateSpec(ENV, episodes=N, env_kwargs=KWARGS)
CLI = [sys.executable, "-m", "contactbench.datasets", "generate", "--env", ENV,
       "--episodes", str(N), "--env-kwargs", json.dumps(KWARGS), "--quiet"]


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ref") / "bank"
    res = generate(SPEC, root, workers=1, progress=False)
    assert res.generated == N
    return root


def _fingerprint(root: Path) -> tuple[dict[str, str], bytes]:
    return checksums(root), (root / MANIFEST_PATH).read_bytes()


def test_bank_has_n_verified_episodes(reference) -> None:
    assert verify(reference) == []
    ds = load(reference)
    assert ds.seeds == episode_seeds(0, N)
    assert [e.index for e in ds] == list(range(N))
    assert all(e.planner.name == "scripted-insertion" and e.planner.ok for e in ds)
    assert all(e.length == len(e.frames["nominal.ee_pose"]) > 50 for e in ds)


def test_same_bytes_with_two_workers(reference, tmp_path) -> None:
    generate(SPEC, tmp_path / "w2", workers=2, progress=False)
    assert _fingerprint(tmp_path / "w2") == _fingerprint(reference)


def test_same_bytes_through_the_ray_executor(reference, tmp_path, monkeypatch) -> None:
    """The Ray code path, run against an in-process stand-in of the four calls it makes."""
    calls = {}

    def remote(**opts):
        def wrap(fn):
            return types.SimpleNamespace(remote=lambda *a: (fn, a))
        return wrap

    fake = types.SimpleNamespace(
        init=lambda **kw: calls.setdefault("init", kw), remote=remote,
        wait=lambda refs, num_returns: (refs[-1:], refs[:-1]),  # out of order on purpose
        get=lambda ref: ref[0](*ref[1]))
    monkeypatch.setitem(sys.modules, "ray", fake)
    generate(SPEC, tmp_path / "ray", workers=2, executor="ray", ray_address="ray://x:1",
             progress=False)
    assert calls["init"]["address"] == "ray://x:1"
    assert _fingerprint(tmp_path / "ray") == _fingerprint(reference)


def test_rerun_of_a_finished_dataset_is_a_no_op(reference) -> None:
    before = _fingerprint(reference)
    res = generate(SPEC, reference, workers=1, progress=False)
    assert res.generated == 0 and _fingerprint(reference) == before


def test_kill_and_resume(reference, tmp_path) -> None:
    out = tmp_path / "killed"
    cmd = [*CLI, "--out", str(out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    shards = out / WORK_DIR / "shards"
    deadline = time.monotonic() + 120
    while not list(shards.glob("episode-*.parquet")) and proc.poll() is None:
        assert time.monotonic() < deadline, "no shard appeared"
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / MANIFEST_PATH).exists(), "killed before the end"
    done = sorted(p.name for p in shards.glob("episode-*.parquet"))
    assert 1 <= len(done) < N
    assert verify(out) and "unfinished" in verify(out)[0]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"resumed past {len(done)}" in res.stdout
    assert verify(out) == []
    ds = load(out)
    assert [e.index for e in ds] == list(range(N)) and ds.seeds == episode_seeds(0, N)
    assert _fingerprint(out) == _fingerprint(reference)


class _Stop(Exception):
    """Raised in place of finalize: a run killed after its last shard."""


@pytest.fixture(scope="module")
def unfinished(tmp_path_factory) -> Path:
    """Every shard of SPEC written, not finalized (tests resume copies of it)."""
    root = tmp_path_factory.mktemp("unfinished") / "bank"

    def stop(*args, **kwargs):
        raise _Stop

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(generate_module, "finalize", stop)
        with pytest.raises(_Stop):
            generate(SPEC, root, workers=1, progress=False)
    assert len(list((root / WORK_DIR / "shards").glob("episode-*.parquet"))) == N
    return root


@pytest.mark.parametrize("fault", ["truncate", "flip", "truncate-without-digest"])
def test_resume_generates_a_damaged_shard_again(reference, unfinished, tmp_path, monkeypatch,
                                                fault) -> None:
    out = tmp_path / "bank"
    shutil.copytree(unfinished, out)
    good = shard_path(out, 1).read_bytes()
    (flip if fault == "flip" else truncate)(shard_path(out, 1))
    if fault == "truncate-without-digest":  # the read-back check, not the digest, must see it
        digest_path(out, 1).unlink()
    packed = {}
    real = generate_module.finalize

    def spy(root, header, episodes):
        packed.update({i: shard_path(root, i).read_bytes() for i in range(episodes)})
        return real(root, header, episodes)

    monkeypatch.setattr(generate_module, "finalize", spy)
    res = CliRunner().invoke(dataset_app, ["generate", "--env", ENV, "--episodes", str(N),
                                           "--env-kwargs", json.dumps(KWARGS), "--quiet",
                                           "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert f"generated 1, resumed past {N - 1}, 1 damaged shard(s) generated again" in \
        res.output
    assert packed[1] == good, "same seed, same shard bytes"
    assert verify(out) == []
    assert _fingerprint(out) == _fingerprint(reference)


def test_rerun_over_a_damaged_finished_dataset_reports_it(reference, tmp_path) -> None:
    out = tmp_path / "bank"
    shutil.copytree(reference, out)
    data = DATA_PATH.format(chunk_index=0, file_index=0)
    flip(out / data)
    before = {rel: (out / rel).read_bytes() for rel in dataset_files(out)}
    with pytest.raises(DatasetCorrupt, match=f"{data} does not match its checksum"):
        generate(SPEC, out, workers=1, progress=False)
    assert {rel: (out / rel).read_bytes() for rel in dataset_files(out)} == before
    res = CliRunner().invoke(dataset_app, ["generate", "--env", ENV, "--episodes", str(N),
                                           "--env-kwargs", json.dumps(KWARGS), "--out",
                                           str(out)])
    assert res.exit_code == 1 and "contactbench dataset verify" in res.output
    assert "Traceback" not in res.output


def test_other_settings_in_the_same_folder_are_refused(reference) -> None:
    res = CliRunner().invoke(dataset_app, ["generate", "--env", ENV, "--episodes", "5",
                                           "--out", str(reference), "--env-kwargs",
                                           json.dumps(KWARGS)])
    assert res.exit_code == 2
    assert "episodes: 3 there, 5 now" in res.output


@pytest.mark.parametrize(("args", "message"), [
    (["--env", "contactbench/Nope-v0"], "unknown env id"),
    (["--env", ENV, "--split", "val"], "split must be one of"),
    (["--env", ENV, "--episodes", "0"], "episodes must be an integer >= 1"),
    (["--env", ENV, "--env-kwargs", "{bad"], "--env-kwargs must be a JSON object"),
    (["--env", ENV, "--env-kwargs", '{"colour": 1}'], "takes no keyword arguments"),
    (["--env", ENV, "--env-kwargs", '{"nominal": "online"}'], "are set for you; use --split"),
    (["--env", ENV, "--policy", "no/such/dir"], "policy must be 'open-loop'"),
    (["--env", ENV, "--executor", "dask"], "executor must be one of"),
    (["--env", ENV, "--ray-address", "auto"], "--ray-address needs --executor ray"),
])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, args, message) -> None:
    res = CliRunner().invoke(dataset_app, ["generate", "--out", str(tmp_path / "o"), *args])
    assert res.exit_code == 2, res.output
    assert message in res.output and "Traceback" not in res.output


def test_cli_verify_and_info(reference, tmp_path) -> None:
    runner = CliRunner()
    ok = runner.invoke(dataset_app, ["verify", str(reference)])
    assert ok.exit_code == 0 and "OK (3 episodes" in ok.output
    info = runner.invoke(dataset_app, ["info", str(reference), "--json"])
    s = json.loads(info.output)
    assert s["episodes"] == N and s["planner_success_rate"] == 1.0
    assert s["features"]["nominal.contact_points"]["shape"] == [64, 3]
    bad = runner.invoke(dataset_app, ["verify", str(tmp_path)])
    assert bad.exit_code == 1 and "meta/contactbench.json is missing" in bad.output
    assert runner.invoke(dataset_app, ["info", str(tmp_path / "x")]).exit_code == 2


def test_env_kwargs_must_be_an_object_with_names():
    from contactbench.datasets.cli import parse_env_kwargs

    assert parse_env_kwargs('{"objects": ["peg"]}') == {"objects": ["peg"]}
    assert parse_env_kwargs(None) == {}
    with pytest.raises(ValueError, match=r"--env-kwargs .*expected a mapping.*got \[1\]"):
        parse_env_kwargs("[1]")
