"""Which files make one flight: a file, the pieces of a split recording, a folder or a glob.

`airobots record --split-size/--split-duration -o flight.mcap` writes
`flight_000.mcap`, `flight_001.mcap`, ... (each a complete MCAP). Every reading
command takes the set as one flight, named any of these ways:

- one file, or several files (the pieces, in any order);
- a folder: every `.mcap` file in it;
- a glob (`'flights/run_*.mcap'`), expanded here so that quoting it works everywhere;
- the name the recording was asked for (`flight.mcap`) when only its pieces exist.

The reader orders the pieces by their first message (`FlightLog`); here they are only
found, deduplicated by file identity and named.
"""

from __future__ import annotations

import fnmatch
import glob
import os
import re
from collections.abc import Iterable, Sequence
from pathlib import Path

from airobots.errors import LogError
from airobots.outputs import SIDE_TAG, side_files, written_name

Spec = str | os.PathLike[str]
FlightSpec = Spec | Sequence[Spec]  # one flight, named any of the ways above
_GLOB_CHARS = re.compile(r"[*?\[]")
_PIECE = re.compile(r"^(?P<stem>.+)_(?P<index>\d{3,})$")


def pieces_of(path: Spec) -> list[Path]:
    """The numbered pieces `STEM_NNN.EXT` a split recording asked to write `path` made."""
    p = Path(path)
    suffix = p.suffix or ".mcap"
    found = p.parent.glob(f"{glob.escape(p.stem)}_[0-9][0-9][0-9]*{suffix}")
    return sorted(q for q in found if q.is_file() and q.stem[len(p.stem) + 1 :].isdigit())


def unclosed_pieces(files: Sequence[Path]) -> list[Path]:
    """The side files `STEM_NNN.partial.EXT` (`STEM_NNN.partial-PID.EXT`, forced beside one)
    a killed split recording left beside its pieces (`files`), not among them and not
    recovered under their closed name: the flight's end is there, unread. Each folder is
    listed once, however many pieces it holds."""
    given = {_resolved(f) for f in files}
    # folder -> the patterns of its series' side files -> the series' stem
    wanted: dict[Path, dict[str, str]] = {}
    for f in files:
        m = _PIECE.match(f.stem)
        if m is not None:
            stem = m.group("stem")
            pattern = f"{glob.escape(stem)}_[0-9][0-9][0-9]*{SIDE_TAG}*{f.suffix}"
            wanted.setdefault(f.parent, {})[pattern] = stem
    out: set[Path] = set()
    for folder, patterns in wanted.items():
        for name in listed(folder):
            for pattern, stem in patterns.items():
                if not fnmatch.fnmatchcase(name, pattern):
                    continue
                side = folder / name
                closed = written_name(side)
                piece = None if closed is None else _PIECE.match(closed.stem)
                if (
                    closed is not None
                    and piece is not None
                    and piece.group("stem") == stem
                    and _resolved(side) not in given
                    and not closed.is_file()
                ):
                    out.add(side)
    return sorted(out)


def listed(folder: Path) -> list[str]:
    """The names in `folder` but hidden ones (as a glob sees them); none if it cannot be
    listed."""
    try:
        return [n for n in os.listdir(folder) if not n.startswith(".")]
    except OSError:
        return []


def closed_name(side: Path) -> Path:
    """The name a side file `X.partial.mcap` (`X.partial-PID.mcap`) is renamed to once closed
    (`X.mcap`, as the writer does: `outputs.written_name`); a file of no writer as it is."""
    return written_name(side) or side


def _resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, RuntimeError):  # a symlink loop
        return path.absolute()


def _without_recovered(found: list[Path]) -> list[Path]:
    """A folder's or a glob's files less the side files recovered beside them (`X.mcap` next
    to `X.partial.mcap`): the same piece twice otherwise."""
    names = {f.name for f in found}

    def recovered(f: Path) -> bool:
        closed = written_name(f)
        return closed is not None and closed.name in names

    return [f for f in found if not recovered(f)]


def _items(specs: FlightSpec) -> Iterable[Spec]:
    return [specs] if isinstance(specs, str | os.PathLike) else specs


def flight_files(specs: FlightSpec) -> list[Path]:
    """The files of one flight, in the order given (a folder's and a glob's sorted by name).

    Raises LogError naming what matched nothing."""
    out: list[Path] = []
    seen: set[tuple[int, int]] = set()
    for spec in _items(specs):
        for f in _expand(spec):
            st = f.stat()
            key = (st.st_dev, st.st_ino)
            if key not in seen:  # the same file twice (or a link to it) is read once
                seen.add(key)
                out.append(f)
    if not out:
        raise LogError("no flight log given")
    # the side file of a piece never closed (`STEM_NNN.partial.EXT`) is not read beside the
    # closed pieces, however the set is named (the reader says so: `unclosed_pieces`); alone,
    # named as a file, it is read as what it is
    closed = [f for f in out if not is_piece_side(f)]
    if len(closed) < len(out):
        if closed:
            return closed
        if any(not Path(spec).is_file() for spec in _items(specs)):  # a folder, glob or name
            side = out[0]
            raise LogError(
                f"cannot open {', '.join(os.fspath(s) for s in _items(specs))}: its only "
                f"piece{'s' if len(out) > 1 else ''} {', '.join(f.name for f in out)} "
                f"{'were' if len(out) > 1 else 'was'} never closed (a recorder killed "
                f"mid-flight); `airobots recover {series_name(side)} -o FIXED` saves what "
                f"{'they hold' if len(out) > 1 else 'it holds'}"
            )
    return out


def is_piece_side(path: Path) -> bool:
    """True for the side file of a split recording's piece (`STEM_NNN.partial.EXT`, or
    `STEM_NNN.partial-PID.EXT` from a writer forced beside one)."""
    closed = written_name(path)
    return closed is not None and _PIECE.match(closed.stem) is not None


def series_name(piece: Path) -> Path:
    """The name a split recording was asked for (`STEM.EXT`), from one of its pieces
    (closed or not); the file itself when it is no piece."""
    m = _PIECE.match(closed_name(piece).stem)
    return piece.with_name(f"{m.group('stem')}{piece.suffix}") if m else piece


def _expand(spec: Spec) -> list[Path]:
    p = Path(spec)
    if p.is_file():
        return [p]
    if p.is_dir():
        found = _without_recovered(sorted(q for q in p.glob("*.mcap") if q.is_file()))
        if not found:
            raise LogError(f"cannot open {p}: it is a folder with no .mcap file in it")
        return found
    text = os.fspath(spec)
    if _GLOB_CHARS.search(text):
        matched = _without_recovered(sorted(Path(m) for m in glob.glob(text) if Path(m).is_file()))
        if not matched:
            raise LogError(f"cannot open {text}: no file matches")
        return matched
    pieces = pieces_of(p)
    if pieces:
        return pieces
    unclosed = unclosed_pieces([p.with_name(f"{p.stem}_000{p.suffix}")])
    if unclosed:  # a split recording killed before its first piece closed
        raise LogError(
            f"cannot open {p}: its only piece {unclosed[0].name} was never closed (a recorder "
            f"killed mid-flight); `airobots recover {p} -o FIXED` saves what it holds"
        )
    sides = side_files(p)
    if len(sides) == 1:  # its recording was killed or interrupted before the rename
        raise LogError(
            f"cannot open {p}: no such file, but {sides[0].name} is there (its recording killed "
            f"or interrupted): `airobots recover {p} -o FIXED` saves it; "
            f"`airobots info {sides[0]}` reads it as it is"
        )
    if sides:  # recordings forced beside an earlier one's side file, each killed
        names = ", ".join(s.name for s in sides[1:])
        raise LogError(
            f"cannot open {p}: no such file, but {len(sides)} side files of killed or "
            f"interrupted recordings are there, the newest {sides[0].name}, then {names}: "
            f"`airobots recover {p} -o FIXED` saves the newest, `airobots recover SIDE_FILE "
            "-o FIXED` another; `airobots info SIDE_FILE` reads one as it is"
        )
    raise LogError(f"cannot open {p}: no such file")


def guarded_paths(specs: FlightSpec) -> list[Path]:
    """What an output must neither be nor lie inside: every file of the flight, and every
    folder named as (part of) it."""
    folders = [Path(s) for s in _items(specs) if Path(s).is_dir()]
    return [*flight_files(specs), *folders]


def flight_path(specs: FlightSpec) -> Path:
    """The flight's own name (`series_path` of its files): outputs derive theirs from it."""
    return series_path(flight_files(specs))


def series_path(files: Sequence[Path]) -> Path:
    """The name of the flight the files make: the file itself, or for pieces `STEM_NNN.EXT`
    the name the recording was asked for (`STEM.EXT`), for the outputs derived from it."""
    first = files[0]
    if len(files) == 1:
        return first
    m = _PIECE.match(first.stem)
    return first.with_name(f"{m.group('stem')}{first.suffix}") if m else first


def describe(files: Sequence[Path]) -> str:
    """How messages name the flight: the file, or `STEM_000..003.mcap (4 files)`, the pieces
    in their order whatever the order given."""
    if len(files) == 1:
        return str(files[0])
    matches = [_PIECE.match(f.stem) for f in files]
    if all(matches):
        files = sorted(files, key=lambda f: int(_PIECE.match(f.stem).group("index")))  # type: ignore[union-attr]
    return f"{files[0]} .. {files[-1].name} ({len(files)} files)"
