"""Every reading command takes a split recording as one flight, named every way: several
FILE arguments (in any order), their folder, a quoted glob, the name the recording was
asked for; what each prints is what it prints of the unsplit recording of the same flight."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from click.testing import CliRunner

from airobots.flows.lockstep_flight import StickEvent, fly_lockstep, script_pilot
from airobots.recorder.flight_recorder import RecorderConfig
from airobots_cli.main import cli

STICKS = (StickEvent(0.0, 8), StickEvent(0.1, 0), StickEvent(0.2, 160))
SECONDS = 1.5


@pytest.fixture(scope="module")
def flight(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    root = tmp_path_factory.mktemp("sets")
    whole = fly_lockstep(root / "whole.mcap", script_pilot(STICKS), SECONDS).path
    folder = root / "set"
    folder.mkdir()
    fly_lockstep(
        folder / "f.mcap",
        script_pilot(STICKS),
        SECONDS,
        recorder_config=RecorderConfig(split_duration_ns=400_000_000),
    )
    pieces = sorted(folder.glob("f_*.mcap"))
    assert len(pieces) >= 3
    forms = {
        "files": [str(p) for p in reversed(pieces)],
        "folder": [str(folder)],
        "glob": [str(folder / "f_*.mcap")],
        "series": [str(folder / "f.mcap")],
    }
    return {"whole": whole, "folder": folder, "pieces": pieces, "forms": forms, "root": root}


def _run(*args: str) -> Any:
    return CliRunner().invoke(cli, list(args))


FORMS = ["files", "folder", "glob", "series"]


def _info(args: list[str]) -> dict[str, Any]:
    r = _run("info", "--json", *args)
    assert r.exit_code == 0, r.output
    out: dict[str, Any] = json.loads(r.output)
    for k in ("path", "files", "metadata"):  # metadata: each recording its own start
        out.pop(k, None)
    return out


@pytest.mark.parametrize("form", FORMS)
def test_info_dump_compare_diff_of_every_form(flight: dict[str, Any], form: str) -> None:
    whole, args = str(flight["whole"]), flight["forms"][form]
    assert _info(args) == _info([whole])
    # datagram for datagram: every packet, its time, direction, addresses and bytes
    dump = _run("dump", "--format", "csv", "--hex", *args)
    plain = _run("dump", "--format", "csv", "--hex", whole)
    assert dump.exit_code == 0 and dump.output == plain.output
    assert len(plain.output.splitlines()) > 3 * 100 * SECONDS
    cmp_set = _run("compare", "--json", "-q", *args)
    cmp_whole = _run("compare", "--json", "-q", whole)
    assert cmp_set.exit_code == 0, cmp_set.output
    got, want = json.loads(cmp_set.output), json.loads(cmp_whole.output)
    assert Path(got.pop("log")).name == "f.mcap" and want.pop("log") == whole
    assert got == want
    # diff: either side a set
    for a, b in ((whole, args), (args, whole)):
        a_args = [a] if isinstance(a, str) else a
        b_args = [b] if isinstance(b, str) else b
        if len(a_args) > 1 or len(b_args) > 1:
            continue  # diff takes one name a side: a folder, a glob or the series' name
        d = _run("diff", *a_args, *b_args)
        assert d.exit_code == 0 and "no difference" in d.output, d.output


def test_info_names_the_pieces_in_their_order_whatever_the_arguments(
    flight: dict[str, Any],
) -> None:
    pieces, given = flight["pieces"], flight["forms"]["files"]  # given last piece first
    assert Path(given[0]) == pieces[-1]
    text = _run("info", *given)
    assert text.exit_code == 0, text.output
    assert f"files: {len(pieces)} pieces, {pieces[0]} .. {pieces[-1]}" in text.output
    doc = json.loads(_run("info", "--json", *given).output)
    assert [Path(f) for f in doc["files"]] == pieces


def test_replay_of_the_pieces_writes_the_same_rows(flight: dict[str, Any], tmp_path: Path) -> None:
    def rows(args: list[str], out: Path) -> str:
        r = _run("replay", "-q", "--save", str(out), *args)
        assert r.exit_code == 0, r.output
        assert out.is_file() and out.stat().st_size > 10_000
        # "wrote OUT: N entities, R rows, ... in T s": all but the path and the time
        return r.output.split(": ", 1)[1].rsplit(" in ", 1)[0]

    plain = rows([str(flight["whole"])], tmp_path / "whole.rrd")
    assert rows(flight["forms"]["files"], tmp_path / "files.rrd") == plain
    assert rows(flight["forms"]["glob"], tmp_path / "glob.rrd") == plain
    # the default output is named after the series, beside its pieces
    r = _run("replay", "-q", *flight["forms"]["files"])
    assert r.exit_code == 0, r.output
    assert (flight["folder"] / "f.rrd").is_file()
    (flight["folder"] / "f.rrd").unlink()


def _bag(path: Path) -> tuple[Counter[str], list[int]]:
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        stamps = [t for _, t, _ in reader.messages()]
        counts = Counter(c.topic for c in reader.connections for _ in range(c.msgcount))
    return counts, stamps


def test_export_of_the_pieces_is_the_export_of_the_flight(
    flight: dict[str, Any], tmp_path: Path
) -> None:
    plain = _run("export", str(flight["whole"]), "-o", str(tmp_path / "whole_bag"), "--json")
    assert plain.exit_code == 0, plain.output
    r = _run("export", *flight["forms"]["files"], "-o", str(tmp_path / "set_bag"), "--json")
    assert r.exit_code == 0, r.output
    got, want = json.loads(r.output), json.loads(plain.output)
    for key in ("messages", "datagrams", "counts", "skipped"):
        assert got[key] == want[key], key
    assert _bag(tmp_path / "set_bag") == _bag(tmp_path / "whole_bag")


def test_export_never_writes_over_a_piece_nor_inside_the_folder(flight: dict[str, Any]) -> None:
    pieces: list[Path] = flight["pieces"]
    before = [p.read_bytes() for p in pieces]
    for args, out in (
        (flight["forms"]["glob"], pieces[1]),
        (flight["forms"]["files"], pieces[0]),
        (flight["forms"]["folder"], flight["folder"] / "bag"),
        (flight["forms"]["folder"], flight["folder"]),
    ):
        r = _run("export", *args, "-o", str(out), "--force")
        assert r.exit_code == 2, (args, out, r.output)
        assert r.output.count("\n") == 1 and r.output.startswith("error: "), r.output
        assert "input" in r.output
    assert [p.read_bytes() for p in pieces] == before
    assert not (flight["folder"] / "bag").exists()


def test_files_of_two_flights_are_one_error_line(flight: dict[str, Any]) -> None:
    bag = str(flight["root"] / "two_bag")
    for cmd in (["info"], ["dump"], ["compare", "-q"], ["export", "-o", bag], ["replay", "-q"]):
        r = _run(*cmd, str(flight["whole"]), str(flight["pieces"][1]))
        assert r.exit_code == 2, (cmd, r.output)  # every reading command: bad input
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and "not the pieces of one recording" in lines[0], (cmd, lines)
    assert not Path(bag).exists() and not (flight["root"] / "whole.rrd").exists()


@pytest.mark.slow
def test_check_groups_the_pieces_of_one_recording(flight: dict[str, Any]) -> None:
    """`check LOGS...`: each unsplit log a flight, the pieces of one recording one flight,
    however they are named (the folder, then its files again: read once)."""
    args = [*flight["forms"]["folder"], str(flight["whole"]), *map(str, flight["pieces"])]
    r = _run("check", "--json", *args)
    assert r.exit_code == 0, r.output
    reports = json.loads(r.output)["reports"]
    assert len(reports) == 2
    split, whole = reports
    assert [Path(f).name for f in split["files"]] == [p.name for p in flight["pieces"]]
    assert Path(split["path"]).name == "f.mcap" and Path(whole["path"]).name == "whole.mcap"
    for key in ("steps", "commands", "ok"):
        assert split[key] == whole[key], key
    assert [c["compared"] for c in split["channels"]] == [c["compared"] for c in whole["channels"]]
    text = _run("check", *flight["forms"]["glob"])
    assert text.exit_code == 0
    assert f"f.mcap ({len(flight['pieces'])} files): PASS" in text.output
    # open loop likewise: the files of the set, one flight
    loose = _run("check", "--open-loop", "--json", "--every", "0.5", *flight["forms"]["files"])
    assert loose.exit_code == 0, loose.output
    (report,) = json.loads(loose.output)
    assert Path(report["path"]).name == "f.mcap"


def test_a_copy_of_a_piece_beside_the_set_is_one_error_line(
    flight: dict[str, Any], tmp_path: Path
) -> None:
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(flight["pieces"][1].read_bytes())
    r = _run("info", *flight["forms"]["folder"], str(copy))
    assert r.exit_code == 2  # bad input
    assert r.output.strip().splitlines() == [
        f"error: {flight['pieces'][1].name}, copy.mcap: the same piece 001 of one recording "
        "twice; give it once"
    ]
