"""README "Exit codes": a missing, garbage, folder or wrong-kind file is one `error:` line,
no traceback and no click usage text, and the command's documented exit: 2 from a reading
command (its 1 is a check that failed), 1 from the others (recover, import, sim, gs, view,
record, demo)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from click.testing import CliRunner

from airobots_cli.main import cli

ROOT = Path(__file__).parents[2]
HOVER = str(ROOT / "tests" / "golden" / "hover.mcap")
SCENE = str(ROOT / "airobots" / "data" / "scene" / "arena.toml")
MISSION = str(ROOT / "airobots" / "data" / "mission" / "inspection.toml")
MISSING, GARBAGE, FOLDER, FILE = "{missing}", "{garbage}", "{folder}", "{file}"

READING = [  # exit 2
    ["info", MISSING],
    ["info", GARBAGE],
    ["info", FOLDER],
    ["info", SCENE],
    ["dump", MISSING],
    ["dump", HOVER, "-o", FOLDER],
    ["replay", MISSING],
    ["replay", HOVER, "--planned", MISSING, "--save", "{out}.rrd"],
    ["replay", HOVER, "--save", FOLDER],
    ["compare", FOLDER],
    ["compare", HOVER, "--planned", GARBAGE],
    ["compare", HOVER, "--plot", FOLDER],
    ["export", MISSING, "-o", "{out}"],
    ["export", GARBAGE, "-o", "{out}"],
    ["check", MISSING],
    ["check", GARBAGE],
    ["check", HOVER, "--vehicle", FOLDER],
    ["check", HOVER, "--vehicle", MISSING],
    ["diff", MISSING, HOVER],
    ["diff", HOVER, GARBAGE],
]
OTHERS = [  # exit 1
    ["recover", MISSING, "-o", "{out}.mcap"],
    ["recover", GARBAGE, "-o", "{out}.mcap"],
    ["recover", FOLDER, "-o", "{out}.mcap"],
    ["recover", SCENE, "-o", "{out}.mcap"],
    ["recover", HOVER, "-o", FOLDER],
    ["import", MISSING + ".pcapng", "-o", "{out}.mcap"],
    ["import", GARBAGE + ".pcapng", "-o", "{out}.mcap"],
    ["import", GARBAGE + ".ulg", "-o", "{out}.mcap"],
    ["import", GARBAGE + ".csv", "-o", "{out}.mcap"],
    ["import", GARBAGE, "-o", "{out}.mcap"],
    ["import", SCENE, "-o", "{out}.mcap"],
    ["import", HOVER, "-o", "{out}.mcap"],  # an MCAP, not a ROS 2 bag
    ["import", FOLDER, "-o", "{out}.mcap"],
    ["import", GARBAGE + ".pcapng", "-o", FOLDER],
    ["sim", "--scene", MISSING],
    ["sim", "--scene", GARBAGE],
    ["sim", "--scene", FOLDER],
    ["sim", "--scene", MISSION],
    ["sim", "--vehicle", FOLDER],
    ["gs", "--mission", MISSING],
    ["gs", "--mission", GARBAGE],
    ["gs", "--mission", FOLDER],
    ["gs", "--mission", SCENE],
    ["gs", "--gains", FOLDER],
    ["view", "--vehicle", FOLDER],
    ["view", "--vehicle", GARBAGE],
    ["view", "--save", FILE],
    ["record", "-o", FOLDER, "--listen", "9"],
    ["record", "-o", "{out}.mcap", "--attach", MISSING, "--listen", "9"],
    ["demo", "--out", FILE],
]


def _argv(tmp_path: Path, args: list[str]) -> list[str]:
    (tmp_path / "folder").mkdir()
    (tmp_path / "file").write_text("a file\n")
    junk = os.urandom(3000)
    for ext in ("", ".pcapng", ".ulg", ".csv"):
        (tmp_path / f"garbage{ext}").write_bytes(b"\xff\xfe" + junk)
    names = {k: str(tmp_path / k.strip("{}")) for k in (MISSING, GARBAGE, FOLDER, FILE, "{out}")}
    out = []
    for a in args:
        for key, value in names.items():
            a = a.replace(key, value)
        out.append(a)
    return out


def _ids(args: list[str]) -> str:
    return " ".join(Path(a).name if "/" in a else a.replace("{", "").replace("}", "") for a in args)


@pytest.mark.parametrize(
    ("args", "code"),
    [(a, 2) for a in READING] + [(a, 1) for a in OTHERS],
    ids=[_ids(a) for a in READING + OTHERS],
)
def test_a_bad_file_is_one_error_line_and_the_documented_exit(
    tmp_path: Path, args: list[str], code: int
) -> None:
    res = CliRunner().invoke(cli, _argv(tmp_path, args))
    lines = res.stderr.splitlines()
    assert res.exit_code == code, res.output
    assert isinstance(res.exception, SystemExit), res.exception  # no traceback
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert "Usage:" not in res.output
