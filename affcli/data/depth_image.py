"""Depth-safe preparation of a camera's depth image for the model (docs/datasets-import.md, "The depth
method"): `affcli dataset import` and `affcli query --object cam.png --object-crop ...` both use it.

A camera image of another size becomes the model's (H, W) input in three steps:

1. **Crop** a window of the model's aspect ratio: the largest centred one ("center"), one of a given
   size centred on the object ("object"), or a given pixel box (x0, y0, x1, y1).
2. **Fill** pixels without a reading (0, what depth cameras report where they see nothing) with the
   window's farthest valid depth: the background (the table, in a view from above).
3. **Resize** by picking pixels ("nearest": each output pixel is the input pixel at its centre, as the
   simulator's camera renders one ray per pixel) or by the nearest surface of each cell ("minpool":
   the minimum over the input pixels the output pixel touches, so thin parts survive a shrink).

Neither resize ever blends two depths: interpolating across an object's edge would invent surfaces
floating between the object and the table. What this does not do: re-project. A camera with other
intrinsics or another viewpoint gives another perspective, which crop + resize cannot undo; it
assumes a viewpoint like the model's (looking at the object from about the same direction), with the
crop window chosen so that the object covers about as many pixels as in the training images.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from affcli.errors import InputError

CROPS = ("center", "object")  # or a pixel box (x0, y0, x1, y1)
RESIZES = ("nearest", "minpool")
# crop = "object": the table plane is refitted this many times to the pixels near it
PLANE_FITS = 8
FIT_PIXELS = 20_000  # at most about this many pixels take part in each fit
KEYS = ("scale", "crop", "window", "resize", "margin")  # of a [depth] table (from_dict)


@dataclass(frozen=True)
class DepthMethod:
    """How a camera depth image becomes the model's input (module doc)."""

    # "center", "object" or a pixel box (x0, y0, x1, y1): columns x0..x1-1, rows y0..y1-1
    crop: str | tuple[int, int, int, int] = "center"
    # crop = "object": (h, w) camera pixels of the window centred on the object; None: the model's (H, W)
    window: tuple[int, int] | None = None
    resize: str = "nearest"
    # crop = "object": m; object pixels lie at least this much nearer than the fitted table plane
    margin: float = 0.01
    # m per unit of a 16-bit PNG (0.001: millimetres; a RealSense's depth scale, say, otherwise)
    scale: float = 0.001

    def __post_init__(self) -> None:
        if isinstance(self.crop, str):
            if self.crop not in CROPS:
                raise InputError(f"depth crop must be one of {', '.join(CROPS)} or a box x0,y0,x1,y1, got {self.crop!r}")
        else:
            box = _ints("depth crop box", self.crop, 4)
            x0, y0, x1, y1 = box
            if min(box) < 0 or x1 <= x0 or y1 <= y0:
                raise InputError(f"depth crop box {list(box)} must be x0,y0,x1,y1 with 0 <= x0 < x1 and 0 <= y0 < y1")
            object.__setattr__(self, "crop", box)
        if self.window is not None:
            window = _ints("depth window", self.window, 2)
            if min(window) < 1:
                raise InputError(f"depth window {list(window)} must be h,w of at least 1 pixel")
            if self.crop != "object":
                raise InputError("a depth window is the size of the crop around the object: it needs crop = object")
            object.__setattr__(self, "window", window)
        if self.resize not in RESIZES:
            raise InputError(f"depth resize must be one of {', '.join(RESIZES)}, got {self.resize!r}")
        for name, value, hi in (("margin", self.margin, 1.0), ("scale", self.scale, 1.0)):
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0 < value <= hi:
                raise InputError(f"depth {name} must be a number in (0, {hi:g}] m, got {value!r}")

    def to_json(self) -> dict[str, Any]:
        return {"crop": self.crop if isinstance(self.crop, str) else list(self.crop),
                **({"window": list(self.window)} if self.window else {}),
                "resize": self.resize, "margin": self.margin, "scale": self.scale}

    @classmethod
    def from_dict(cls, table: Any) -> DepthMethod:
        """From a scenario file's [depth] table (keys KEYS, all optional); InputError on a bad one."""
        if not isinstance(table, dict):
            raise InputError(f"[depth] must be a table, got {table!r}")
        unknown = [k for k in table if k not in KEYS]
        if unknown:
            raise InputError(f"unknown key {unknown[0]!r} in [depth] (known: {', '.join(KEYS)})")
        crop = table.get("crop", "center")
        return cls(crop=crop if isinstance(crop, str) else tuple(_ints("depth crop box", crop, 4)),
                   window=None if "window" not in table else _ints("depth window", table["window"], 2),
                   resize=table.get("resize", "nearest"), margin=table.get("margin", 0.01), scale=table.get("scale", 0.001))

    @classmethod
    def from_options(cls, crop: str | None, window: str | None, resize: str | None, margin: float | None,
                     scale: float | None) -> DepthMethod | None:
        """From command-line text (`--object-crop object --object-window 96x96 ...`); None when no
        option is given (the image is then taken as it is, at the model's size)."""
        if all(v is None for v in (crop, window, resize, margin, scale)):
            return None
        box: str | tuple = crop or "center"
        if crop is not None and crop not in CROPS:
            box = tuple(_parse_ints("--object-crop", crop, ",", 4, "center, object or x0,y0,x1,y1"))
        size = None if window is None else tuple(_parse_ints("--object-window", window, "x", 2, "HxW, e.g. 96x96"))
        return cls(box, size, resize or "nearest", 0.01 if margin is None else margin, 0.001 if scale is None else scale)


def prepare(depth: np.ndarray, size: tuple[int, int], method: DepthMethod) -> np.ndarray:
    """A camera depth image (h0, w0) in metres, 0 = no reading -> the model's (H, W) float32 input."""
    depth = np.asarray(depth, np.float64)
    H, W = (int(s) for s in size)
    valid = depth > 0
    if not valid.any():
        raise InputError("the depth image has no valid pixel (every one is 0, no reading)")
    x0, y0, x1, y1 = crop_box(depth, valid, (H, W), method)
    window = depth[y0:y1, x0:x1]  # (h, w)
    ok = valid[y0:y1, x0:x1]
    if not ok.any():
        raise InputError(f"the crop box {[x0, y0, x1, y1]} holds no valid depth pixel (every one is 0)")
    window = np.where(ok, window, window[ok].max())  # no reading -> the background (module doc, step 2)
    return resize(window, (H, W), method.resize).astype(np.float32)


def crop_box(depth: np.ndarray, valid: np.ndarray, size: tuple[int, int], method: DepthMethod) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) of the window to keep, of the model's aspect ratio H:W (within a pixel)."""
    h0, w0 = depth.shape
    H, W = size
    if method.crop == "center":
        h, w = (h0, max(1, round(h0 * W / H))) if w0 * H >= h0 * W else (max(1, round(w0 * H / W)), w0)
        y0, x0 = (h0 - h) // 2, (w0 - w) // 2
        return x0, y0, x0 + w, y0 + h
    check_window(method, size)
    if method.crop == "object":
        h, w = method.window or (H, W)
        if h > h0 or w > w0:
            raise InputError(f"depth window {h}x{w} is larger than the image ({h0}x{w0})")
        cy, cx = object_centre(depth, valid, method.margin)
        # centred on the object, shifted inside the image where the object is near its border
        y0 = int(np.clip(round(cy - h / 2), 0, h0 - h))
        x0 = int(np.clip(round(cx - w / 2), 0, w0 - w))
        return x0, y0, x0 + w, y0 + h
    x0, y0, x1, y1 = method.crop
    if x1 > w0 or y1 > h0:
        raise InputError(f"depth crop box {[x0, y0, x1, y1]} reaches past the image ({w0} wide, {h0} high)")
    return x0, y0, x1, y1


def check_window(method: DepthMethod, size: tuple[int, int]) -> None:
    """InputError unless the method's window or box has the model's aspect ratio H:W (to a pixel):
    resizing another would stretch the object (checked before any image is read)."""
    H, W = size
    if method.window is not None:
        (h, w), what = method.window, f"depth window {method.window[0]}x{method.window[1]}"
    elif not isinstance(method.crop, str):
        x0, y0, x1, y1 = method.crop
        (h, w), what = (y1 - y0, x1 - x0), f"depth crop box {list(method.crop)} ({y1 - y0}x{x1 - x0})"
    else:
        return
    if abs(h * W - w * H) > max(H, W):
        raise InputError(f"{what} has another aspect ratio than the model's {H}x{W}: resizing it would stretch the "
                         f"object; give one of {H}:{W}")


def object_centre(depth: np.ndarray, valid: np.ndarray, margin: float) -> tuple[float, float]:
    """(row, column) centre of the object's bounding box: the largest connected region of pixels
    nearer than the table plane by more than `margin` m. The plane is fitted to the pixels within
    `margin` of it, starting from the median depth (the table is the image's main surface): depth
    along the optical axis of a plane is 1 / (a u + b v + c) in pixel coordinates (u, v), so the fit is
    linear in inverse depth, and it follows a tilted view."""
    import cv2

    rows, cols = np.indices(depth.shape)
    A = np.stack([cols[valid], rows[valid], np.ones(int(valid.sum()))], axis=1).astype(np.float64)  # (n, 3)
    z = depth[valid]  # (n,)
    fit = slice(None, None, max(1, len(z) // FIT_PIXELS))  # a spread subset of the pixels is plenty for 3 numbers
    plane = np.full(len(z[fit]), np.median(z))
    coef = None
    for _ in range(PLANE_FITS):
        near = np.abs(z[fit] - plane) <= margin  # the table's pixels, by the current plane
        if near.sum() < 3:
            break
        coef, *_ = np.linalg.lstsq(A[fit][near], 1.0 / z[fit][near], rcond=None)
        plane = _plane_depth(A[fit] @ coef)
    plane = np.full(len(z), np.median(z)) if coef is None else _plane_depth(A @ coef)
    mask = np.zeros(depth.shape, np.uint8)
    mask[valid] = z < plane - margin
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n < 2:
        raise InputError(f"no object found in the depth image: no pixel is nearer than the table plane by more than "
                         f"{margin:g} m (give a crop box instead, or a smaller margin)")
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))  # the largest region (0 is the background)
    x, y, w, h = (int(stats[k, c]) for c in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP, cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
    return y + h / 2, x + w / 2


def _plane_depth(inverse: np.ndarray) -> np.ndarray:
    """Depth of the plane from its inverse depth (inf where the plane lies behind the camera)."""
    return np.where(inverse > 0, 1.0 / np.maximum(inverse, 1e-12), np.inf)


def resize(image: np.ndarray, size: tuple[int, int], how: str) -> np.ndarray:
    """(h, w) -> (H, W) without blending depths (module doc, step 3). Along an axis of n -> N pixels,
    output pixel i spans [i n / N, (i + 1) n / N) in input pixels, so it touches the input pixels
    cells(n, N)[i]; "nearest" takes the one under its centre, "minpool" the minimum of those it touches."""
    if how not in RESIZES:
        raise InputError(f"resize must be one of {', '.join(RESIZES)}, got {how!r}")
    out = np.asarray(image)
    for axis, N in enumerate(size):
        n = out.shape[axis]
        if how == "nearest":
            out = np.take(out, centres(n, N), axis=axis)
        else:  # the minimum of a 2-d box is the minimum over rows of the minima over columns
            out = np.stack([np.take(out, np.arange(lo, hi), axis=axis).min(axis=axis) for lo, hi in cells(n, N)], axis=axis)
    return out


def cells(n: int, N: int) -> list[tuple[int, int]]:
    """[lo, hi) of the input pixels that each output pixel touches, along an axis of n -> N pixels."""
    return [((i * n) // N, -(-((i + 1) * n) // N)) for i in range(N)]


def centres(n: int, N: int) -> np.ndarray:
    """(N,) input pixel under each output pixel's centre, along an axis of n -> N pixels."""
    return np.minimum(((2 * np.arange(N) + 1) * n) // (2 * N), n - 1)


def _ints(what: str, value: Any, n: int) -> tuple[int, ...]:
    if not isinstance(value, list | tuple) or len(value) != n or not all(
            isinstance(v, int | np.integer) and not isinstance(v, bool) for v in value):
        raise InputError(f"{what} must be {n} integers, got {value!r}")
    return tuple(int(v) for v in value)


def _parse_ints(flag: str, text: str, sep: str, n: int, form: str) -> list[int]:
    try:
        values = [int(part) for part in text.lower().split(sep)]
    except ValueError:
        values = []
    if len(values) != n:
        raise InputError(f"{flag} expects {form}, got {text!r}")
    return values
