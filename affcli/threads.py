"""How many torch CPU threads a run uses: by default one per core that no other process is using.

Why: torch's default is one thread per core, and its threads wait for each other at the end of
every op. When another process holds a core (a collection beside a training run, or a second
training run: `affcli report` and users do both), the thread on that core runs late and every op
waits for it: a training run beside a 2-worker collection ran at 0.6 steps/s, against 8-10 with one
thread (docs/performance.md, "Sharing the cores").

The free cores are measured from /proc/stat (Linux): the busy time of the cores this process may run
on, minus this process's own CPU time, over a short window. Where that cannot be read, every usable
core counts as free (torch's own default).

The thread count changes the order of floating-point sums, so the same seed gives the same model
only at the same thread count: a run records the count it used (metrics.jsonl, "threads"), and
`--threads N` (or OMP_NUM_THREADS) pins it.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

WINDOW_S = 0.2  # the measuring window: long enough for 10 ms clock ticks to count
CLOCK_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def usable_cores() -> int:
    """Cores this process may run on: its CPU affinity, capped by a cgroup (v2) CPU quota."""
    n = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    try:
        quota, period = Path("/sys/fs/cgroup/cpu.max").read_text().split()
        if quota != "max":
            n = min(n, max(1, int(float(quota) / float(period))))
    except (OSError, ValueError):
        pass
    return max(1, n)


def _busy_ticks(cpus: set[int]) -> int | None:
    """Busy clock ticks so far, summed over `cpus` (every field of /proc/stat but idle and iowait)."""
    try:
        lines = Path("/proc/stat").read_text().splitlines()
    except OSError:
        return None
    total = 0
    for line in lines:
        name, *fields = line.split()
        if name.startswith("cpu") and name[3:].isdigit() and int(name[3:]) in cpus:
            values = [int(v) for v in fields[:8]]  # user nice system idle iowait irq softirq steal
            total += sum(values) - values[3] - values[4]
    return total


def busy_elsewhere(window_s: float = WINDOW_S) -> float | None:
    """Cores' worth of CPU time that other processes used during the next `window_s` seconds
    (None where /proc/stat cannot be read)."""
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set(range(os.cpu_count() or 1))
    b0, own0, t0 = _busy_ticks(cpus), time.process_time(), time.monotonic()
    if b0 is None:
        return None
    time.sleep(window_s)
    b1, own1, t1 = _busy_ticks(cpus), time.process_time(), time.monotonic()
    others = (b1 - b0) / CLOCK_TICK - (own1 - own0)
    return max(0.0, others / (t1 - t0))


def choose(requested: int = 0) -> int:
    """The thread count for a run: `requested` when > 0; else OMP_NUM_THREADS when it is set (the
    variable torch itself reads: a user or a test suite that pins it keeps it); else the usable
    cores that are free (≥ 1)."""
    if requested > 0:
        return requested
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env.isdigit() and int(env) > 0:
        return int(env)
    cores = usable_cores()
    busy = busy_elsewhere()
    if busy is None:
        return cores
    return max(1, min(cores, round(cores - busy)))


def apply(requested: int = 0) -> int:
    """Set torch's intra-op threads to choose(requested); returns the count."""
    import torch

    n = choose(requested)
    torch.set_num_threads(n)
    return n
