"""Test-wide settings: the derived-data cache lives in a temporary folder, never in ~/.cache;
``docs_script`` loads a script of docs/ as a module."""

import importlib.util
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("SOS_BENCH_CACHE", str(tmp_path_factory.getbasetemp() / "sos-bench-cache"))


@pytest.fixture
def docs_script():
    """docs_script(name): docs/<name>.py, loaded as a module (docs/ is not a package)."""

    def load(name):
        spec = importlib.util.spec_from_file_location(name, DOCS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module

    return load
