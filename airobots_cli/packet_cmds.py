"""Packet-level debugging: decode, encode, send, listen."""

from __future__ import annotations

import json
import selectors
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import click

from airobots.codecs import decode as decode_packet
from airobots.codecs import ticks_from_ns
from airobots.codecs.dispatch import packet_class
from airobots.codecs.stats import TrafficStats
from airobots.codecs.text import build_packet, format_packet, packet_to_json
from airobots.errors import PacketError
from airobots.net import bind_udp, send_socket
from airobots_cli.common import (
    FINITE,
    NON_NEGATIVE,
    PORT,
    Finite,
    fail,
    handle_errors,
    parse_host_port,
)


def _hex_bytes(text: str) -> bytes | None:
    cleaned = "".join(text.split()).removeprefix("0x")
    try:
        return bytes.fromhex(cleaned)
    except ValueError:
        return None


@click.command("decode")
@click.argument("hex_packets", nargs=-1, metavar="HEX...")
@click.option(
    "--file",
    "file_path",
    type=click.Path(path_type=Path),
    help="raw datagrams, one hex string a line",
)
@click.option("--json", "as_json", is_flag=True, help="one JSON object a line")
@handle_errors
def decode(hex_packets: tuple[str, ...], file_path: Path | None, as_json: bool) -> None:
    """Decode datagrams given as hex; exit 1 if any was rejected."""
    inputs = list(hex_packets)
    if file_path is not None:
        if not file_path.exists():
            fail(f"no such file: {file_path}", 2)
        if not file_path.is_file():
            fail(f"not a file: {file_path}", 2)
        try:
            text = file_path.read_text()
        except UnicodeDecodeError:
            fail(f"{file_path} is not a text file of hex lines", 2)
        inputs += [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.startswith("#")]
    if not inputs:
        fail("give HEX packets or --file FILE", 2)
    rejected = 0
    for text in inputs:
        data = _hex_bytes(text)
        if data is None:
            rejected += 1
            _emit_reject(as_json, text, "not_hex", f"not a hex string: {text!r}")
            continue
        try:
            packet = decode_packet(data)
        except PacketError as err:
            rejected += 1
            _emit_reject(as_json, text, err.reason, str(err))
            continue
        if as_json:
            click.echo(json.dumps({"ok": True, "size": len(data), **packet_to_json(packet)}))
        else:
            click.echo(format_packet(packet))
    if rejected:
        sys.exit(1)


def _emit_reject(as_json: bool, text: str, reason: str, message: str) -> None:
    if as_json:
        click.echo(json.dumps({"ok": False, "reason": reason, "error": message, "hex": text}))
    else:
        click.echo(f"REJECTED {reason}: {message}")


def _timestamp_ticks(timestamp_s: float | None) -> int | None:
    if timestamp_s is None:
        return None
    if timestamp_s < 0:
        raise click.BadParameter("must be >= 0", param_hint="--timestamp")
    return round(timestamp_s * 10_000)


@click.command("encode")
@click.argument("type_name", metavar="TYPE")
@click.argument("assignments", nargs=-1, metavar="FIELD=VALUE...")
@click.option("--timestamp", "timestamp_s", type=FINITE, help="sender clock in seconds")
def encode(type_name: str, assignments: tuple[str, ...], timestamp_s: float | None) -> None:
    """Build one packet from fields in physical units and print it as hex.

    Example: airobots encode WRENCH fz=-17.6 buttons=8
    """
    try:
        packet = build_packet(type_name, list(assignments), _timestamp_ticks(timestamp_s))
    except PacketError as err:
        fail(str(err), 2)
    click.echo(packet.pack().hex())


@click.command("send")
@click.argument("target", metavar="HOST:PORT")
@click.argument("type_name", metavar="TYPE")
@click.argument("assignments", nargs=-1, metavar="FIELD=VALUE...")
@click.option(
    "--rate",
    "rate_hz",
    type=Finite(min=0.01, max=100_000),
    default=100.0,
    show_default=True,
)
@click.option("--count", "count", type=click.IntRange(min=1), default=1, show_default=True)
@click.option(
    "--timestamp",
    "timestamp_s",
    type=FINITE,
    help="fixed sender clock in seconds (default: running clock)",
)
@click.option("--quiet", is_flag=True, help="do not print each packet")
@handle_errors
def send(
    target: str,
    type_name: str,
    assignments: tuple[str, ...],
    rate_hz: float,
    count: int,
    timestamp_s: float | None,
    quiet: bool,
) -> None:
    """Send crafted packets to HOST:PORT, to poke a running simulator or ground station."""
    host, port = parse_host_port(target)
    fixed = _timestamp_ticks(timestamp_s)
    try:
        cls = packet_class(type_name)
        # parsed once, before a socket opens; each send only restamps it
        template = build_packet(type_name, list(assignments), fixed)
    except PacketError as err:
        fail(str(err), 2)
    timestamp_given = fixed is not None or any(
        a.partition("=")[0].strip().lower() == "timestamp" for a in assignments
    )
    sock = send_socket(host)
    period_ns = int(1e9 / rate_hz)
    start_ns = time.monotonic_ns()
    try:
        for i in range(count):
            deadline = start_ns + i * period_ns
            while (now := time.monotonic_ns()) < deadline:
                time.sleep(min(0.002, (deadline - now) / 1e9))
            packet = (
                template
                if timestamp_given
                else replace(template, timestamp=ticks_from_ns(now - start_ns, cls.WIDTH))  # type: ignore[type-var]
            )
            sock.sendto(packet.pack(), (host, port))
            if not quiet:
                click.echo(format_packet(packet))
    finally:
        sock.close()
    click.echo(f"sent {count} {cls.TYPE.name} to {host}:{port}", err=True)


@click.command("listen")
@click.argument("ports", nargs=-1, type=PORT, required=True, metavar="PORT...")
@click.option("--host", default="127.0.0.1", show_default=True, help="address to bind")
@click.option("--json", "as_json", is_flag=True, help="one JSON object a line")
@click.option("--duration", "duration_s", type=NON_NEGATIVE, help="stop after S seconds")
@handle_errors
def listen(ports: tuple[int, ...], host: str, as_json: bool, duration_s: float | None) -> None:
    """Print every datagram arriving on PORTs, decoded or rejected; counts on exit."""
    from airobots.recorder.capture import KernelDrops

    selector = selectors.DefaultSelector()
    socks = []
    drops = KernelDrops()  # like `record`: what the kernel dropped is counted, not lost silently
    for port in ports:
        try:
            sock = bind_udp(port, host)
        except OSError as err:
            fail(f"cannot listen on {host}:{port}: {err.strerror}", 1)
        KernelDrops.enable(sock)
        socks.append(sock)
        selector.register(sock, selectors.EVENT_READ, port)
    stats = TrafficStats()
    stop = False

    def on_signal(signum: int, frame: object) -> None:
        nonlocal stop
        stop = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    start_ns = time.monotonic_ns()
    end_ns = start_ns + int(duration_s * 1e9) if duration_s is not None else None
    click.echo(f"listening on {host} ports {', '.join(map(str, ports))}", err=True)
    try:
        while not stop:
            now = time.monotonic_ns()
            if end_ns is not None and now >= end_ns:
                break
            timeout = 0.2 if end_ns is None else min(0.2, (end_ns - now) / 1e9)
            for key, _ in selector.select(timeout):
                ready: Any = key.fileobj
                while True:
                    try:
                        data, src = drops.recv(ready)
                    except BlockingIOError:
                        break
                    t_ns = time.monotonic_ns() - start_ns
                    packet, rejection = stats.feed(data, t_ns)
                    _print_datagram(as_json, key.data, src, t_ns, data, packet, rejection)
    finally:
        for sock in socks:
            drops.settle(sock)
            sock.close()
    if as_json:
        click.echo(json.dumps({"summary": {**stats.summary(), "kernel_drops": drops.total}}))
    else:
        click.echo(stats.table())
        click.echo(f"dropped by the kernel {drops.total} (receive buffer full)")


def _print_datagram(
    as_json: bool, port: int, src: Any, t_ns: int, data: bytes, packet: Any, err: PacketError | None
) -> None:
    t_s = t_ns / 1e9
    if as_json:
        row: dict[str, Any] = {
            "t_s": round(t_s, 6),
            "port": port,
            "src": f"{src[0]}:{src[1]}",
            "size": len(data),
        }
        if err is None:
            row.update(ok=True, **packet_to_json(packet))
        else:
            row.update(ok=False, reason=err.reason, error=str(err), hex=data.hex())
        click.echo(json.dumps(row))
    elif err is None:
        click.echo(f"{t_s:10.4f} :{port} {format_packet(packet)}")
    else:
        click.echo(f"{t_s:10.4f} :{port} REJECTED {err.reason}: {err}")
