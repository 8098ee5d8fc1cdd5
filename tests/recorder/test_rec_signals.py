"""`airobots record` as a process: SIGKILL loses at most the last second, SIGTERM closes cleanly."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from airobots.codecs import Wrench
from airobots.log.reader import open_log

AIROBOTS = [str(Path(sys.executable).parent / "airobots")]


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _start(out: Path, port: int) -> subprocess.Popen:
    proc = subprocess.Popen(
        [*AIROBOTS, "record", "-o", str(out), "--listen", str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    line = proc.stderr.readline()  # "recording listen on ..." once the socket is bound
    assert "recording" in line, line
    return proc


def _send(port: int, seconds: float, rate_hz: float = 200.0) -> list[tuple[float, bytes]]:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = []
    start = time.monotonic()
    k = 0
    while time.monotonic() - start < seconds:
        data = Wrench(0.001 * k, 0.0, -9.8, 0.0, 0.0, 0.0, 0, k).pack()
        tx.sendto(data, ("127.0.0.1", port))
        sent.append((time.monotonic(), data))
        k += 1
        time.sleep(max(0.0, start + k / rate_hz - time.monotonic()))
    tx.close()
    return sent


@pytest.mark.slow
def test_sigkill_loses_at_most_the_last_second(tmp_path):
    port = _free_port()
    proc = _start(tmp_path / "f.mcap", port)
    sent = _send(port, 2.5)
    kill_time = time.monotonic()
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    proc.stdout.close()
    proc.stderr.close()
    # the recording lives in its side file until it is closed; recover finds it by the name
    assert not (tmp_path / "f.mcap").exists() and (tmp_path / "f.partial.mcap").is_file()
    fixed = subprocess.run(
        [*AIROBOTS, "recover", str(tmp_path / "f.mcap"), "-o", str(tmp_path / "fixed.mcap")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert fixed.returncode == 0, fixed.stderr
    assert "side file" in fixed.stderr and "lost the last" in fixed.stdout
    with open_log(tmp_path / "fixed.mcap") as log:
        got = [d.data for d in log.datagrams()]
    must_have = [data for t, data in sent if t < kill_time - 1.0]
    assert len(must_have) > 250
    assert got[: len(must_have)] == must_have
    assert got == [data for _, data in sent[: len(got)]]  # nothing out of order or twice


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_sigint_close_the_file_and_print_a_summary(tmp_path, sig):
    port = _free_port()
    proc = _start(tmp_path / "f.mcap", port)
    sent = _send(port, 0.3)
    time.sleep(0.2)
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=10)
    assert proc.returncode == 0, err
    assert f"recorded {len(sent)} datagrams" in out
    with open_log(tmp_path / "f.mcap") as log:  # indexed: no recover needed
        assert [d.data for d in log.datagrams()] == [data for _, data in sent]
        assert log.metadata["airobots"]["mode"] == "listen"
