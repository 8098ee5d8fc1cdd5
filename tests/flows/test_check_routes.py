"""`airobots check` routes: closed loop where the log carries its ground station (the station's
commands compared too), open loop otherwise, and the platform fingerprint behind --exact."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner
from flow_helpers import GOLDEN, copy_log

from airobots.codecs import Wrench, decode
from airobots.fingerprint import FINGERPRINT_METADATA, NUMERIC_KEYS, platform_fingerprint
from airobots.flows import check as check_module
from airobots.flows.check import EXIT_BAD_INPUT, check_log, platform_note
from airobots.log.reader import Datagram, open_log
from airobots_cli.main import cli

HOVER = GOLDEN / "hover.mcap"
WIRE_FORCE_N = 1e-6  # one count of a WRENCH force on the wire


def _bump_wrench(index_wanted: int):  # type: ignore[no-untyped-def]
    """An edit adding one wire count to fx of the `index_wanted`-th WRENCH (0: the kick)."""
    seen = {"n": -1}
    hit: dict[str, float] = {}

    def edit(i: int, dg: Datagram) -> list[Datagram]:
        if dg.packet_type != "WRENCH":
            return [dg]
        seen["n"] += 1
        if seen["n"] != index_wanted:
            return [dg]
        w = decode(dg.data)
        assert isinstance(w, Wrench)
        hit.update(before=w.fx_n, after=w.fx_n + WIRE_FORCE_N)
        bumped = dataclasses.replace(w, fx_n=w.fx_n + WIRE_FORCE_N)
        assert bumped.pack() != dg.data
        return [dataclasses.replace(dg, data=bumped.pack())]

    return edit, hit


def test_the_closed_route_compares_the_station_commands_too() -> None:
    report = check_log(HOVER, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
    assert report.route == "closed"
    assert "JOYSTICK" in report.route_reason and "gains file" in report.route_reason
    channels = {ch.channel: ch for ch in report.channels}
    assert set(channels) == {"POSE", "OMEGA", "MSTATE", "WRENCH", "EEFORCE"}
    # one station packet of each kind per step, the kick included
    assert channels["WRENCH"].compared == channels["POSE"].compared == 600
    assert all(ch.identical == ch.compared and ch.missing == 0 for ch in report.channels)
    assert any(line.startswith("  route: closed (") for line in report.lines())


def test_one_count_in_one_wrench_fails_exact_naming_the_channel_and_time(tmp_path: Path) -> None:
    edit, hit = _bump_wrench(250)  # the WRENCH that starts the step at 2.50 s
    log = copy_log(HOVER, tmp_path / "one_count.mcap", edit)
    result = CliRunner().invoke(cli, ["check", str(log), "--exact"])
    assert result.exit_code == 1, result.output
    assert "first divergence: WRENCH at 2.50 s, fx_n: " in result.output
    report = check_log(log, exact=True)
    d = report.first_divergence
    assert d is not None and (d.channel, d.field, d.error) == ("WRENCH", "fx_n", "bytes differ")
    assert d.recorded == pytest.approx(hit["after"], abs=WIRE_FORCE_N / 2)
    assert d.reflown == pytest.approx(hit["before"], abs=WIRE_FORCE_N / 2)
    wrench = next(ch for ch in report.channels if ch.channel == "WRENCH")
    assert wrench.identical == wrench.compared - 1
    # the log was copied here, so the platform is not the reason, and the report says so once
    assert [line for line in result.output.splitlines() if "platform:" in line] == [
        "  platform: same as the log's (numpy CPU features, BLAS core, versions): not the platform"
    ]
    # one count is far inside the command tolerance
    assert check_log(log).exit_code == 0


def test_an_exact_failure_on_another_platform_says_so_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    edit, _ = _bump_wrench(100)
    log = copy_log(HOVER, tmp_path / "elsewhere.mcap", edit)
    here = platform_fingerprint()
    avx512 = {**here, "numpy_cpu_features": "X86_V2 X86_V3 X86_V4", "blas_core": "SkylakeX"}
    monkeypatch.setattr(check_module, "platform_fingerprint", lambda: avx512)
    lines = check_log(log, exact=True).lines()
    notes = [line for line in lines if "platform:" in line]
    assert len(notes) == 1
    assert "differs from the log's" in notes[0]
    assert f"numpy_cpu_features: {here['numpy_cpu_features']} -> X86_V2 X86_V3 X86_V4" in notes[0]
    assert f"blas_core: {here['blas_core']} -> SkylakeX" in notes[0]
    # a pass needs no excuse
    assert "platform" not in "\n".join(check_log(HOVER, exact=True).lines())
    assert "no platform fingerprint" in platform_note(None)


def test_every_log_records_the_platform_fingerprint(tmp_path: Path) -> None:
    log = copy_log(HOVER, tmp_path / "copy.mcap")
    with open_log(log) as opened:
        assert opened.metadata[FINGERPRINT_METADATA] == platform_fingerprint()
    for golden in sorted(GOLDEN.glob("*.mcap")):
        with open_log(golden) as opened:
            made_on = opened.metadata[FINGERPRINT_METADATA]
        assert set(NUMERIC_KEYS) <= set(made_on)
        assert made_on["numpy"] and made_on["numpy_cpu_features"]


def test_the_fingerprint_follows_numpy_dispatch_limits() -> None:
    env = dict(os.environ, NPY_DISABLE_CPU_FEATURES="X86_V3 X86_V4 AVX512_ICL AVX512_SPR")
    code = (
        "import json; from airobots.fingerprint import platform_fingerprint as f; "
        "print(json.dumps(f()))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    limited = json.loads(out.stdout)["numpy_cpu_features"].split()
    assert not {"X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR"} & set(limited)


def _drop(types: set[str]):  # type: ignore[no-untyped-def]
    return lambda i, dg: [] if dg.packet_type in types else [dg]


def test_a_log_without_pilot_input_goes_the_open_route_and_says_why(tmp_path: Path) -> None:
    log = copy_log(HOVER, tmp_path / "no_joystick.mcap", _drop({"JOYSTICK"}))
    report = check_log(log, exact=True)
    assert report.exit_code == 0, "\n".join(report.lines())
    assert report.route == "open" and "no pilot input (JOYSTICK)" in report.route_reason
    assert [ch.channel for ch in report.channels] == ["POSE", "OMEGA", "MSTATE"]
    result = CliRunner().invoke(cli, ["check", str(log), "--route", "closed"])
    assert result.exit_code == EXIT_BAD_INPUT
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and "no pilot input (JOYSTICK)" in errors[0]


def test_route_open_flies_the_recorded_commands_of_a_closed_loop_log() -> None:
    report = check_log(HOVER, exact=True, route="open")
    assert report.exit_code == 0, "\n".join(report.lines())
    assert report.route == "open" and "--route open" in report.route_reason
    assert report.commands == 1200  # WRENCH and EEFORCE of 600 steps
    result = CliRunner().invoke(cli, ["check", str(GOLDEN / "joystick.mcap"), "--route", "open"])
    assert result.exit_code == EXIT_BAD_INPUT and "no recorded commands" in result.output


@pytest.mark.slow
def test_a_last_bit_difference_holds_closed_loop_and_blows_up_open_loop(tmp_path: Path) -> None:
    """Another CPU's float kernels, emulated: the start 1 nm and 1e-12 rad off (far below the
    wire's 1e-6). On recorded commands the unstable vehicle amplifies it to metres; with the
    ground station in the loop it stays inside the default tolerances."""
    nudged = tmp_path / "nudged.toml"
    nudged.write_text("[start]\nposition_ned_m = [1e-9, -1e-9, 0.0]\nyaw_rad = 1e-12\n")
    closed = check_log(GOLDEN / "cinputs.mcap", vehicle=nudged)
    assert closed.route == "closed" and closed.exit_code == 0, "\n".join(closed.lines())
    opened = check_log(GOLDEN / "cinputs.mcap", vehicle=nudged, route="open")
    assert opened.exit_code == 1
    assert opened.channels[0].max_error["position"] > 0.5
