"""The CPU peak-memory measurement sees an allocation made inside the block."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from letvic.suite.cost import PeakMemory


def test_peak_memory_sees_a_64_mib_allocation():
    with PeakMemory() as mem:
        block = np.ones(64 * 2**20 // 8)  # 64 MiB, touched
        block[::512] += 1.0
    del block
    assert mem.mib is not None and mem.mib >= 48
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        return  # no peak reset here: only growth beyond the all-time peak is visible
    with PeakMemory() as idle:
        pass
    assert idle.mib is not None and idle.mib < 16  # the peak was reset: the earlier block does not count
