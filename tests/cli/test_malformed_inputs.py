"""A sweep: malformed files thrown at every command that reads one. Each ends in one
error line and a non-zero exit, never a traceback, and leaves its input unchanged; a
reading command (README, "Exit codes") exits 2, as click does for a bad option, since
its 1 means a check that ran and failed."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots_cli.main import cli

GOLDEN = Path(__file__).parents[1] / "golden"
HOVER = str(GOLDEN / "hover.mcap")
RANDOM = bytes((i * 7919 + 13) % 256 for i in range(4096))


def _truncated_log(path: Path) -> None:
    path.write_bytes((GOLDEN / "hover.mcap").read_bytes()[:100])


# name -> how to make the bad file at a path (None: leave it missing)
BAD_FILES: dict[str, Callable[[Path], None] | None] = {
    "missing": None,
    "folder": lambda p: p.mkdir(),
    "random": lambda p: p.write_bytes(RANDOM),
    "empty": lambda p: p.write_bytes(b""),
    "truncated_log": _truncated_log,
    "deep_toml": lambda p: p.write_text("a = " + "[" * 3000 + "1" + "]" * 3000 + "\n"),
    "nan_toml": lambda p: p.write_text("x = nan\n"),
    "text": lambda p: p.write_text("hello, world\n1,2,3\n"),
    "unreadable": lambda p: (p.write_bytes(RANDOM), p.chmod(0)),
}

# every command that reads a file; {f} is the bad file, {o} an output beside it
LOG_READERS = [
    ["info", "{f}.mcap"],
    ["dump", "{f}.mcap"],
    ["dump", "{f}.mcap", "-o", "{o}.txt"],
    ["replay", "-q", "{f}.mcap", "--save", "{o}.rrd"],
    ["compare", "-q", "{f}.mcap"],
    ["recover", "{f}.mcap", "-o", "{o}.mcap"],
    ["check", "{f}.mcap"],
    ["diff", "{f}.mcap", HOVER],
    ["diff", HOVER, "{f}.mcap"],
    ["export", "{f}.mcap", "-o", "{o}_bag"],
    ["compare", "-q", HOVER, "--planned", "{f}.mcap"],
    ["compare", "-q", HOVER, "--planned", "{f}.csv"],
    ["import", "{f}.pcap", "-o", "{o}.mcap"],
    ["import", "{f}.pcapng", "-o", "{o}.mcap"],
    ["import", "{f}.ulg", "-o", "{o}.mcap"],
    ["import", "{f}.csv", "-o", "{o}.mcap"],
    ["decode", "--file", "{f}.txt"],
]
# TOML readers: an empty or text file is not always an error for them (defaults apply)
TOML_READERS = [
    ["sim", "--vehicle", "{f}.toml", "--duration", "0"],
    ["sim", "--scene", "{f}.toml", "--duration", "0"],
    ["gs", "--mission", "{f}.toml", "--duration", "0"],
    ["gs", "--gains", "{f}.toml", "--duration", "0"],
    ["gs", "--vehicle", "{f}.toml", "--duration", "0"],
    ["joystick", "--mapping", "{f}.toml", "--duration", "0"],
    ["check", "--vehicle", "{f}.toml", HOVER],
    ["compare", "-q", HOVER, "--planned", "{f}.toml"],
    ["replay", "-q", HOVER, "--planned", "{f}.toml", "--save", "{o}.rrd"],
]
TOML_BAD = ["missing", "folder", "random", "deep_toml", "nan_toml", "unreadable"]
LOG_BAD = ["missing", "folder", "random", "empty", "truncated_log", "text", "unreadable"]

# documented answers that are not errors: the reader repairs a cut log (info, dump, diff
# and export then report or write what it holds), decode reports each line that is not hex
NOT_ERRORS = {("truncated_log", c) for c in ("info", "dump", "diff", "export")}
NOT_ERRORS |= {("text", "decode")}

# the reading commands: a bad input is exit 2, whichever of them reads it
READING = {"info", "dump", "replay", "compare", "export", "check", "diff"}

CASES = [(args, bad) for args in LOG_READERS for bad in LOG_BAD if (bad, args[0]) not in NOT_ERRORS]
CASES += [(args, bad) for args in TOML_READERS for bad in TOML_BAD]


def _ids(case: tuple[list[str], str]) -> str:
    args, bad = case
    words = [a.replace("{f}", "F").replace("{o}", "O") for a in args if not a.startswith("/")]
    return f"{bad}:{' '.join(words)}"


@pytest.mark.parametrize("case", CASES, ids=[_ids(c) for c in CASES])
def test_a_malformed_file_is_one_error_line(tmp_path: Path, case: tuple[list[str], str]) -> None:
    args, bad = case
    if bad == "unreadable" and os.geteuid() == 0:
        pytest.skip("root reads a file whatever its mode")
    stem, out = tmp_path / "bad", tmp_path / "out"
    argv = [a.replace("{f}", str(stem)).replace("{o}", str(out)) for a in args]
    target = Path(next(a for a in argv if a.startswith(str(stem))))
    make = BAD_FILES[bad]
    if make is not None:
        make(target)
    before = (
        hashlib.sha256(target.read_bytes()).hexdigest()
        if target.is_file() and os.access(target, os.R_OK)
        else None
    )
    result = CliRunner().invoke(cli, argv)
    expected = {2} if args[0] in READING else {1, 2}
    assert result.exit_code in expected, result.output
    assert isinstance(result.exception, SystemExit), repr(result.exception)  # no traceback
    errors = [ln for ln in result.output.splitlines() if ln.lower().startswith("error")]
    assert len(errors) == 1, result.output
    assert "Traceback" not in result.output
    if before is not None:
        assert hashlib.sha256(target.read_bytes()).hexdigest() == before
    assert not list(tmp_path.glob("out*")), "a failed command left an output"
    assert not list(tmp_path.glob("*.partial*")), "a failed command left a side file"
