"""File formats of query inputs and outputs (DESIGN §5).

Trajectories: `.npy` (T, d) = a full trajectory on uniform normalised time t in [0, 1]; `.npz` with
`t (n,)` and `y (n, d)` = sparse observations (e.g. only the final object position at t = 1); `.csv`
with a header whose `t` column is the time and whose other columns are the d values.
Images: 16-bit PNG of depth in millimetres, or `.npy` (H, W) of depth in metres.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from affcli.errors import InputError

Observation = tuple[np.ndarray, np.ndarray]  # t (n,), y (n, d)


def check_finite(name: str, x: np.ndarray) -> None:
    if not np.isfinite(x).all():
        raise InputError(f"{name}: contains NaN or inf values")


def as_observation(name: str, value, dim: int) -> Observation:
    """A (t, y) pair from a full (T, d) array or a (t, y) pair, checked against the channel's d."""
    if isinstance(value, tuple):
        t, y = (np.asarray(v, np.float64) for v in value)
    else:
        y = np.asarray(value, np.float64)
        t = None
    if y.ndim == 1 and dim == 1:
        y = y[:, None]
    if t is None:  # a full trajectory on uniform normalised time
        if y.ndim != 2 or y.shape[0] < 1:
            raise InputError(f"{name}: expected a trajectory of shape (T, {dim}), got {y.shape}")
        t = np.linspace(0.0, 1.0, len(y)) if len(y) > 1 else np.ones(1)
    if t.ndim != 1 or y.ndim != 2 or len(t) != len(y) or len(t) == 0:
        raise InputError(f"{name}: expected t of shape (n,) and y of shape (n, {dim}), got {t.shape} and {y.shape}")
    if y.shape[1] != dim:
        raise InputError(f"{name}: expected {dim} values per time point (shape (n, {dim})), got {y.shape}")
    check_finite(name, t)
    check_finite(name, y)
    if t.min() < 0 or t.max() > 1:
        raise InputError(f"{name}: observation times must lie in [0, 1] (normalised time), got [{t.min():g}, {t.max():g}]")
    return t.astype(np.float32), y.astype(np.float32)


def read_trajectory(path: Path, dim: int) -> Observation:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            value = np.load(path, allow_pickle=False)
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                if "t" not in z or "y" not in z:
                    raise InputError(f"{path}: an .npz observation file needs arrays 't' (n,) and 'y' (n, d); it has {sorted(z.files)}")
                value = (z["t"], z["y"])
        elif suffix == ".csv":
            value = _read_csv(path)
        else:
            raise InputError(f"{path}: unknown trajectory format {suffix!r} (use .npy, .npz or .csv)")
    except InputError:
        raise
    except (OSError, ValueError) as err:
        raise InputError(f"{path}: cannot read it ({err})") from None
    return as_observation(str(path), value, dim)


def _read_csv(path: Path) -> Observation:
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        raise InputError(f"{path}: empty CSV file")
    header = [h.strip() for h in lines[0].split(",")]
    if "t" not in header:
        raise InputError(f"{path}: the CSV header needs a 't' column (normalised time), got {header}")
    data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:]], np.float64).reshape(-1, len(header))
    ti = header.index("t")
    return data[:, ti], np.delete(data, ti, axis=1)


def read_image(path: Path) -> np.ndarray:
    """Depth image in metres, (H, W)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".npy":
        try:
            depth = np.load(path, allow_pickle=False).astype(np.float64)
        except (OSError, ValueError) as err:
            raise InputError(f"{path}: cannot read it ({err})") from None
    elif suffix == ".png":
        import cv2

        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise InputError(f"{path}: not a readable PNG")
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise InputError(f"{path}: expected a single-channel 16-bit depth PNG (millimetres), got {raw.dtype} {raw.shape}")
        depth = raw.astype(np.float64) / 1000.0
    else:
        raise InputError(f"{path}: unknown image format {suffix!r} (use a 16-bit .png in mm or .npy in m)")
    if depth.ndim != 2:
        raise InputError(f"{path}: expected a depth image of shape (H, W), got {depth.shape}")
    check_finite(str(path), depth)
    return depth.astype(np.float32)


def write_image_png(path: Path, depth_m: np.ndarray) -> None:
    import cv2

    mm = np.clip(np.round(depth_m * 1000.0), 0, 65535).astype(np.uint16)
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.png")
    if not cv2.imwrite(str(tmp), mm):
        raise OSError(f"cannot write {path}")
    os.replace(tmp, path)


def write_npy(path: Path, array: np.ndarray) -> None:
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}.npy")
    np.save(tmp, np.asarray(array, np.float32))
    os.replace(tmp, path)


def atomic_write_text(path: Path, text: str) -> Path:
    """Write a text file whole or not at all (a temporary file, then a rename); returns path."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(text)
    os.replace(tmp, path)
    return path


def atomic_savefig(fig, path: Path, **kwargs) -> None:
    """Save a matplotlib figure whole or not at all."""
    tmp = path.with_name(f".{path.stem}.tmp-{os.getpid()}{path.suffix}")
    fig.savefig(tmp, **kwargs)
    os.replace(tmp, path)

