"""How many torch CPU threads a run uses: by default one per core that no other process is using.

Why: torch's default is one thread per core, and its threads wait for each other at the end of
every op. When another process holds a core (a collection beside a training run, or a second
training run: `affcli report` and users do both), the thread on that core runs late and every op
waits for it: a grasp training run with 2 threads went from 10.4 steps/s alone to 0.87 beside a
2-worker collection; with 1 thread it ran at 7.1 there (docs/performance.md, "Sharing the cores").

The free cores are measured from /proc/stat (Linux): the busy time of the cores this process may run
on, minus this process's own CPU time, over a short window. Where that cannot be read, every usable
core counts as free (torch's own default).

The count is measured when a run starts and again every 5 s while it trains (`Governor`), so that
a collection started later does not slow the run down. The thread count changes the order of
floating-point sums, so the same seed gives the same model only at the same thread counts: on an
idle machine the automatic count stays at the usable cores; every evaluation line of
metrics.jsonl says the count in use ("threads"); `--threads N` (or OMP_NUM_THREADS) pins it.

Several processes of one run on one machine (the ranks of a data-parallel run, affcli/distributed.py)
split the free cores: `group` names their pids, their CPU time does not count as load from
elsewhere, and each takes its share (the first ones one more). A pinned count is per process.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

WINDOW_S = 0.2  # the measuring window: long enough for 10 ms clock ticks to count
CLOCK_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _cpus() -> set[int]:
    """The CPUs this process may run on (its affinity; every CPU where that cannot be read)."""
    return os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set(range(os.cpu_count() or 1))


def usable_cores() -> int:
    """Cores this process may run on: its CPU affinity, capped by a cgroup (v2) CPU quota."""
    n = len(_cpus())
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


def _run_seconds(group: tuple[int, ...]) -> float:
    """CPU seconds used so far by this process and the other processes of its run (`group`)."""
    total = time.process_time()
    for pid in group:
        if pid != os.getpid():
            try:  # /proc/PID/stat: utime and stime, the 14th and 15th fields, after the ")" of the name
                fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
                total += (int(fields[11]) + int(fields[12])) / CLOCK_TICK
            except (OSError, ValueError, IndexError):
                pass  # a process that has exited uses no CPU
    return total


class LoadMeter:
    """Cores' worth of CPU time used by other processes since the last reading (None where
    /proc/stat cannot be read): busy ticks of this process's cores minus the CPU time of its run
    (this process and `group`)."""

    def __init__(self, group: tuple[int, ...] = ()) -> None:
        self.cpus, self.group = _cpus(), tuple(group)
        self._last = self._snapshot()

    def _snapshot(self) -> tuple[int | None, float, float]:
        return _busy_ticks(self.cpus), _run_seconds(self.group), time.monotonic()

    def busy_elsewhere(self) -> float | None:
        (b0, own0, t0), (b1, own1, t1) = self._last, self._snapshot()
        self._last = (b1, own1, t1)
        if b0 is None or b1 is None or t1 <= t0:
            return None
        return max(0.0, ((b1 - b0) / CLOCK_TICK - (own1 - own0)) / (t1 - t0))


def busy_elsewhere(window_s: float = WINDOW_S, group: tuple[int, ...] = ()) -> float | None:
    """Cores' worth of CPU time that other processes (not of `group`) use during the next `window_s` seconds."""
    meter = LoadMeter(group)
    time.sleep(window_s)
    return meter.busy_elsewhere()


def _pinned(requested: int) -> int | None:
    """`requested` when > 0, else OMP_NUM_THREADS when it is set (the variable torch itself reads: a
    user or a test suite that pins it keeps it), else None (automatic)."""
    if requested > 0:
        return requested
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    return int(env) if env.isdigit() and int(env) > 0 else None


def free_cores(busy: float | None, group: tuple[int, ...] = ()) -> int:
    """Usable cores minus those other processes keep busy (all of them when unknown), and of those
    this process's share among the run's processes `group` (the first ones one more); at least 1."""
    cores = usable_cores()
    free = cores if busy is None else max(1, min(cores, round(cores - busy)))
    n = max(1, len(group))
    index = group.index(os.getpid()) if os.getpid() in group else 0
    return max(1, free // n + (index < free % n))


def choose(requested: int = 0, group: tuple[int, ...] = ()) -> int:
    """The thread count for a run: the pinned count (_pinned), else this process's share of the
    free cores measured now."""
    pinned = _pinned(requested)
    return pinned if pinned is not None else free_cores(busy_elsewhere(group=group), group)


class Governor:
    """Keeps an automatic thread count right while a run goes on: `update()`, called after every
    step, reads the load every `every_s` seconds and sets torch's threads to the free cores (a
    run that collapsed would take minutes to reach a fixed step count; reading /proc/stat costs
    microseconds). A pinned count (--threads N, OMP_NUM_THREADS) is never changed."""

    def __init__(self, requested: int, current: int, every_s: float = 5.0, group: tuple[int, ...] = ()) -> None:
        self.auto, self.group = _pinned(requested) is None, tuple(group)
        self.meter = LoadMeter(self.group) if self.auto else None
        self.current, self.every_s = current, every_s
        self._read_at = time.monotonic()

    def update(self) -> int:
        if self.auto and time.monotonic() - self._read_at >= self.every_s:
            self._read_at = time.monotonic()
            n = free_cores(self.meter.busy_elsewhere(), self.group)
            if n != self.current:
                import torch

                torch.set_num_threads(n)
                self.current = n
        return self.current


def apply(requested: int = 0, group: tuple[int, ...] = ()) -> int:
    """Set torch's intra-op threads to choose(requested, group); returns the count."""
    import torch

    n = choose(requested, group)
    torch.set_num_threads(n)
    return n
