import os

import pytest


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Every test gets its own cache folder, so regenerated data never leaks between tests or into ~/.cache."""
    monkeypatch.setenv("SB3_SLIL_CACHE", str(tmp_path / "cache"))
    yield


def pytest_configure(config):
    os.environ.setdefault("OMP_NUM_THREADS", "1")


class _KillAt:
    """An SB3 logger stand-in that raises KeyboardInterrupt when the fit dumps iteration ``at`` — a kill at a
    known point of ``DCNF.fit`` (set ``at`` to None to let the fit run through)."""

    def __init__(self, at):
        self.at = at

    def record(self, *args, **kwargs):
        pass

    def dump(self, step=0):
        if step == self.at:
            raise KeyboardInterrupt(f"killed at iteration {step}")


@pytest.fixture
def kill_at():
    return _KillAt



@pytest.fixture
def no_unpickling(monkeypatch):
    """Make every cloudpickle and pickle load fail: what still loads under it unpickled nothing (SB3's ``data``
    member is cloudpickled; ``torch.load(weights_only=True)`` uses its own restricted unpickler, not these)."""
    import pickle

    import cloudpickle

    def refuse(*args, **kwargs):
        raise AssertionError("an unpickling load was called")

    monkeypatch.setattr(cloudpickle, "loads", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    monkeypatch.setattr(pickle, "load", refuse)


def _write_events(folder, points):
    """A TensorBoard event file in ``folder`` with ``points``: {tag: [(step, value), ...]}."""
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(folder))
    for tag, values in points.items():
        for step, value in values:
            writer.add_scalar(tag, value, step)
    writer.close()


@pytest.fixture
def write_events():
    """``write_events(folder, {tag: [(step, value), ...]})``: a TensorBoard event file, as a learner writes."""
    return _write_events
