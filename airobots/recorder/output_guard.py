"""Output policy of the ROS 2 export and import, in one small swappable function.

A command never writes over what it was given and never replaces an
existing output without `--force`. (A shared output-policy module is being
built for every command; when it lands, `check_output` is the one call to
re-point.)
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from airobots.errors import LogError


def _inside(path: Path, folder: Path) -> bool:
    return path == folder or folder in path.parents


def check_output(
    inputs: Iterable[str | os.PathLike[str]], output: str | os.PathLike[str], force: bool
) -> Path:
    """`output` as a Path once it is safe to write: LogError if it is (or holds, or lies
    inside) one of `inputs`, or if it exists and `force` is False."""
    out = Path(output)
    out_real = Path(os.path.realpath(out))
    for item in inputs:
        src = Path(item)
        src_real = Path(os.path.realpath(src))
        same = out.exists() and src.exists() and os.path.samefile(out, src)
        if same or _inside(src_real, out_real) or _inside(out_real, src_real):
            raise LogError(f"{out} would overwrite the input {src}; choose another output")
    if out.exists() and not force:
        raise LogError(f"output {out} exists; give --force to replace it")
    return out
