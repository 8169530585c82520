"""File formats of query inputs and outputs (docs/model.md, `affcli query`).

Trajectories: `.npy` (T, d) = a full trajectory on uniform normalised time t in [0, 1]; `.npz` with
`t (n,)` and `y (n, d)` = sparse observations (e.g. only the final object position at t = 1); `.csv`
with a header whose `t` column is the time and whose other columns are the d values.
Images: 16-bit PNG of depth in millimetres, or `.npy` (H, W) of depth in metres.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

from affcli.errors import InputError

Observation = tuple[np.ndarray, np.ndarray]  # t (n,), y (n, d)

# Bounds on what one input may hold, checked before it is read whole: a trajectory of a million
# points or a 16k x 16k image is a mistake here, and reading it would exhaust the machine.
MAX_POINTS = 100_000  # time points of one trajectory file
MAX_IMAGE_SIDE = 4096  # pixels per side of a depth image
MAX_FILE_BYTES = 64 * 2**20  # of any one input file
MAX_T = 10_000  # time points of a generated trajectory (query --T)


def check_finite(name: str, x: np.ndarray) -> None:
    if not np.isfinite(x).all():
        raise InputError(f"{name}: contains NaN or inf values")


def real_array(name: str, value) -> np.ndarray:
    """`value` as float64, refusing what is not a plain real number array (bool, complex, text,
    records, objects): casting those would silently change their meaning."""
    a = np.asarray(value)
    if a.dtype.kind not in "iuf":
        raise InputError(f"{name}: expected real numbers, got an array of dtype {a.dtype}")
    return a.astype(np.float64)


def as_observation(name: str, value, dim: int) -> Observation:
    """A (t, y) pair from a full (T, d) array or a (t, y) pair, checked against the channel's d."""
    if isinstance(value, tuple):
        t, y = (real_array(name, v) for v in value)
    else:
        y = real_array(name, value)
        t = None
    if y.shape[:1] and y.shape[0] > MAX_POINTS:
        raise InputError(f"{name}: {y.shape[0]} time points; at most {MAX_POINTS} are accepted")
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


def _input_file(path: Path) -> Path:
    """An existing regular input file of bounded size."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file" if not path.exists() else f"{path}: not a regular file")
    size = path.stat().st_size
    if size == 0:
        raise InputError(f"{path}: the file is empty")
    if size > MAX_FILE_BYTES:
        raise InputError(f"{path}: {size / 2**20:.0f} MiB; input files of at most {MAX_FILE_BYTES // 2**20} MiB are accepted")
    return path


def load_npy(path: Path) -> np.ndarray:
    """A .npy array, its header checked (dtype, size) before the data is read."""
    with open(path, "rb") as f:
        if f.read(6) != b"\x93NUMPY":
            raise InputError(f"{path}: not a .npy file (no NumPy header)")
    try:
        head = np.load(path, mmap_mode="r", allow_pickle=False)  # reads the header only
        if head.dtype.kind not in "iuf":
            raise InputError(f"{path}: expected real numbers, got an array of dtype {head.dtype}")
        return np.array(head)
    except InputError:
        raise
    except (OSError, ValueError, EOFError) as err:
        raise InputError(f"{path}: not a readable .npy array ({_first_line(err)})") from None


def read_trajectory(path: Path, dim: int) -> Observation:
    path = _input_file(path)
    suffix = path.suffix.lower()
    try:
        if suffix == ".npy":
            value = load_npy(path)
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
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:  # a damaged or foreign file
        raise InputError(f"{path}: cannot read it ({_first_line(err)})") from None
    return as_observation(str(path), value, dim)


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _read_csv(path: Path) -> Observation:
    header, data = read_csv_table(path)
    ti = header.index("t")
    return data[:, ti], np.delete(data, ti, axis=1)


def read_csv_table(path: Path) -> tuple[list[str], np.ndarray]:
    """(header, (n, columns) float64 rows) of a numeric CSV with a `t` column (not yet checked for
    NaN or order: a trajectory reader does that)."""
    path = _input_file(path)
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    if not lines:
        raise InputError(f"{path}: empty CSV file")
    header = [h.strip() for h in lines[0].split(",")]
    if "t" not in header:
        raise InputError(f"{path}: the CSV header needs a 't' column (normalised time), got {header}")
    rows = [ln.split(",") for ln in lines[1:]]
    for k, row in enumerate(rows, 2):
        if len(row) != len(header):
            raise InputError(f"{path}: line {k} has {len(row)} values, the header has {len(header)} columns")
    try:
        data = np.array([[float(v) for v in row] for row in rows], np.float64).reshape(-1, len(header))
    except ValueError as err:
        raise InputError(f"{path}: not a table of numbers ({err})") from None
    return header, data


def read_image(path: Path, png_scale: float = 0.001) -> np.ndarray:
    """Depth image in metres, (H, W). png_scale: metres per unit of a 16-bit PNG (0.001: millimetres;
    a camera's own depth unit otherwise). 0 stays 0 (a camera's "no reading")."""
    path = _input_file(path)
    suffix = path.suffix.lower()
    if suffix == ".npy":
        depth = load_npy(path).astype(np.float64)
    elif suffix == ".png":
        import cv2

        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None:
            raise InputError(f"{path}: not a readable PNG")
        if raw.dtype != np.uint16 or raw.ndim != 2:
            raise InputError(f"{path}: expected a single-channel 16-bit depth PNG (millimetres), got {raw.dtype} {raw.shape}")
        depth = raw.astype(np.float64) / (1.0 / png_scale)  # divided: the default is exactly raw / 1000 as before
    else:
        raise InputError(f"{path}: unknown image format {suffix!r} (use a 16-bit .png in mm or .npy in m)")
    if depth.ndim != 2:
        raise InputError(f"{path}: expected a depth image of shape (H, W), got {depth.shape}")
    if max(depth.shape) > MAX_IMAGE_SIDE or min(depth.shape) < 1:
        raise InputError(f"{path}: image of {depth.shape[0]}x{depth.shape[1]} pixels; sides of 1..{MAX_IMAGE_SIDE} are accepted")
    check_finite(str(path), depth)
    if depth.min() < 0:
        raise InputError(f"{path}: negative depth values (min {depth.min():g} m); depth is a distance in metres")
    return depth.astype(np.float32)


def nearest_existing(path: Path) -> Path:
    """`path` itself if it exists, else its nearest existing ancestor (what a write there would need
    to be a writable folder)."""
    found = Path(path).absolute()
    while not found.exists():
        found = found.parent
    return found


def output_dir(path: Path, flag: str = "--out", create: bool = True) -> Path:
    """Create (or reuse) an output folder; InputError if it is a file or cannot be written.
    create=False only checks, so that a command can refuse a bad --out before its work starts
    without leaving an empty folder behind when something else fails."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{flag} {path} is a file, not a folder")
    parent = nearest_existing(path)
    if not parent.is_dir():
        raise InputError(f"{flag} {path}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path}: {parent} is not writable")
    if not create:
        return path
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f"cannot create {flag} {path}: {err.strerror}") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise InputError(f"{flag} {path} is not writable")
    return path


def output_file(path: Path, flag: str = "--out") -> Path:
    """Check that a file can be written at path (its folder exists or can be made, and is writable)."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{flag} {path} is a folder; give a file name")
    output_dir(path.parent, flag=f"the folder of {flag}", create=False)
    return path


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

