"""One exception root with one subclass per layer.

Messages say what was expected and what came; the CLI prints them as one line.
"""

from __future__ import annotations


class AirobotsError(Exception):
    """Root of every error this package raises on purpose."""


class ConfigError(AirobotsError):
    """A vehicle, scene, mission or gains file is unreadable or wrong."""


class PacketError(AirobotsError):
    """A datagram was rejected; `reason` is machine-readable.

    Reasons: short, length_mismatch, unknown_type, bad_size, bad_crc, out_of_range.
    """

    REASONS = ("short", "length_mismatch", "unknown_type", "bad_size", "bad_crc", "out_of_range")

    def __init__(self, reason: str, message: str) -> None:
        if reason not in self.REASONS:
            raise ValueError(f"unknown PacketError reason {reason!r}")
        super().__init__(message)
        self.reason = reason


class SimError(AirobotsError):
    """The simulator cannot start or go on."""


class ControlError(AirobotsError):
    """The ground station cannot start or go on."""


class LogError(AirobotsError):
    """A log file (MCAP, pcap, ULog, CSV) is unreadable or wrong."""


class ViewerError(AirobotsError):
    """Replay or comparison failed."""


class OutputError(AirobotsError):
    """An output file would destroy an input or an existing file (airobots.outputs)."""


class InputError(AirobotsError):
    """A file given to a command is missing, a folder or unreadable."""


class ClusterError(AirobotsError):
    """The Ray cluster of a sweep or a check cannot be started, joined or used."""


class Interrupted(AirobotsError):
    """A run stopped by Ctrl-C before its end; the message says what it kept, and where.
    The CLI prints it as one line and exits 130, as for SIGINT."""
