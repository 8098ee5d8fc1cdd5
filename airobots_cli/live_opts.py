"""`--live rerun|foxglove` and its options, shared by `record`, `sim` and `demo`."""

from __future__ import annotations

import ipaddress
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import click

from airobots_cli.common import PORT

F = TypeVar("F", bound=Callable[..., Any])


def live_options(func: F) -> F:
    """The live-view options (airobots.log.live)."""
    from airobots.log.live import DEFAULT_FOXGLOVE_PORT, DEFAULT_RERUN_URL

    options = [
        click.option(
            "--live",
            "live",
            multiple=True,
            type=click.Choice(["rerun", "foxglove"]),
            help="stream the flight live to a viewer as it is recorded (repeatable)",
        ),
        click.option(
            "--rerun-url",
            default=DEFAULT_RERUN_URL,
            show_default=True,
            help="--live rerun: the viewer's gRPC endpoint",
        ),
        click.option(
            "--foxglove-host",
            default="127.0.0.1",
            show_default=True,
            help="--live foxglove: address the WebSocket server binds",
        ),
        click.option(
            "--foxglove-port",
            type=PORT,
            default=DEFAULT_FOXGLOVE_PORT,
            show_default=True,
            help="--live foxglove: port of the WebSocket server",
        ),
    ]
    for option in reversed(options):
        func = option(func)
    return func


def _check_host(host: str) -> None:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            raise click.BadParameter(
                f"expected an IP address or localhost, got {host!r}", param_hint="--foxglove-host"
            ) from None


def open_live(
    live: Sequence[str],
    rerun_url: str,
    foxglove_host: str,
    foxglove_port: int,
    vehicle: Any = None,
    scene: Any = None,
    recording_id: str | None = None,
) -> Any:
    """The LiveHub of the sinks asked for, started servers and connections; None without
    --live. A port in use or a bad url is one error line (LogError, ViewerError)."""
    if not live:
        return None
    from airobots.log.live import LiveHub, LiveSink

    sinks: list[LiveSink] = []
    try:
        for name in dict.fromkeys(live):  # each sink once
            if name == "foxglove":
                _check_host(foxglove_host)
                from airobots.recorder.live import FoxgloveLive

                fox = FoxgloveLive(foxglove_host, foxglove_port)
                sinks.append(fox)
                click.echo(f"live: Foxglove WebSocket on ws://{foxglove_host}:{fox.port}", err=True)
            else:
                from airobots.viewers.live_rerun import RerunLive

                rerun = RerunLive(rerun_url, vehicle, scene, recording_id)
                sinks.append(rerun)
                if rerun.error is not None:  # flying on, the log is what matters
                    click.echo(f"live: warning: {rerun.error}; nothing is sent live", err=True)
                else:
                    click.echo(f"live: Rerun to {rerun_url}", err=True)
    except BaseException:
        for s in sinks:
            s.close()
        raise
    return LiveHub(sinks)


def live_flush_types() -> frozenset[Any]:
    """The packet types whose arrival processes the recorder's batch at once (live POSE)."""
    from airobots.codecs import PacketType

    return frozenset({PacketType.POSE})


def echo_live(stats: dict[str, Any], err: bool = False) -> None:
    """The end-of-run lines of what the live views dropped (to stderr with `err`)."""
    for sink, counts in stats.get("live_dropped", {}).items():
        total = sum(counts.values())
        worst = ", ".join(f"{t}={n}" for t, n in sorted(counts.items(), key=lambda kv: -kv[1])[:4])
        click.echo(
            f"live {sink}: {total} messages dropped" + (f" ({worst})" if worst else ""), err=err
        )
    for sink, text in stats.get("live_errors", {}).items():
        click.echo(f"live {sink} stopped: {text}", err=err)
