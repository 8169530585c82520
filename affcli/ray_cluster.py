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
import socket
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
    where = "an existing Ray cluster (--address auto)" if address == "auto" else f"the Ray cluster at {address}"
    if address not in (None, "auto"):
        _probe(address, where)
    try:
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 logging_level=logging.WARNING, configure_logging=True)
    except (ConnectionError, ValueError, RuntimeError) as err:
        raise InputError(f"cannot connect to {where}: {str(err).splitlines()[0] if str(err) else type(err).__name__}") from None
    try:
        yield ray
    finally:
        with contextlib.suppress(Exception):  # as above: a cluster already gone must not mask the exit
            ray.shutdown()


@contextlib.contextmanager
def session(engine: str, address: str | None) -> Iterator[Any]:
    """The connected `ray` module while the block runs for engine "ray" (see connect), None for
    "local": what a command that may run on either engine holds around its work."""
    if engine != "ray":
        yield None
        return
    with connect(address) as ray:
        yield ray


def _probe(address: str, where: str, timeout_s: float = 5.0) -> None:
    """Refuse an address nothing listens at within seconds: ray.init itself waits minutes for a
    cluster's control store before it gives up."""
    hostport = address.split("://", 1)[-1]
    host, _, port = hostport.rpartition(":")
    if not host or not port.isdigit():
        raise InputError(f"--address must be auto or HOST:PORT, got {address!r}")
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as err:
        raise InputError(f"cannot connect to {where}: {err.strerror or err}") from None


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
            # best effort: after a Ctrl-C (which reaches a local cluster's processes too) the cluster
            # may already be going down, and a failed cancel must not hide why the loop stopped
            with contextlib.suppress(Exception):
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
