"""Shared CLI helpers: one red error line and a non-zero exit, never a traceback."""

from __future__ import annotations

import functools
import math
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import click

from airobots.errors import AirobotsError, InputError, Interrupted

F = TypeVar("F", bound=Callable[..., Any])

# the exit codes of a reading command (info, dump, replay, compare, export, check, diff;
# README, "Exit codes"): 1 only for a check that ran and failed (check past its tolerances,
# diff past its, compare past --max-error), so a script tells "differs" from "could not tell"
CHECK_FAILED = 1
BAD_INPUT = 2  # a bad log, plan, file or flag, a refused output: as click exits for a bad option
ERROR = 1  # any error of the other commands (a port in use, a bad file, a refused output)


class Finite(click.ParamType):
    """A finite float, optionally bounded: click's FloatRange lets NaN through every bound."""

    name = "float"

    def __init__(
        self, min: float | None = None, max: float | None = None, min_open: bool = False
    ) -> None:
        self.min, self.max, self.min_open = min, max, min_open

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, float) and math.isfinite(value):
            number = value
        else:
            try:
                number = float(value)
            except (TypeError, ValueError):
                self.fail(f"{value!r} is not a number", param, ctx)
            if not math.isfinite(number):
                self.fail(f"{value!r} is not a finite number", param, ctx)
        low = self.min
        if low is not None and (number < low or (self.min_open and number == low)):
            self.fail(f"must be {'>' if self.min_open else '>='} {low:g}, got {value}", param, ctx)
        if self.max is not None and number > self.max:
            self.fail(f"must be <= {self.max:g}, got {value}", param, ctx)
        return number


class InputLine(click.ClickException):
    """A bad file or path found while parsing the command line: one red `error:` line and
    the command's exit for bad input (README "Exit codes": 2 from a reading command,
    `BadInputLine`, 1 from the others), not click's usage text."""

    exit_code = ERROR

    def show(self, file: Any = None) -> None:
        click.secho(f"error: {self.format_message()}", fg="red", err=True)


class BadInputLine(InputLine):
    """An `InputLine` of a reading command: exit 2."""

    exit_code = BAD_INPUT


def input_line(message: str, code: int) -> InputLine:
    """The `InputLine` that exits `code` (ERROR or BAD_INPUT)."""
    return BadInputLine(message) if code == BAD_INPUT else InputLine(message)


class FileArg(click.ParamType):
    """A path option of a file (or, `folder`, a folder): given the other kind, or missing
    where it must `exist`, one error line and `code` (`InputLine`); a file that is missing
    or unreadable otherwise is the loader's line, as before."""

    name = "path"

    def __init__(
        self, code: int, folder: bool = False, exists: bool = False, as_path: bool = False
    ) -> None:
        self.code, self.folder, self.exists, self.as_path = code, folder, exists, as_path

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        p = Path(value)
        label = f"{param.opts[0]} {p}" if param is not None and param.opts else str(p)
        if self.folder and p.exists() and not p.is_dir():
            raise input_line(f"{label} is a file, not a folder", self.code)
        if not self.folder and p.is_dir():
            raise input_line(f"{label} is a folder, not a file", self.code)
        if self.exists and not p.exists():
            raise input_line(f"{label}: no such file", self.code)
        return p if self.as_path else os.fspath(value)


class FlightArg(click.ParamType):
    """One flight: a log file, the pieces of a split recording (a folder, a glob, the name
    the recording was asked for). Checked here (one line, exit 2 when nothing matches); the
    value stays the text given, which the one reader resolves (`airobots.log.pieces`)."""

    name = "flight"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        from airobots.errors import LogError
        from airobots.log.pieces import flight_files

        try:
            flight_files(value)
        except LogError as err:
            raise input_line(str(err), BAD_INPUT) from None
        return os.fspath(value)


class PlanArg(click.ParamType):
    """A `--planned` path: a mission .toml or .csv file, or a flown log named as any flight
    is (a file, a split set's folder, glob or name); the value stays the text given."""

    name = "plan"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if os.path.isfile(value):
            return os.fspath(value)
        return FLIGHT.convert(value, param, ctx)


def plan_inputs(planned: str | None) -> list[Path]:
    """The files of a `--planned` argument, for the output policy."""
    if planned is None:
        return []
    return [Path(planned)] if os.path.isfile(planned) else flight_inputs(planned)


# what a reading command's LOG... arguments come as: one flight, named by its files, a
# folder, a glob or the series' name (several of them: the pieces of one recording)
FlightArgs = tuple[str, ...]


def flight_argument(name: str) -> Callable[[F], F]:
    """The LOG... argument of a command that reads one flight (several FILE arguments,
    a folder, a glob, the series' name; `airobots.log.pieces`)."""
    return click.argument(name, nargs=-1, required=True, type=FLIGHT, metavar="LOG...")


def flight_inputs(spec: FlightArgs | str) -> list[Path]:
    """The files of a flight argument, for the output policy (never write over a piece)."""
    from airobots.log.pieces import guarded_paths

    return guarded_paths(spec)


def flight_name(spec: FlightArgs | str) -> Path:
    """The flight's own name: its file, or the series' for pieces (outputs derive from it)."""
    from airobots.log.pieces import flight_path

    return flight_path(spec)


FLIGHT = FlightArg()
PLAN = PlanArg()
FINITE = Finite()
NON_NEGATIVE = Finite(min=0.0)  # durations, times into a log, tolerances
POSITIVE = Finite(min=0.0, min_open=True)  # intervals, rates
# --split-size MB: a piece repeats its header, metadata, attachments and summary (tens of
# kB), so below 0.1 MB it would be mostly those; 1e9 MB (a petabyte) is no split at all
SPLIT_SIZE = Finite(min=0.1, max=1e9)
# --split-duration S: a piece holds at least one batch (~0.1 s), so a shorter one gives
# ~0.1 s pieces; up to 1e9 s (31 years): its ns must fit a log time
SPLIT_DURATION = Finite(min=0.0, min_open=True, max=1e9)
SPLIT_SIZE_HELP = "after this many MB (at least 0.1: a piece's header and summary take tens of kB)"
SPLIT_DURATION_HELP = (
    "after this many seconds of log time (up to 1e9; a piece holds at least one batch, "
    "~0.1 s, so shorter gives ~0.1 s pieces)"
)
PORT = click.IntRange(1, 65535)

# airobots.outputs: an existing output is replaced only with this flag
FORCE = click.option(
    "--force", is_flag=True, help="replace an existing output (once the new one is complete)"
)


def format_counts(counts: dict[str, int]) -> str:
    """Counts by name in one line ('POSE 600, OMEGA 600'), 'none' when there are none."""
    return ", ".join(f"{k} {v}" for k, v in counts.items()) or "none"


def input_file(path: str | os.PathLike[str], what: str = "") -> Path:
    """`path` as a readable file, else one InputError line: no such file, a folder, ..."""
    p = Path(path)
    label = f"{what} {p}" if what else str(p)
    if p.is_dir():
        raise InputError(f"{label} is a folder, not a file")
    if not p.exists():
        raise InputError(f"{label}: no such file")
    if not os.access(p, os.R_OK):
        raise InputError(f"{label}: permission denied")
    return p


# `sim` and `gs --lockstep`: poll this long (us) before sleeping (airobots.net.ReadyWait);
# each is its own process, so polling takes no GIL from a peer
DEFAULT_SPIN_US = 1000


def spin_us_option(waits_for: str) -> Callable[[F], F]:
    """The `--spin-us` option of a lockstep peer that waits for `waits_for`."""
    return click.option(
        "--spin-us",
        type=click.IntRange(min=0),
        default=DEFAULT_SPIN_US,
        show_default=True,
        help=f"Lockstep: poll this long for {waits_for} before sleeping (keeps a VM's CPU awake).",
    )


def fail(message: str, code: int = 1) -> None:
    """Print one red error line to stderr and exit with `code`."""
    click.secho(f"error: {message}", fg="red", err=True)
    sys.exit(code)


# how a command ends when the reader of its output goes away (`| head`): as `info` and
# `dump` always did, 0: what was asked for was printed as far as anyone read it
BROKEN_PIPE_EXIT = 0


def quiet_broken_pipe() -> NoReturn:
    """End quietly after stdout's reader closed it: no error line, no traceback; stdout is
    pointed at /dev/null first so that the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (a test runner's stream): nothing to flush
        pass
    sys.exit(BROKEN_PIPE_EXIT)


def os_error_line(err: OSError) -> str:
    """An OSError in one line: what went wrong and on which file."""
    return f"{err.strerror or err}: {err.filename}" if err.filename else str(err)


INTERRUPTED_EXIT = 130  # as a shell reports a process ended by SIGINT (128 + 2)


def interrupted() -> NoReturn:
    """Ctrl-C in a command with no summary of its own to print (a reading command): one
    line naming it, exit 130; an output it was writing is left as it was (airobots.outputs)."""
    ctx = click.get_current_context(silent=True)
    name = f"airobots {ctx.info_name}" if ctx is not None else "airobots"
    click.secho(f"{name}: interrupted (Ctrl-C)", fg="yellow", err=True)
    sys.exit(INTERRUPTED_EXIT)


def handle_errors(func: F) -> F:
    """Turn AirobotsError and OSError into one error line and exit 1."""

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except Interrupted as err:  # Ctrl-C: what the run kept, one line, exit as for SIGINT
            click.secho(str(err), fg="yellow", err=True)
            sys.exit(INTERRUPTED_EXIT)
        except AirobotsError as err:
            fail(str(err), 1)
        except BrokenPipeError:
            quiet_broken_pipe()
        except OSError as err:
            fail(os_error_line(err), 1)
        except KeyboardInterrupt:
            sys.exit(INTERRUPTED_EXIT)

    return wrapper  # type: ignore[return-value]


def reading_errors(func: F) -> F:
    """`handle_errors` for a command that reads a log: any error (AirobotsError, OSError)
    is one line and exit 2 (`BAD_INPUT`), leaving exit 1 to a failed check; Ctrl-C one
    line and exit 130."""

    @functools.wraps(func)
    def checked(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except Interrupted as err:  # a flow that stopped and says what it kept
            click.secho(str(err), fg="yellow", err=True)
            sys.exit(INTERRUPTED_EXIT)
        except AirobotsError as err:
            fail(str(err), BAD_INPUT)
        except BrokenPipeError:
            quiet_broken_pipe()
        except OSError as err:
            fail(os_error_line(err), BAD_INPUT)
        except KeyboardInterrupt:
            interrupted()

    return checked  # type: ignore[return-value]


def parse_host_port(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """'HOST:PORT', ':PORT' or 'PORT' -> (host, port); raises click.BadParameter."""
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = default_host, text
    host = host.strip("[]") or default_host
    try:
        port = int(port_text)
    except ValueError:
        raise click.BadParameter(f"expected HOST:PORT, got {text!r}") from None
    if not 0 < port < 65536:
        raise click.BadParameter(f"port must be 1..65535, got {port}")
    return host, port
