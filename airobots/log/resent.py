"""Re-sent packets: one with the same Timestamp as the packet before it on its channel
(a lockstep re-send, the ground station's repeated command). Kept in the log, left out of
rates and samples, so those are the sender's. The one rule every reader uses."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt


def fresh_mask(sim_ns: npt.NDArray[np.int64], last_ns: int | None = None) -> npt.NDArray[np.bool_]:
    """True for each packet (arrival order) whose Timestamp differs from the one before it;
    `last_ns`, the Timestamp of the packet before the first (a batch edge), else None."""
    if not len(sim_ns):
        return np.zeros(0, bool)
    prev = np.empty(len(sim_ns), np.int64)
    prev[1:] = sim_ns[:-1]
    fresh = sim_ns != prev
    fresh[0] = last_ns is None or int(sim_ns[0]) != last_ns
    return np.asarray(fresh, bool)
