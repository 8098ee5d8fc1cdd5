"""decode / encode / send / listen as a user runs them, send and listen over real loopback UDP."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from airobots.codecs import Wrench, decode
from airobots.net import free_udp_port

AIROBOTS = [sys.executable, "-m", "airobots_cli"]


def run(*args: str, timeout: float = 30) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*AIROBOTS, *args], capture_output=True, text=True, timeout=timeout)


def test_version_and_help() -> None:
    out = run("--version")
    assert out.returncode == 0 and "airobots 0.1.0" in out.stdout
    helped = run("--help")
    assert helped.returncode == 0
    for name in ("decode", "encode", "send", "listen"):
        assert name in helped.stdout


def test_encode_decode_round_trip() -> None:
    out = run("encode", "WRENCH", "fz=-17.6", "buttons=8", "--timestamp", "1.5")
    assert out.returncode == 0
    packet = decode(bytes.fromhex(out.stdout.strip()))
    assert packet == Wrench(0, 0, -17.6, 0, 0, 0, 8, 15000)
    shown = run("decode", out.stdout.strip())
    assert shown.returncode == 0
    assert (
        "WRENCH" in shown.stdout and "fz_n=-17.6 N" in shown.stdout and "1.5000 s" in shown.stdout
    )


def test_encode_errors_exit_2() -> None:
    unknown = run("encode", "WRENCH", "fq=1")
    assert unknown.returncode == 2 and "no field 'fq'" in unknown.stderr
    assert "Traceback" not in unknown.stderr
    out_of_range = run("encode", "JOYSTICK", "axis_a=2000")
    assert out_of_range.returncode == 2 and "0..1024" in out_of_range.stderr
    bad_type = run("encode", "NOPE")
    assert bad_type.returncode == 2


def test_decode_file_json_and_rejections(tmp_path: Path) -> None:
    good = Wrench(1, 2, 3, 0, 0, 0, 0, 0).pack().hex()
    lines = tmp_path / "datagrams.txt"
    lines.write_text(f"# a comment\n{good}\n0102\nzz\n")
    out = run("decode", "--file", str(lines), "--json")
    assert out.returncode == 1
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert rows[0]["ok"] and rows[0]["type"] == "WRENCH" and rows[0]["fields"]["fy_n"] == 2
    assert [r.get("reason") for r in rows[1:]] == ["short", "not_hex"]
    missing = run("decode", "--file", str(tmp_path / "nope.txt"))
    assert missing.returncode == 2 and "no such file" in missing.stderr
    folder = run("decode", "--file", str(tmp_path))
    assert folder.returncode == 2 and "not a file" in folder.stderr


@pytest.mark.slow
def test_send_and_listen_over_loopback() -> None:
    """send paces and stamps, listen decodes, rejects by reason and sums up; listen is
    ended by SIGTERM once it has printed all 22 datagrams (its --duration an upper bound),
    so the summary is the one a user's Ctrl-C prints."""
    port = free_udp_port()
    listener = subprocess.Popen(
        [*AIROBOTS, "listen", str(port), "--json", "--duration", "8"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},  # each row as it is printed
    )
    try:
        # its first stderr line comes once the socket is bound (start-up can take seconds
        # under load; a fixed sleep lost the first datagrams)
        assert listener.stderr is not None
        assert "listening on" in listener.stderr.readline()
        sent = run(
            "send",
            f"127.0.0.1:{port}",
            "WRENCH",
            "fz=-17.6",
            "buttons=8",
            "--count",
            "20",
            "--rate",
            "100",
        )
        assert sent.returncode == 0, sent.stderr
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            raw.sendto(b"\x05\x00\x01", ("127.0.0.1", port))
            bad_crc = bytearray(Wrench(0, 0, 0, 0, 0, 0, 0, 0).pack())
            bad_crc[-4] ^= 1
            raw.sendto(bytes(bad_crc), ("127.0.0.1", port))
        assert listener.stdout is not None
        printed = []
        while len(printed) < 22 and (line := listener.stdout.readline()):
            printed.append(line)
        listener.terminate()
        stdout, _stderr = listener.communicate(timeout=20)
    finally:
        listener.kill()
    rows = [json.loads(line) for line in [*printed, *stdout.splitlines(keepends=True)]]
    packets = [r for r in rows if r.get("ok")]
    assert len(packets) == 20
    assert all(r["type"] == "WRENCH" and r["fields"]["fz_n"] == -17.6 for r in packets)
    stamps = [r["fields"]["timestamp"] for r in packets]
    assert stamps == sorted(stamps)
    summary = rows[-1]["summary"]
    assert summary["types"]["WRENCH"]["count"] == 20
    assert 50 < summary["types"]["WRENCH"]["rate_hz"] < 200
    assert summary["rejected"] == {"bad_crc": 1, "short": 1}


@pytest.mark.slow
def test_listen_counts_what_the_kernel_dropped() -> None:
    """A listener that cannot keep up (stopped here) says how many datagrams the kernel
    dropped, as `record` does: received + dropped = sent."""
    import signal

    port = free_udp_port()
    listener = subprocess.Popen(
        [*AIROBOTS, "listen", str(port), "--json", "--duration", "8"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sent = 0
    try:
        assert "listening" in listener.stderr.readline()  # bound
        os.kill(listener.pid, signal.SIGSTOP)
        data = Wrench(0, 0, -17.6, 0, 0, 0, 0, 0).pack()
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as raw:
            for _ in range(40_000):  # far more than a receive buffer holds
                raw.sendto(data, ("127.0.0.1", port))
                sent += 1
        os.kill(listener.pid, signal.SIGCONT)
        stdout, _stderr = listener.communicate(timeout=60)
    finally:
        listener.kill()
    summary = json.loads(stdout.splitlines()[-1])["summary"]
    assert summary["kernel_drops"] > 0
    assert summary["datagrams"] + summary["kernel_drops"] == sent
