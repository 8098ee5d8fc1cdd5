"""One verdict on a bad log from every command that reads one (the one reader):
- a chunk damaged in the middle (bytes flipped, not cut) is a LogError that names the
  file and `airobots recover`: one error line, never a ZstdError or KeyError traceback;
- a file cut in half (no summary: a recorder killed mid-flight) is read up to its last
  complete chunk with ONE warning line saying how much is there; `check` fails it."""

from __future__ import annotations

import io
from pathlib import Path

import pytest
import zstandard
from click.testing import CliRunner
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from airobots.errors import LogError
from airobots.log.flight import load_flight
from airobots.log.reader import open_log
from airobots_cli.main import cli

HOVER = Path(__file__).parents[1] / "golden" / "hover.mcap"


def _middle_chunk(data: bytes) -> tuple[int, bytes, int]:
    """(file offset, compressed records, uncompressed size) of the middle chunk."""
    chunks = [
        rec
        for rec in StreamReader(io.BytesIO(data), emit_chunks=True).records
        if isinstance(rec, Chunk)
    ]
    chunk = chunks[len(chunks) // 2]
    assert chunk.compression == "zstd"
    return data.index(chunk.data[:64]), chunk.data, chunk.uncompressed_size


def _refused(blob: bytes, size: int) -> bool:
    try:
        zstandard.ZstdDecompressor().decompress(blob, max_output_size=size)
    except zstandard.ZstdError:
        return True
    return False


def _damaged(tmp_path: Path, how: str) -> Path:
    """hover.mcap with bytes flipped inside its middle chunk: `zstd` so that zstd refuses
    the chunk, `garbage` so that it still decompresses, to wrong records."""
    data = bytearray(HOVER.read_bytes())
    offset, blob, size = _middle_chunk(bytes(data))
    for start in range(len(blob) // 2, len(blob) - 64, 97):
        flipped = bytearray(blob)
        for i in range(start, start + 16):
            flipped[i] ^= 0x5A
        if _refused(bytes(flipped), size) == (how == "zstd"):
            data[offset : offset + len(blob)] = flipped
            break
    else:  # pragma: no cover - the golden log changed beyond this search
        raise AssertionError(f"no {how} damage found in {HOVER}")
    path = tmp_path / f"{how}.mcap"
    path.write_bytes(bytes(data))
    return path


@pytest.mark.parametrize("how", ["zstd", "garbage"])
def test_reader_turns_a_damaged_chunk_into_a_log_error(tmp_path: Path, how: str) -> None:
    path = _damaged(tmp_path, how)
    with open_log(path) as log, pytest.raises(LogError, match="damaged") as info:
        list(log.datagrams())
    assert str(path) in str(info.value)
    with open_log(path) as log, pytest.raises(LogError, match="damaged"):
        log.message_times()
    with open_log(path) as log, pytest.raises(LogError, match="damaged"):
        list(log.messages())


def test_viewer_scan_turns_a_chunk_that_does_not_decompress_into_a_log_error(
    tmp_path: Path,
) -> None:
    path = _damaged(tmp_path, "zstd")
    with pytest.raises(LogError, match="damaged") as info:
        load_flight(path)
    assert str(path) in str(info.value)


def test_zstd_damage_is_a_zstd_error_underneath(tmp_path: Path) -> None:
    """The corruption the tests use is the one users met: zstd refuses the chunk."""
    path = _damaged(tmp_path, "zstd")
    with open_log(path) as log, pytest.raises(LogError) as info:
        list(log.datagrams())
    assert isinstance(info.value.__cause__, zstandard.ZstdError)


COMMANDS = [
    ["info", "{f}"],
    ["dump", "{f}"],
    ["diff", "{f}", str(HOVER)],
    ["diff", str(HOVER), "{f}"],
    ["compare", "{f}"],
    ["compare", str(HOVER), "--planned", "{f}"],
    ["replay", "{f}", "--save", "{rrd}", "-q"],
    ["check", "{f}"],
    ["check", "--open-loop", "{f}"],
]


def _ids(args: list[str]) -> str:
    return " ".join(a if a.startswith("-") else "bad" if a == "{f}" else "good" for a in args)


@pytest.mark.parametrize("args", COMMANDS, ids=[_ids(a) for a in COMMANDS])
def test_commands_print_one_error_line_for_a_damaged_log(tmp_path: Path, args: list[str]) -> None:
    path = _damaged(tmp_path, "zstd")
    argv = [a.replace("{f}", str(path)).replace("{rrd}", str(tmp_path / "o.rrd")) for a in args]
    result = CliRunner().invoke(cli, argv)
    assert result.exit_code != 0, result.output
    assert "Traceback" not in result.output
    assert isinstance(result.exception, SystemExit), repr(result.exception)
    errors = [line for line in result.output.splitlines() if "error:" in line]
    assert len(errors) == 1, result.output
    assert path.name in errors[0] and "damaged" in errors[0] and "recover" in errors[0]


def test_a_flipped_chunk_that_still_decompresses_fails_its_crc(tmp_path: Path) -> None:
    path = _damaged(tmp_path, "garbage")
    with pytest.raises(LogError, match="CRC") as info:
        load_flight(path)
    assert str(path) in str(info.value) and "recover" in str(info.value)


def _half(tmp_path: Path) -> Path:
    data = HOVER.read_bytes()
    path = tmp_path / "half.mcap"
    path.write_bytes(data[: len(data) // 2])
    return path


def test_reader_reads_a_half_file_in_place_with_one_warning(tmp_path: Path) -> None:
    path = _half(tmp_path)
    with open_log(HOVER) as whole:
        want = [d.data for d in whole.datagrams()]
    warnings: list[str] = []
    with open_log(path, warn=warnings.append) as log:
        assert not log.complete
        got = [d.data for d in log.datagrams()]
        assert log.message_count == sum(len(v) for v in log.message_times().values())
    assert 0 < len(got) < len(want) and got == want[: len(got)]
    (line,) = warnings
    assert str(path) in line and "no summary" in line and f"{log.message_count} messages" in line


@pytest.mark.parametrize("args", COMMANDS, ids=[_ids(a) for a in COMMANDS])
def test_commands_read_a_half_file_with_one_warning_and_check_fails_it(
    tmp_path: Path, args: list[str]
) -> None:
    path = _half(tmp_path)
    argv = [a.replace("{f}", str(path)).replace("{rrd}", str(tmp_path / "o.rrd")) for a in args]
    result = CliRunner().invoke(cli, argv)
    assert "Traceback" not in result.output
    assert isinstance(result.exception, (SystemExit, type(None))), repr(result.exception)
    warnings = [line for line in result.output.splitlines() if "no summary" in line]
    assert len(warnings) == 1, result.output
    assert path.name in warnings[0] and "messages" in warnings[0]
    assert "error:" not in result.output, result.output
    if args[:2] == ["check", "{f}"]:
        assert result.exit_code != 0 and "FAIL" in result.output, result.output
        # the verdict says why, not a within-tolerance failure with nothing diverging
        (head,) = [line for line in result.output.splitlines() if "FAIL" in line]
        assert "the log is incomplete" in head and "airobots recover" in head, head
