"""The interpreter behind run_cli for the commands that import torch (tests/conftest.py).

Importing torch costs about 2 s of CPU, and the suite runs about a hundred such commands. This
process imports the CLI and the libraries its commands import once, then forks one child per
command: the child is an interpreter in the state a fresh one reaches after those imports. It takes
the caller's working directory, environment and arguments, runs `affcli` with its output in two files
and ends as a fresh interpreter would (SystemExit, atexit handlers, non-daemon threads joined).

What it cannot give is what a fresh interpreter reads while it starts: the str hash seed (every
child shares this server's) and variables read at import time (PYTHONPATH, ...). run_cli starts a
real process where a test depends on either (an explicit env, or fresh=True).

Protocol, one JSON object per line: request {"args", "cwd", "env", "stdout", "stderr"} on stdin;
replies {"pid"} when the child started, then {"rc"} when it ended, on stdout."""

from __future__ import annotations

import json
import os
import sys


def _child(req: dict) -> None:
    """Become the command: never returns (the SystemExit ends this interpreter)."""
    import signal

    signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a fresh interpreter
    for fd, path, flags in ((0, os.devnull, os.O_RDONLY), (1, req["stdout"], os.O_WRONLY | os.O_TRUNC),
                            (2, req["stderr"], os.O_WRONLY | os.O_TRUNC)):
        new = os.open(path, flags)
        os.dup2(new, fd)
        os.close(new)
    sys.stdin = open(0, closefd=False)  # the server's request pipe is gone from fd 0
    os.chdir(req["cwd"])
    os.environ.clear()
    os.environ.update(req["env"])
    sys.argv = ["-c", *req["args"]]  # what `python -c "...main()" ARGS` gives
    sys.path[0] = ""  # and its first import path (the working directory), not this file's folder
    from affcli.cli.app import main

    main()
    raise SystemExit(0)


def serve() -> None:
    import importlib

    # the CLI, and what its torch commands import lazily (a module left out costs its import in every child)
    for name in ("affcli.cli.app", "affcli.cli.console", "affcli.train", "affcli.transfer", "affcli.query",
                 "affcli.evaluation.tables", "affcli.analysis.eval_outputs", "affcli.data.store",
                 "affcli.execution.simulate", "affcli.imitation.execute", "affcli.report.pipeline", "pybullet"):
        importlib.import_module(name)

    import gc

    # the imported objects into the collector's permanent generation: a child's collections then
    # leave their pages alone, where touching them copied most of this process (1.1 s a command, 0.5 s with it)
    gc.freeze()
    reply = sys.stdout
    for line in sys.stdin:
        req = json.loads(line)
        pid = os.fork()
        if pid == 0:
            _child(req)
        reply.write(json.dumps({"pid": pid}) + "\n")
        reply.flush()
        _, status = os.waitpid(pid, 0)
        reply.write(json.dumps({"rc": os.waitstatus_to_exitcode(status)}) + "\n")
        reply.flush()


if __name__ == "__main__":
    serve()
