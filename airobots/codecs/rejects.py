"""Counting rejected datagrams by reason, the same way in every receiver."""

from __future__ import annotations

from collections import Counter


class RejectCounter:
    """Rejections by reason (PacketError reasons plus receiver ones like foreign_source)."""

    def __init__(self) -> None:
        self._counts: Counter[str] = Counter()

    def add(self, reason: str, n: int = 1) -> None:
        """Count `n` rejections for `reason`."""
        self._counts[reason] += n

    @property
    def total(self) -> int:
        """All rejections."""
        return sum(self._counts.values())

    def __getitem__(self, reason: str) -> int:
        return self._counts[reason]

    def as_dict(self) -> dict[str, int]:
        """reason -> count, sorted by reason."""
        return dict(sorted(self._counts.items()))
