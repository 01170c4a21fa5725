"""Fixtures every reproduce test module shares."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module", autouse=True)
def _private_cache(tmp_path_factory):
    # SDFs built here (once per module) rather than read from ~/.cache.
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CONTACTBENCH_HOME", str(tmp_path_factory.mktemp("sdf_cache")))
        yield


@pytest.fixture(autouse=True)
def _no_assets(monkeypatch):
    # Stand-ins by default; a test that needs the STOCS-3D meshes sets the variable.
    monkeypatch.delenv("CONTACTBENCH_ASSETS_DIR", raising=False)
