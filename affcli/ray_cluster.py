"""Ray as an optional engine (`--engine ray`): connect to a cluster, run plain functions as Ray tasks
and hand their results back in submission order.

Why tasks and not actors: a task whose worker process dies (killed, out of memory, a lost node) is
re-run by Ray on another worker (`max_retries`), and every affcli job is a pure function of its
inputs (a rollout of its own seed, a training run that resumes from its own checkpoints), so a retry
gives the same result. A worker process keeps module state between tasks, which is where a job
caches what is slow to build (collect: the PyBullet world).

Ray is an extra (`pip install 'affcli[ray]'`); without it `--engine ray` is refused with that line.
The driver keeps every write: results come back to it and it alone commits them (one writer per
store, affcli/lock.py), so a cluster never touches the stores directly.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from affcli.errors import InputError

ENGINES = ("local", "ray")
INSTALL = "pip install 'affcli[ray]'"
RETRIES = 3  # re-runs of a task whose worker died (Ray's own default for tasks)


def check_engine(engine: str, address: str | None) -> None:
    """Refuse an unknown engine, an address without Ray, or Ray missing, before any work starts."""
    if engine not in ENGINES:
        raise InputError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "local" and address is not None:
        raise InputError("--address names a Ray cluster: it needs --engine ray")
    if engine == "ray":
        import_ray()


def import_ray():
    try:
        import ray
    except ImportError:
        raise InputError(f"--engine ray needs Ray, which is not installed here: {INSTALL}") from None
    return ray


@contextlib.contextmanager
def connect(address: str | None) -> Iterator[Any]:
    """The `ray` module, connected. address None: RAY_ADDRESS, else the newest cluster started on this
    machine with `ray start`, else a local one started now (and stopped on exit); "auto": an existing
    cluster only; "HOST:PORT": that cluster."""
    ray = import_ray()
    if ray.is_initialized():  # a caller (or a test) already connected: use it, leave it running
        yield ray
        return
    # Ray's own log lines and its dashboard are of no use to a CLI run; its workers' stdout/stderr
    # stay in the cluster's log folder instead of interleaving with the progress bar
    os.environ.setdefault("RAY_DEDUP_LOGS", "0")
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING, configure_logging=True)
    except (ConnectionError, ValueError, RuntimeError) as err:
        where = "an existing Ray cluster (--address auto)" if address == "auto" else f"the Ray cluster at {address}"
        raise InputError(f"cannot connect to {where}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_cpus(ray) -> int:
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


def ordered_map(ray, fn: Callable[..., Any], jobs: Iterable[tuple], in_flight: int, num_cpus: float = 1) -> Iterator[Any]:
    """fn(*job) for every job as Ray tasks, yielded in the order of `jobs`. At most `in_flight` tasks
    are queued at a time: the cluster stays busy while results that arrive out of order wait only
    for the one in front of them, and a long plan never floods the object store. A failure in fn
    itself is raised here as its own exception (not Ray's wrapper); pending tasks are cancelled when
    the caller stops early (an error, Ctrl-C)."""
    task = ray.remote(num_cpus=num_cpus, max_retries=RETRIES, retry_exceptions=False)(fn)
    todo = iter(jobs)
    pending: deque = deque(task.remote(*job) for _, job in zip(range(max(1, in_flight)), todo))  # range first: zip must not draw a job it drops
    try:
        while pending:
            result = get(ray, pending.popleft())
            nxt = next(todo, None)
            if nxt is not None:
                pending.append(task.remote(*nxt))
            yield result
    finally:
        for ref in pending:
            ray.cancel(ref, force=True)


def get(ray, ref) -> Any:
    """ray.get, with a task's own exception re-raised as itself (e.g. a ConfigError keeps its message)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as err:
        cause = getattr(err, "cause", None)
        if isinstance(cause, BaseException):
            raise cause from None
        raise
