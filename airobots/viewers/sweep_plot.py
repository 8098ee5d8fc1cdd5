"""`airobots sweep`'s figure: each compare figure against the swept parameter (PNG, Agg).

One panel per figure; the x axis is the first swept key; with more keys,
one line per combination of the others (a grid) or one line (a zip).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any


def _value(row: Mapping[str, Any], key: str) -> float:
    v = row.get(key)
    if isinstance(v, bool):
        return float(v)
    return float(v) if isinstance(v, int | float) and math.isfinite(v) else math.nan


def plot_sweep(
    rows: Sequence[Mapping[str, Any]], keys: Sequence[str], figures: Sequence[str]
) -> bytes:
    """The PNG bytes of every figure in `figures` against `keys[0]`, over `rows`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key, others = keys[0], list(keys[1:])
    groups: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for row in rows:
        groups.setdefault(tuple(row.get(k) for k in others), []).append(row)
    cols = 3
    nrows = math.ceil(len(figures) / cols)
    fig, axes = plt.subplots(nrows, cols, figsize=(5 * cols, 3.4 * nrows), squeeze=False,
                             constrained_layout=True)  # fmt: skip
    for ax, name in zip(axes.flat, figures, strict=False):
        for group, members in groups.items():
            members = sorted(members, key=lambda r: _value(r, x_key))
            label = ", ".join(f"{k}={v:g}" for k, v in zip(others, group, strict=True)) or None
            ax.plot([_value(r, x_key) for r in members], [_value(r, name) for r in members],
                    "o-", label=label)  # fmt: skip
        ax.set(title=name, xlabel=x_key)
        ax.grid(alpha=0.3)
        if others and len(groups) <= 8:
            ax.legend(fontsize=7)
    for ax in list(axes.flat)[len(figures) :]:
        ax.set_visible(False)
    fig.suptitle(f"sweep of {', '.join(keys)} ({len(rows)} points)", fontsize=10)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=90)
    finally:
        plt.close(fig)
    return buf.getvalue()
