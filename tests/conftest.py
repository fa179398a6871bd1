import os

import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Every test gets its own cache folder, so regenerated data never leaks between tests or into ~/.cache."""
    monkeypatch.setenv("SB3_SLIL_CACHE", str(tmp_path / "cache"))
    yield


def pytest_configure(config):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
