"""Bad option values end in one clear line and a non-zero exit, never a traceback."""

from __future__ import annotations

from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from airobots_cli.common import NON_NEGATIVE, POSITIVE, Finite
from airobots_cli.main import cli

REPO = Path(__file__).resolve().parents[2]
HOVER = str(REPO / "tests" / "golden" / "hover.mcap")
WAYPOINTS = str(REPO / "tests" / "golden" / "waypoints.mcap")
MISSION = str(REPO / "airobots" / "data" / "mission" / "inspection.toml")

USAGE_ERRORS = [
    (["sim", "--duration", "nan"], "not a finite number"),
    (["sim", "--duration", "-1"], "must be >= 0"),
    (["sim", "--realtime-factor", "inf"], "not a finite number"),
    (["gs", "--duration", "inf"], "not a finite number"),
    (["listen", "23401", "--duration", "nan"], "not a finite number"),
    (["encode", "WRENCH", "fz=1", "--timestamp", "nan"], "not a finite number"),
    (["send", "127.0.0.1:23400", "WRENCH", "fz=1", "--rate", "nan"], "not a finite number"),
    (["check", HOVER, "--tolerance-pos", "nan"], "not a finite number"),
    (["check", HOVER, "--tolerance-pos", "-1"], "must be >= 0"),
    (["check", HOVER, "--open-loop", "--every", "0"], "must be > 0"),
    (["dump", HOVER, "--start", "nan"], "not a finite number"),
    (["replay", "-q", HOVER, "--start", "nan"], "not a finite number"),
    (["replay", "-q", HOVER, "--serve", "--port", "70000"], "1<=x<=65535"),
    (["compare", "-q", HOVER, "--max-error", "nan"], "not a finite number"),
    (
        ["record", "-o", "x.mcap", "--listen", "23410", "--split-size", "0"],
        "must be >= 0.1",
    ),  # a piece is tens of kB of its own
    (["record", "-o", "x.mcap", "--listen", "23410", "--duration", "nan"], "not a finite number"),
    (["view", "--port", "0"], "1<=x<=65535"),
    (["view", "--interval", "-1"], "must be >= 0"),
]


@pytest.mark.parametrize(("args", "message"), USAGE_ERRORS)
def test_a_bad_value_is_a_usage_error(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, args: list[str], message: str
) -> None:
    monkeypatch.chdir(tmp_path)  # anything written lands there
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 2, result.output
    assert isinstance(result.exception, SystemExit)  # click's usage error, not a traceback
    assert message in result.output


@pytest.mark.parametrize(
    ("args", "message", "code"),
    [
        (["gs", "--port-offset", "60000", "--duration", "0.1"], "outside 1..65535", 1),
        # a reading command's bad input is exit 2, its 1 a failed check (README, "Exit codes")
        (["compare", "-q", WAYPOINTS, "--planned", MISSION, "--plot", "x.txt"], "must end in", 2),
        (["compare", "-q", HOVER, "--max-error", "0.1"], "needs a planned path", 2),
    ],
)
def test_a_bad_value_found_later_is_one_error_line(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, args: list[str], message: str, code: int
) -> None:
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == code, result.output
    assert isinstance(result.exception, SystemExit)
    errors = [line for line in result.output.splitlines() if line.startswith("error:")]
    assert len(errors) == 1 and message in errors[0]


def test_finite_bounds() -> None:
    assert NON_NEGATIVE.convert("0", None, None) == 0.0
    assert POSITIVE.convert("1e-9", None, None) == 1e-9
    assert Finite(min=0.01, max=100_000).convert(100_000, None, None) == 100_000
    for bad_type, value in ((POSITIVE, "0"), (NON_NEGATIVE, "-0.5"), (Finite(max=1.0), "2")):
        with pytest.raises(click.BadParameter):
            bad_type.convert(value, None, None)
    for value in ("nan", "inf", "-inf", "x"):
        with pytest.raises(click.BadParameter):
            Finite().convert(value, None, None)
