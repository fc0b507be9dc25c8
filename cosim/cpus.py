"""The CPUs this process may run on: the sweep's worker count and the run log's choice of a writer process."""
from __future__ import annotations

import os


def usable_cpus() -> int:
    """CPUs this process may use (its affinity mask where the system has one), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)
