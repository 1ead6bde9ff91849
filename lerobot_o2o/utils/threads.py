"""How many torch threads a CPU job should use: one per core that other processes leave idle.

A thread more than the idle cores costs far more than one thread less: torch's threads spin-wait on each
other at every parallel region, so one descheduled thread stalls the rest. Measured here, a CURL
pretraining on 2 threads beside two busy processes ran 0.37 updates/s, on 1 thread 3.0; alone on 2 cores
a short PickAndPlace run took 68 s on 2 threads, 88 s on 1.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path


def threads_asked() -> int | None:
    """The thread count ``OMP_NUM_THREADS`` asks for (a positive integer), as torch's own default reads it;
    None where it is unset or not one."""
    value = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(value) if value.isdigit() and int(value) > 0 else None


def idle_cores() -> int:
    """Usable cores less other processes' load, at least 1. Their load is the lower of the last minute's
    average and the last quarter second's busy cores: the average alone still counts a job that just ended
    for a minute, the instant alone a job that is between two bursts. This process's own share of the
    average (a test run's, a notebook's) is not another job's."""
    cores = len(os.sched_getaffinity(0))
    others = min(max(0.0, os.getloadavg()[0] - _own_load()), _busy_now())
    return max(1, min(cores, round(cores - others)))


def _busy_now(seconds: float = 0.25) -> float:
    """Cores other processes kept busy over the next ``seconds`` (machine-wide busy time from
    ``/proc/stat`` less this process's own); infinite where it cannot be read (the average decides)."""

    def busy_and_total() -> tuple[int, int]:
        ticks = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
        idle = ticks[3] + (ticks[4] if len(ticks) > 4 else 0)  # idle + iowait
        return sum(ticks) - idle, sum(ticks)

    try:
        busy0, total0 = busy_and_total()
        own0 = time.process_time()
        time.sleep(seconds)
        busy1, total1 = busy_and_total()
        own = time.process_time() - own0
    except (OSError, ValueError, IndexError):
        return math.inf
    elapsed = (total1 - total0) / os.sysconf("SC_CLK_TCK") / max(os.cpu_count() or 1, 1)  # wall seconds
    if elapsed <= 0:
        return math.inf
    return max(0.0, ((busy1 - busy0) / os.sysconf("SC_CLK_TCK") - own) / elapsed)


def _own_load() -> float:
    """This process's share of the 1-minute load average: its busy cores on average since it started,
    weighted by how much of the average's exponential window (60 s) its lifetime fills."""
    try:
        start_ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])
        uptime = float(Path("/proc/uptime").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return 0.0
    age = max(uptime - start_ticks / os.sysconf("SC_CLK_TCK"), 1.0)
    return time.process_time() / age * (1.0 - math.exp(-age / 60.0))
