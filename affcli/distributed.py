"""Data-parallel training (DDP): `torchrun --nproc-per-node N -m affcli train …`, or
`affcli train --ddp N`, which starts the N processes on this machine itself (`launch`), as torchrun
would: both reach `train.train` with the same environment (RANK, WORLD_SIZE, LOCAL_RANK,
MASTER_ADDR, MASTER_PORT), and `join` turns that into a `World`.

What the ranks share and what each does (docs/model.md, "affcli train"):
- `--batch-size` is the global batch: the tuples of one optimiser step over all ranks. Each rank
  draws its `share` of it, so a learning rate means what it means in one process.
- Each rank draws from its own generator, seeded by (seed, rank) (`rank_seed`), so that the ranks
  draw different tuples, deterministically.
- After the backward pass `average_gradients` sums every rank's gradients, each weighted by its
  share of the batch, in one all-reduce: every rank applies the same update, the weights stay the
  same on every rank, and the update is that of the mean loss over the global batch.
- Rank 0 alone evaluates and writes (metrics.jsonl, latents, checkpoints); a checkpoint holds
  every rank's generator state (`gather`), so a resumed run continues each rank's stream.
- The same seed with the same number of ranks (and threads per rank) gives the same weights bit
  for bit.

Backends: gloo on CPU; where CUDA is available the group is "cpu:gloo,cuda:nccl", so gradients on a
GPU (one device per local rank) go through nccl and the small control messages through gloo.

This module imports only the standard library at module level (the CLI's launcher uses it).
"""

from __future__ import annotations

import os
import pickle
import signal
import socket
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import timedelta
from typing import Any, Callable, Iterator

from affcli.errors import InputError

ENV = ("RANK", "WORLD_SIZE", "LOCAL_RANK", "MASTER_ADDR", "MASTER_PORT")
HOST = "127.0.0.1"  # --ddp: the rendezvous of processes on one machine never leaves it
# a rank waits this long for the others (rank 0 evaluates and checkpoints while they wait)
TIMEOUT = timedelta(minutes=30)


@dataclass(frozen=True)
class World:
    rank: int
    size: int
    local_rank: int
    local_pids: tuple[int, ...]  # the run's processes on this machine, by local rank (their thread shares)

    @property
    def main(self) -> bool:
        """Rank 0: the one that evaluates and writes."""
        return self.rank == 0


def requested_size() -> int:
    """WORLD_SIZE of the environment (torchrun or `launch` set it); 1 when not set."""
    value = os.environ.get("WORLD_SIZE", "1").strip()
    if not value.isdigit() or int(value) < 1:
        raise InputError(f"WORLD_SIZE={value!r} is not a positive process count")
    return int(value)


@contextmanager
def joined() -> Iterator[World | None]:
    """The process group of the environment's ranks while the block runs; None for one process."""
    size = requested_size()
    if size == 1:
        yield None
        return
    import torch
    import torch.distributed as dist

    try:
        rank, local_rank = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", os.environ["RANK"]))
        os.environ["MASTER_ADDR"], os.environ["MASTER_PORT"]  # noqa: B018 (env:// reads them)
    except (KeyError, ValueError) as err:
        raise InputError(f"WORLD_SIZE={size} but the rank environment is incomplete ({err}): start the ranks with "
                         "torchrun or `affcli train --ddp N`") from None
    backend = "gloo"
    if torch.cuda.is_available():
        torch.cuda.set_device(local_rank % torch.cuda.device_count())  # one device per local rank
        backend = "cpu:gloo,cuda:nccl"
    dist.init_process_group(backend, init_method="env://", rank=rank, world_size=size, timeout=TIMEOUT)
    try:
        peers: list = [None] * size
        dist.all_gather_object(peers, (socket.gethostname(), local_rank, os.getpid()))
        here = sorted((lr, pid) for host, lr, pid in peers if host == socket.gethostname())
        yield World(rank, size, local_rank, tuple(pid for _, pid in here))
    finally:
        dist.destroy_process_group()


def share(total: int, world: World | None) -> int:
    """This rank's part of `total` (the global batch): equal parts, the first ranks one more."""
    if world is None:
        return total
    return total // world.size + (world.rank < total % world.size)


def rank_seed(seed: int, world: World | None) -> int | list[int]:
    """The seed of a rank's sampling generator: the run's seed alone for one process (the stream a
    single-process run has always had), (seed, rank) for a rank of several."""
    return seed if world is None else [seed, world.rank]


def average_gradients(world: World, params: list, weight: float, logged: list):
    """Replace each parameter's gradient by the sum over ranks of (rank's share of the batch, `weight`)
    × (its gradient), in one all-reduce of one flat buffer; `logged` (scalar tensors: the loss and
    its terms) are averaged the same way, in the same message, and returned as one (n_logged,) tensor.

    One flat message instead of DistributedDataParallel's hooks: the model is trained through its
    `loss` method rather than `forward`, a channel dropped from a whole batch leaves its encoder
    without a gradient on one rank only (a missing gradient counts as zeros here), and the model is
    small enough (1.35 M parameters by default on grasp) that overlapping communication with the backward
    pass saves little."""
    import torch
    import torch.distributed as dist

    params = [p for p in params if p.requires_grad]
    device = params[0].device
    parts = [(p.grad if p.grad is not None else torch.zeros_like(p)).reshape(-1) for p in params]
    flat = torch.cat(parts + [torch.stack([t.detach().float().to(device) for t in logged])]) * weight  # (n_params + n_logged,)
    dist.all_reduce(flat)
    offset = 0
    for p in params:
        p.grad = flat[offset:offset + p.numel()].view_as(p)
        offset += p.numel()
    return flat[offset:]


def any_rank(world: World | None, *flags: bool) -> tuple[bool, ...]:
    """Each flag, true on every rank when it is true on any (a Ctrl-C or a clock that reached one
    rank first: the ranks must checkpoint and stop at the same step)."""
    if world is None:
        return tuple(flags)
    import torch
    import torch.distributed as dist

    t = torch.tensor([int(f) for f in flags], dtype=torch.int32)  # (n_flags,) on the CPU: gloo
    dist.all_reduce(t, op=dist.ReduceOp.MAX)
    return tuple(bool(v) for v in t.tolist())


def gather(world: World | None, obj: Any) -> list:
    """`obj` of every rank, by rank (on every rank)."""
    if world is None:
        return [obj]
    import torch.distributed as dist

    out: list = [None] * world.size
    dist.all_gather_object(out, obj)
    return out


def from_main(world: World | None, fn: Callable[[], Any]) -> Any:
    """fn() run on rank 0 alone, its result on every rank; an exception it raises is raised on
    every rank (so that a refused command stops all of them at once instead of leaving the others
    waiting for rank 0)."""
    if world is None:
        return fn()
    import torch.distributed as dist

    box: list = [None]
    if world.main:
        try:
            box[0] = ("ok", fn())
        except BaseException as err:
            box[0] = ("error", err if _picklable(err) else RuntimeError(str(err)))
            dist.broadcast_object_list(box, src=0)
            raise
    dist.broadcast_object_list(box, src=0)
    kind, value = box[0]
    if kind == "error":
        raise value
    return value


def _picklable(obj: Any) -> bool:
    try:
        pickle.dumps(obj)
        return True
    except Exception:
        return False


# -- the launcher of `affcli train --ddp N` ------------------------------------------------------------
def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


def _die_with_parent() -> None:
    """In a rank, before exec: be killed when the launcher dies (Linux), so that a killed launcher
    leaves no ranks training on (rank 0's lock and atomic checkpoints make the kill safe)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def launch(n: int, command: list[str], poll_s: float = 0.1) -> int:
    """Run `command` (`python -m affcli train …`, or a benchmark's worker) as N ranks on this machine
    (a rendezvous on 127.0.0.1) and return the run's exit code.

    Rank 0's output is the command's own (progress, the error line, the checkpoint path); the other
    ranks' stdout is dropped and their stderr kept aside, shown only when the failure began there.
    Ctrl-C (SIGINT) and SIGTERM are passed on to every rank once per signal, so that the first one
    checkpoints and stops all ranks at the same step and a second one stops them at once, as for
    one process. When a rank fails, the others are stopped (they would wait for it)."""
    port = _free_port()
    logs, procs = [], []
    for rank in range(n):
        env = {**os.environ, "RANK": str(rank), "WORLD_SIZE": str(n), "LOCAL_RANK": str(rank),
               "LOCAL_WORLD_SIZE": str(n), "MASTER_ADDR": HOST, "MASTER_PORT": str(port)}
        log = None if rank == 0 else tempfile.TemporaryFile()
        logs.append(log)
        procs.append(subprocess.Popen(command, env=env,
                                      stdout=None if rank == 0 else subprocess.DEVNULL, stderr=log,
                                      process_group=0, preexec_fn=_die_with_parent))

    def forward(signum, frame) -> None:  # each rank sits in its own process group: it gets the signal once
        for p in procs:
            if p.poll() is None:
                p.send_signal(signum)

    old = {sig: signal.signal(sig, forward) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        first = None  # the rank that failed first
        while any(p.poll() is None for p in procs):
            if first is None:
                first = next((r for r, p in enumerate(procs) if p.poll() not in (None, 0)), None)
                if first is not None and procs[first].returncode != 130:  # a Ctrl-C stops every rank by itself
                    for p in procs:
                        if p.poll() is None:
                            p.terminate()
            time.sleep(poll_s)
        codes = [p.wait() for p in procs]
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    if first is None:
        first = next((r for r, c in enumerate(codes) if c != 0), None)
    if first is not None and first != 0 and codes[0] in (0, -signal.SIGTERM):
        logs[first].seek(0)
        sys.stderr.write(logs[first].read().decode(errors="replace"))  # the failure began there
    for log in logs[1:]:
        log.close()
    if first is None:
        return 0
    code = codes[0] if codes[0] > 0 else codes[first]
    return code if code > 0 else 1
