"""PyBullet without its C-level chatter on stdout.

PyBullet prints "pybullet build time: ..." (stderr) when imported and
"argv[0]=" (stdout) on every connect, from C, where `--json` output and the
demo summary go. This module imports it with both pointed at /dev/null, and
`quiet_client()` connects the same way. Imported first by `airobots.sim`, so
every later `import pybullet` finds the module already loaded.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def silenced_stdout() -> Iterator[None]:
    """Point fds 1 and 2 at /dev/null for the duration (C libraries included)."""
    try:
        libc = ctypes.CDLL(None)
        fds = [sys.stdout.fileno(), sys.stderr.fileno()]
    except (OSError, AttributeError, ValueError):  # no libc, or no real file descriptors
        yield
        return
    sys.stdout.flush()
    sys.stderr.flush()
    libc.fflush(None)
    saved = [os.dup(fd) for fd in fds]
    devnull = os.open(os.devnull, os.O_WRONLY)
    for fd in fds:
        os.dup2(devnull, fd)
    try:
        yield
    finally:
        libc.fflush(None)
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


with silenced_stdout():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def quiet_client(connection_mode: int) -> BulletClient:
    """A BulletClient, connected without the "argv[0]=" line."""
    with silenced_stdout():
        return BulletClient(connection_mode=connection_mode)


def quiet_connect(connection_mode: int) -> int:
    """`pybullet.connect` without the "argv[0]=" line; returns the client id."""
    with silenced_stdout():
        return int(pybullet.connect(connection_mode))
