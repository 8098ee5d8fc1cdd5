"""Any bytes at all: recorded once, exactly, flagged valid exactly when the codec accepts them."""

from __future__ import annotations

import tempfile
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.codecs import Omega, Pose, Wrench, decode
from airobots.errors import PacketError
from airobots.log.reader import open_log
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig

GOOD = [
    Wrench(1, 2, 3, 4, 5, 6, 8, 9).pack(),
    Pose(1, 2, 3, 0.1, 0.2, 0.3, 4).pack(),
    Omega(1, 2, 3, 4).pack(),
]


def _mutate(data: bytes, where: int, value: int) -> bytes:
    buf = bytearray(data)
    buf[where % len(buf)] = value
    return bytes(buf)


datagram = st.one_of(
    st.binary(max_size=80),
    st.builds(_mutate, st.sampled_from(GOOD), st.integers(0, 100), st.integers(0, 255)),
    st.sampled_from(GOOD),
    st.builds(bytes.__add__, st.sampled_from(GOOD), st.binary(min_size=1, max_size=3)),
)


def _valid(data: bytes) -> bool:
    try:
        decode(data)
    except PacketError:
        return False
    return True


@settings(max_examples=25, deadline=None)
@given(st.lists(datagram, min_size=1, max_size=60))
def test_any_datagrams_round_trip_with_the_codecs_verdict(datagrams):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "f.mcap"
        rec = FlightRecorder(path, RecorderConfig(batch_max=7))
        for k, data in enumerate(datagrams):
            rec.record(None, data, ("127.0.0.1", 1), ("127.0.0.1", 2), 1_000 + k)
        rec.close()
        with open_log(path) as log:
            got = list(log.datagrams())
    assert [d.data for d in got] == datagrams
    assert [d.valid for d in got] == [_valid(d) for d in datagrams]
    assert all(d.reject_reason for d in got if not d.valid)
