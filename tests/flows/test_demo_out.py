"""`demo --out`: an earlier demo's folder is replaced, anything else only with --force."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from airobots.errors import OutputError
from airobots.flows.demo import check_demo_out, is_demo_output

AIROBOTS = str(Path(sys.executable).parent / "airobots")


def test_cli_refuses_a_folder_of_other_files_and_touches_nothing(tmp_path: Path) -> None:
    user = tmp_path / "userdir"
    user.mkdir()
    (user / "flight.mcap").write_text("important\n")
    out = subprocess.run(
        [AIROBOTS, "demo", "--no-replay", "--out", str(user)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode != 0 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and "--force" in out.stderr
    assert (user / "flight.mcap").read_text() == "important\n"
    assert sorted(p.name for p in user.iterdir()) == ["flight.mcap"]


def test_an_earlier_demo_is_recognised_by_its_summary(tmp_path: Path) -> None:
    assert check_demo_out(tmp_path / "new") == tmp_path / "new"  # not made here
    assert not (tmp_path / "new").exists()
    check_demo_out(tmp_path)  # an empty folder
    (tmp_path / "summary.json").write_text(json.dumps({"total": 3}))
    assert not is_demo_output(tmp_path)
    with pytest.raises(OutputError, match=r"summary\.json"):
        check_demo_out(tmp_path)
    check_demo_out(tmp_path, force=True)
    summary = {"mission": "m", "mode": "lockstep", "sim_time_s": 1.0, "outputs": {}}
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    assert is_demo_output(tmp_path)
    check_demo_out(tmp_path)
    (tmp_path / "summary.json").write_bytes(b"\xff\xfe not json")
    assert not is_demo_output(tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        check_demo_out(blocker, force=True)
