"""Row lists as text, for `--rollouts` and for the rows a derived store records of each source:
comma-separated Python-style ranges, end exclusive, e.g. ``0:40,45,50:60`` (rows 0..39, 45, 50..59);
``50:`` runs to the last row. What ``rows_text`` writes, ``parse_rows`` reads back."""

from __future__ import annotations

import numpy as np

from affcli.errors import InputError


def parse_rows(text: str, n: int, what: str = "--rollouts") -> np.ndarray:
    """(k,) int64 row indices named by `text`, in the order given, each in range(n); InputError otherwise."""
    out: list[int] = []
    for part in (p.strip() for p in str(text).split(",")):
        if not part:
            raise InputError(f"{what} {text!r}: an empty entry; give rows like 0:40,45")
        start, sep, stop = part.partition(":")
        try:
            lo = int(start) if start.strip() else 0
            hi = (int(stop) if stop.strip() else n) if sep else lo + 1
        except ValueError:
            raise InputError(f"{what} {text!r}: {part!r} is not a row or a range START:STOP") from None
        if lo < 0 or hi > n or lo >= hi:
            raise InputError(f"{what} {text!r}: {part!r} is not within rows 0..{n - 1} (or is empty)")
        out.extend(range(lo, hi))
    return np.asarray(out, np.int64)


def rows_text(rows: np.ndarray) -> str:
    """`rows` as the shortest text parse_rows reads back: runs of consecutive rows become START:STOP."""
    rows = np.asarray(rows, np.int64)
    if rows.size == 0:
        return ""
    breaks = np.flatnonzero(np.diff(rows) != 1) + 1  # where a run of consecutive rows ends
    parts = []
    for run in np.split(rows, breaks):
        lo, hi = int(run[0]), int(run[-1]) + 1
        parts.append(str(lo) if hi == lo + 1 else f"{lo}:{hi}")
    return ",".join(parts)
