"""A config or plan file that is not UTF-8 text is one error line from every command that
reads one, like a TOML syntax error, never a UnicodeDecodeError traceback; exit 2 from a
command that reads a log (its 1 is a check that failed), 1 from the others."""

from __future__ import annotations

from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots_cli.main import cli

GOLDEN = Path(__file__).parents[1] / "golden"
HOVER = str(GOLDEN / "hover.mcap")
NOT_UTF8 = b"\xff\xfe\x80 = [\x00\x9c" + bytes(range(128, 256)) * 4
READING = {"info", "dump", "replay", "compare", "export", "check", "diff"}


@pytest.mark.parametrize(
    "args",
    [
        ["sim", "--vehicle", "{f}.toml"],
        ["sim", "--scene", "{f}.toml"],
        ["gs", "--mission", "{f}.toml"],
        ["gs", "--gains", "{f}.toml"],
        ["gs", "--vehicle", "{f}.toml"],
        ["joystick", "--mapping", "{f}.toml"],
        ["check", "--vehicle", "{f}.toml", HOVER],
        ["compare", HOVER, "--planned", "{f}.toml"],
        ["compare", HOVER, "--planned", "{f}.pcap"],
        ["replay", HOVER, "--planned", "{f}.toml", "--save", "{f}.rrd", "-q"],
    ],
    ids=lambda a: " ".join(x for x in a if not x.startswith("/") and "{f}" not in x),
)
def test_undecodable_file_is_one_error_line(tmp_path: Path, args: list[str]) -> None:
    stem = str(tmp_path / "rand")
    for ext in (".toml", ".pcap"):
        Path(stem + ext).write_bytes(NOT_UTF8)
    argv = [a.replace("{f}", stem) for a in args]
    result = CliRunner().invoke(cli, argv)
    # a reading command's bad input is exit 2, as click's bad option (README, "Exit codes")
    assert result.exit_code == (2 if args[0] in READING else 1), result.output
    assert "Traceback" not in result.output
    assert not isinstance(result.exception, UnicodeDecodeError)
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1, result.output
    assert "UTF-8" in errors[0] or "expected a mission .toml" in errors[0]
