"""Test-wide settings: the derived-data cache lives in a temporary folder, never in ~/.cache."""

import pytest


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOS_BENCH_CACHE", str(tmp_path_factory.getbasetemp() / "sos-bench-cache"))
