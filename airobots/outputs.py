"""The output policy of every command that writes a file.

A command never destroys what it was given, nor an existing file it was not
told to replace:

- an output that is one of the inputs (or attachments) is refused, comparing
  files, not names: same device and inode (hard links and symlinks caught),
  or the same resolved path for a file not yet written;
- an existing output is replaced only with `force`, and only once the new
  file is complete: it is written beside the output in the same folder
  (`flight.partial.mcap` for `flight.mcap`, so the extension still says what
  it is), fsynced, then renamed over it (`os.replace`, atomic);
- until then the existing output is not touched, so a job that cannot start
  (a port in use, a bad input) leaves it as it was.

A recording killed with SIGKILL leaves its side file (`OUT.partial.EXT`, or
`OUT.partial-PID.EXT` when it was forced beside an earlier one);
`airobots recover OUT -o FIXED` finds the newest (`side_files`).

Use, in any layer (standard library only):

    with prepare_output(out, inputs=[src], force=force) as tmp:
        write_everything_to(tmp)
    # out is now complete; on an exception tmp is removed and out untouched

or, for a file written over a long time (the flight recorder, split files),
`policy = OutputPolicy(inputs, force)`, `pending = policy.begin(out)`, write to
`pending.temp`, then `pending.commit()` or `pending.discard()`.
"""

from __future__ import annotations

import contextlib
import glob
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

from airobots.errors import OutputError

PathLike = str | os.PathLike[str]
SIDE_TAG = ".partial"


def side_path(path: PathLike) -> Path:
    """Where `path` is written until it is complete: `a/b.partial.mcap` for `a/b.mcap`."""
    p = Path(path)
    return p.with_name(f"{p.stem}{SIDE_TAG}{p.suffix}")


def written_name(side: PathLike) -> Path | None:
    """The name a side file is renamed to once complete: `X.mcap` for `X.partial.mcap` and
    for a forced writer's `X.partial-PID.mcap` (`begin`); None for a file of no writer."""
    p = Path(side)
    base, sep, rest = p.name.rpartition(SIDE_TAG)
    if not sep or not base:
        return None
    pid, dot, ext = rest.partition(".")
    if pid and not (pid[0] == "-" and pid[1:].isdigit()):
        return None
    if (dot and "." in ext) or (dot and not ext):
        return None
    return p.with_name(f"{base}{dot}{ext}")


def side_files(path: PathLike) -> list[Path]:
    """Every side file killed writers of `path` left, the newest (last written) first:
    `OUT.partial.EXT`, and `OUT.partial-PID.EXT` from a --force writer that found one there."""
    p, side = Path(path), side_path(path)
    found = [side] if side.is_file() else []
    for q in p.parent.glob(f"{glob.escape(p.stem)}{SIDE_TAG}-[0-9]*{p.suffix}"):
        pid = q.name[len(p.stem + SIDE_TAG) + 1 : len(q.name) - len(p.suffix)]
        if pid.isdigit() and q.is_file():
            found.append(q)

    def age(q: Path) -> tuple[int, bool]:  # a tie: the PID one was begun beside the other
        try:
            return q.stat().st_mtime_ns, q != side
        except OSError:
            return 0, False

    return sorted(found, key=age, reverse=True)


def newer_side_files(path: PathLike) -> list[Path]:
    """The side files of `path` written after it (a later recording of it, forced over it,
    killed), newest first: what reading `path` alone would miss."""
    try:
        written = Path(path).stat().st_mtime_ns
    except OSError:
        return []
    found = []
    for side in side_files(path):
        with contextlib.suppress(OSError):
            if side.stat().st_mtime_ns > written:
                found.append(side)
    return found


def find_side_file(path: PathLike) -> Path | None:
    """The newest side file a killed writer of `path` left behind, if there is one."""
    found = side_files(path)
    return found[0] if found else None


def _identity(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()  # follows symlinks: a link to an input is that input
    except (OSError, ValueError):
        return None
    return st.st_dev, st.st_ino


def _resolved(path: Path) -> Path:
    try:
        return path.resolve()
    except (OSError, RuntimeError):  # a symlink loop
        return path.absolute()


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when `a` and `b` are one file: same device and inode, or (either not
    written yet) the same resolved path."""
    pa, pb = Path(a), Path(b)
    ia, ib = _identity(pa), _identity(pb)
    if ia is not None and ib is not None:
        return ia == ib
    return _resolved(pa) == _resolved(pb)


@dataclass
class PendingOutput:
    """A file being written at `temp`, beside its final place `final`."""

    final: Path
    temp: Path
    force: bool
    done: bool = False

    def commit(self) -> Path:
        """fsync the side file and rename it over the final path; returns the final path."""
        if self.done:
            return self.final
        if not self.force and self.final.exists():  # appeared while we wrote
            raise OutputError(
                f"{self.final} appeared while writing; the new file is kept as {self.temp} "
                "(give --force to replace)"
            )
        try:
            fd = os.open(self.temp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
            os.replace(self.temp, self.final)
        except OSError as err:
            raise OutputError(
                f"cannot rename {self.temp} to {self.final}: {err.strerror or err}"
            ) from err
        _fsync_folder(self.final.parent)
        self.done = True
        return self.final

    def discard(self) -> None:
        """Remove the side file; the final path is left as it was."""
        if self.done:
            return
        self.done = True
        with contextlib.suppress(FileNotFoundError):
            self.temp.unlink()


def _fsync_folder(folder: Path) -> None:
    """The rename itself on disk (POSIX); a folder that cannot be opened is no error."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@dataclass
class OutputPolicy:
    """Checks outputs against `inputs` and existing files; `force` allows replacing."""

    inputs: list[Path] = field(default_factory=list)
    force: bool = False

    @classmethod
    def of(cls, inputs: Iterable[PathLike | None] = (), force: bool = False) -> OutputPolicy:
        """A policy from input paths (None entries, files made in memory, are skipped)."""
        return cls([Path(p) for p in inputs if p is not None], force)

    def check(self, path: PathLike, what: str = "output") -> Path:
        """Raise OutputError unless `path` may be written now; returns it as a Path."""
        out = Path(path)
        if out.is_dir():
            raise OutputError(f"{what} {out} is a folder; give a file name")
        _refuse_special(out, what)
        parent = out.parent
        if not parent.is_dir():
            raise OutputError(f"{what} {out}: folder {parent} does not exist")
        for src in self.inputs:
            if same_file(out, src):
                also = "" if str(src) == str(out) else f" ({src})"
                raise OutputError(
                    f"{what} {out} is an input{also}: it would be destroyed; give another path"
                )
        if out.exists() and not self.force:
            raise OutputError(f"{what} {out} exists; give --force to replace it")
        # a killed or interrupted writer's file (`OUT.partial.EXT`, or a forced one's
        # `OUT.partial-PID.EXT`, alone once the first was moved away): `force` writes beside
        # it (begin), never over it
        kept = [s for s in side_files(out) if not any(same_file(s, src) for src in self.inputs)]
        if kept and not self.force:
            side = kept[0]
            raise OutputError(
                f"{side} exists (a recording killed or interrupted): recover it with "
                f"`airobots recover {side} -o FILE`, move it away, or give --force to write "
                "beside it (it is kept)"
            )
        return out

    def begin(self, path: PathLike, what: str = "output") -> PendingOutput:
        """Check `path`, then create its side file (exclusively) for writing."""
        out = self.check(path, what)
        temp = side_path(out)
        # the side file is an input (`recover NAME.partial.mcap -o NAME.mcap`), or one kept
        # beside a forced output: never written over
        if temp.exists():
            temp = temp.with_name(f"{out.stem}{SIDE_TAG}-{os.getpid()}{out.suffix}")
        try:
            os.close(os.open(temp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
        except FileExistsError as err:
            raise OutputError(f"{temp} exists: another writer of {out}? move it away") from err
        except OSError as err:
            raise OutputError(f"cannot create {temp}: {err.strerror or err}") from err
        return PendingOutput(out, temp, self.force)


def _refuse_special(out: Path, what: str) -> None:
    """A device, FIFO or socket is never an output, even with --force: the new file is
    renamed over it (`/dev/null` would become a regular file for every process)."""
    if out.exists() and not out.is_file() and not out.is_dir():
        raise OutputError(
            f"{what} {out} is not a regular file (a device, pipe or socket); give a file path"
        )


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_output_tree(
    inputs: Iterable[PathLike], output: PathLike, force: bool, marker: str | None = None
) -> Path:
    """`output`, a folder written whole (a ROS 2 bag), as a Path once it is safe to write:
    refused if it is, holds or lies inside one of `inputs`, or if it exists without `force`.
    With `marker` (the file every such folder holds, a bag's metadata.yaml), `force`
    replaces only an empty folder or one of that kind, and nothing is written inside one."""
    out = Path(output)
    out_real = _resolved(out)
    for item in inputs:
        src = Path(item)
        src_real = _resolved(src)
        if _inside(out_real, src_real) and src.is_dir():  # a folder given as (part of) the input
            where = "is" if out_real == src_real else "lies inside"
            raise OutputError(
                f"{out} {where} {src}, a folder given as input; choose an output outside it"
            )
        if same_file(out, src) or _inside(src_real, out_real) or _inside(out_real, src_real):
            raise OutputError(f"{out} would overwrite the input {src}; choose another output")
    if marker is not None:
        for parent in out_real.parents:
            if (parent / marker).is_file():
                raise OutputError(
                    f"{out} lies inside {parent} (it holds {marker}); choose another output"
                )
    _refuse_special(out, "output")
    if out.exists() and not force:
        raise OutputError(f"output {out} exists; give --force to replace it")
    if out.exists() and marker is not None:
        if not out.is_dir():
            raise OutputError(f"output {out} is a file, not a folder; choose another output")
        if any(out.iterdir()) and not (out / marker).is_file():
            raise OutputError(
                f"output {out} is a folder with other files (no {marker}): --force replaces "
                "only an output of this kind; choose another output"
            )
    return out


def check_folder(folder: PathLike, pattern: str, force: bool = False) -> Path:
    """A folder of outputs named by `pattern` (a glob): refused if it is a file, or
    (without `force`) if it already holds such files; created if missing."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{out} is a file, not a folder")
    if out.is_dir() and not force:
        found = sorted(out.glob(pattern))
        if found:
            raise OutputError(
                f"{out} already holds {len(found)} files like {found[0].name}; "
                "give --force to replace them, or another folder"
            )
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"cannot create folder {out}: {err.strerror or err}") from err
    return out


def check_own_folder(
    folder: PathLike, is_own: Callable[[Path], bool], what: str, force: bool = False
) -> Path:
    """A folder a command fills with its fixed file names, replacing its own earlier
    output (`is_own(folder)`, recognised by a file that command writes) without
    `force`: refused if it is a file, or (without `force`) if it holds anything else.
    Nothing is created or touched here."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise OutputError(f"{what} {out} is a file, not a folder")
    if out.is_dir() and not force and any(out.iterdir()) and not is_own(out):
        first = min(p.name for p in out.iterdir())
        raise OutputError(
            f"{what} {out} holds files that are not an earlier output of this command "
            f"({first}); give --force to replace them, or another folder"
        )
    return out


@contextlib.contextmanager
def prepare_output(
    path: PathLike, inputs: Iterable[PathLike | None] = (), force: bool = False
) -> Iterator[Path]:
    """Check `path` against `inputs` and the files there, give the side path to
    write; on success it is renamed over `path`, on an exception removed."""
    pending = OutputPolicy.of(inputs, force).begin(path)
    try:
        yield pending.temp
    except BaseException:
        pending.discard()
        raise
    pending.commit()
