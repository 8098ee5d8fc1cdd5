"""flush_writer: a writer that stops taking batches is a stuck WriterStopped, not a hang;
a slow one that finishes within the stall limit is waited for."""

from __future__ import annotations

import pytest

from airobots.viewers import replay
from airobots.viewers.replay import WriterStopped, flush_writer


class _Rec:
    """A recording stream whose flush times out `timeouts` times (or always), then works."""

    def __init__(self, timeouts: int | None, error: str | None = None) -> None:
        self.timeouts, self.error, self.calls = timeouts, error, []

    def flush(self, timeout_sec: float) -> None:
        self.calls.append(timeout_sec)
        if self.error is not None:
            raise RuntimeError(self.error)
        if self.timeouts is None or len(self.calls) <= self.timeouts:
            raise RuntimeError("Flush timed out - not all log messages were sent")


def test_a_writer_that_never_takes_a_batch_is_stuck_after_the_stall_limit(monkeypatch):
    monkeypatch.setattr(replay, "FLUSH_STEP_S", 0.25)
    rec = _Rec(timeouts=None)
    with pytest.raises(WriterStopped, match="took nothing for 1 s") as err:
        flush_writer(rec, stall_s=1.0)  # type: ignore[arg-type]
    assert err.value.stuck
    assert rec.calls == [0.25] * 4  # every wait bounded, none past the limit


def test_a_slow_writer_is_waited_for():
    rec = _Rec(timeouts=3)
    flush_writer(rec, stall_s=60.0)  # type: ignore[arg-type]
    assert len(rec.calls) == 4
    assert all(0 < t <= replay.FLUSH_STEP_S for t in rec.calls)


def test_a_writer_that_shut_down_is_stopped_at_once():
    rec = _Rec(timeouts=0, error="File-writer thread shut down prematurely")
    with pytest.raises(WriterStopped, match="shut down prematurely") as err:
        flush_writer(rec, stall_s=60.0)  # type: ignore[arg-type]
    assert not err.value.stuck
    assert len(rec.calls) == 1
