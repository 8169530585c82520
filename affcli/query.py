"""Generate missing channels from any non-empty subset of given ones (the Python API behind
`affcli query`):

    from affcli import query
    p = query.load("checkpoints/roll")              # or query.load() for the newest run
    out = p.predict({"object": depth, "effect": (t, y)}, want=["ur10"])
    out["ur10"].mean, out["ur10"].std, out["ur10"].ambiguous

Given trajectories are a full (T, d) array on uniform time or a (t (n,), y (n, d)) pair; the object is
an (H, W) depth image in metres of the model's size (another size is refused, not resized: the model
learnt metric depth at one resolution and interpolating across edges would invent depths). A camera's
image of another size is brought to it by the depth-safe method of data/depth_image.py (crop, then a
nearest or min-pool resize): `given_from_files(..., object_method=DepthMethod(...))`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from affcli import checkpoint
from affcli.data.depth_image import DepthMethod, prepare
from affcli.data.normalize import duration_key
from affcli.ensemble import is_ensemble, load_ensemble, loaded_model
from affcli.errors import InputError
from affcli.model.std_map import IDENTITY, StdMap
from affcli.io import MAX_T, as_observation, atomic_write_text, check_finite, output_dir, write_image_png, write_npy
from affcli.model.batch import Batch
from affcli.model.blend import agent_columns, blend_weights
from affcli.model.ensemble import EnsembleModel
from affcli.model.kinds import BLENDED
from affcli.run_record import RunRecord


@dataclass
class ChannelResult:
    mean: np.ndarray  # trajectories (T, d) in physical units; the object (H, W) depth in metres
    std: np.ndarray  # same shape; recalibrated when `recalibrated`
    mean_std: float  # mean of `std`, physical units
    mean_std_norm: float  # mean of the model's raw std in normalised units (what `ambiguous` compares)
    threshold: float | None  # ambiguity threshold in normalised units (from the checkpoint)
    recalibrated: bool = False  # `std` went through the checkpoint's StdMap (evaluation/calibration.py)
    # a model with modes > 1: every alternative's gate weight (K,) and mean (K, ...) (same units as
    # `mean`, which is the most probable of them); empty for a one-Gaussian model
    mode_weights: np.ndarray = field(default_factory=lambda: np.zeros(0))
    mode_means: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # a timed model (Channels.timed), trajectories: the predicted real duration of the rollout in
    # seconds (the median exp(mu) of the log-normal) and its std to first order (duration x sigma);
    # None for the object, a fixed-length model or a baseline
    duration: float | None = None
    duration_std: float | None = None

    @property
    def times(self) -> np.ndarray | None:
        """(T,) seconds from the start of each sample of `mean` (a trajectory with a duration)."""
        return None if self.duration is None else np.linspace(0.0, self.duration, len(self.mean))

    @property
    def ambiguous(self) -> bool:
        return self.threshold is not None and self.mean_std_norm > self.threshold


@dataclass
class Feasibility:
    """Whether the model predicts that an agent can cause the effect a query asks for: the effect it
    predicts for the agent's (generated) action on the object, against the effect the query asks for
    as the model reads it (the given effect, or the one it generates from the given channels)."""

    agent: str
    distance: float  # RMS, normalised units, between those two effects
    threshold: float | None  # the checkpoint's feasibility threshold for the agent (None: an older run)

    @property
    def feasible(self) -> bool | None:
        return None if self.threshold is None else self.distance <= self.threshold

    def to_json(self) -> dict:
        return {"distance": self.distance, "threshold": self.threshold, "feasible": self.feasible}


@dataclass
class Prediction:
    given: list[str]
    weights: dict[str, float]
    outputs: dict[str, ChannelResult]
    checkpoint: str
    feasibility: dict[str, Feasibility] = field(default_factory=dict)  # wanted agent -> (Predictor.feasibility_many)

    def __getitem__(self, channel: str) -> ChannelResult:
        return self.outputs[channel]

    def summary(self) -> dict:
        return {
            "checkpoint": self.checkpoint, "given": self.given, "wanted": list(self.outputs),
            "weights": self.weights,
            "outputs": {c: {"shape": list(r.mean.shape), "mean_std": r.mean_std, "mean_std_normalised": r.mean_std_norm,
                            "std_recalibrated": r.recalibrated, "ambiguity_threshold": r.threshold, "ambiguous": r.ambiguous,
                            **({"mode_weights": r.mode_weights.tolist()} if len(r.mode_weights) else {}),
                            **({"duration_s": r.duration, "duration_std_s": r.duration_std} if r.duration is not None else {})}
                        for c, r in self.outputs.items()},
            **({"feasibility": {a: f.to_json() for a, f in self.feasibility.items()}} if self.feasibility else {}),
        }

    def save(self, out: Path) -> list[Path]:
        """NAME.npy + NAME_std.npy per trajectory (and NAME_t.npy, its samples' times in seconds, from a
        timed model); object.png (16-bit mm), object.npy, object_std.npy; query.json."""
        output_dir(out)
        written = []
        for c, r in self.outputs.items():
            write_npy(out / f"{c}.npy", r.mean)
            write_npy(out / f"{c}_std.npy", r.std)
            written += [out / f"{c}.npy", out / f"{c}_std.npy"]
            if r.times is not None:
                write_npy(out / f"{c}_t.npy", r.times)
                written.append(out / f"{c}_t.npy")
            for k, m in enumerate(r.mode_means):  # the alternatives, most probable first
                write_npy(out / f"{c}_mode{k}.npy", m)
                written.append(out / f"{c}_mode{k}.npy")
            if c == "object":
                write_image_png(out / "object.png", r.mean)
                written.append(out / "object.png")
        atomic_write_text(out / "query.json", json.dumps(self.summary(), indent=1))
        return written + [out / "query.json"]


class Predictor:
    """Any model kind: ours (with its std, ambiguity flag and modes) or a baseline (the concatenation
    model, or nearest-neighbour retrieval, whose std is zero and which has no flag)."""

    def __init__(self, record: RunRecord, model: torch.nn.Module, path: Path):
        """`model`: the record's model with its weights (affcli.ensemble.loaded_model), or the
        EnsembleModel of an ensemble folder (`path`), whose record is its first member's with the
        ensemble's own thresholds and calibration (affcli/ensemble.py)."""
        rec = record
        self.channels, self.norm = rec.channels, rec.norm
        self.ensemble = isinstance(model, EnsembleModel)
        self.kind = rec.model_kind
        self.model = model
        self.path = Path(path)
        self.record = rec
        self.thresholds: dict[str, float] = dict(rec.ambiguity)
        # the std map per channel fitted on the validation rows (the identity where the run has none):
        # the std a query returns is the recalibrated one; the ambiguity flag reads the raw one
        self.std_maps = {c: StdMap.from_json(v) for c, v in rec.calibration.items()}
        self.names = self.channels.names
        self.agent_cols = agent_columns(self.names)
        # trained on a store with real durations: every trajectory it generates comes with one
        # (an ensemble's kind is its members': timed members make a timed ensemble)
        self.timed = self.channels.timed and self.kind == BLENDED

    # -- validation -----------------------------------------------------------------------------------
    def _check_given(self, given: dict) -> dict:
        if not given:
            raise InputError("give at least one channel to condition on (object, effect or an agent)")
        out = {}
        for name, value in given.items():
            if name not in self.names:
                raise InputError(f"unknown channel {name!r}; this model has {self.names}")
            if name == "object":
                img = np.asarray(value, np.float32)
                if img.shape != tuple(self.channels.image_size):
                    raise InputError(f"object image has shape {img.shape}, the model expects {tuple(self.channels.image_size)} "
                                     "(render it at the dataset's image_size, or bring a camera image to it with "
                                     "--object-crop/--object-resize: docs/datasets-import.md)")
                check_finite("object image", img)
                out[name] = img
            else:
                out[name] = as_observation(name, value, self.channels.traj[name])
        return out

    def _want(self, want) -> list[str]:
        if want is None or want == "all" or (isinstance(want, (list, tuple)) and "all" in want):
            return list(self.names)
        want = [want] if isinstance(want, str) else list(want)
        unknown = [w for w in want if w not in self.names]
        if unknown:
            raise InputError(f"unknown wanted channel(s) {unknown}; choose from {self.names + ['all']}")
        if not want:
            raise InputError("want at least one channel")
        return list(dict.fromkeys(want))

    def _weights(self, given: list[str], weights: dict | None) -> np.ndarray:
        mask = np.array([n in given for n in self.names])
        if weights is None:
            return blend_weights(mask[None], self.agent_cols)[0]
        w = np.zeros(len(self.names), np.float32)
        for k, v in weights.items():
            if k not in given:
                raise InputError(f"weight for {k!r}, which is not a given channel (given: {given})")
            if not np.isfinite(v) or v < 0:
                raise InputError(f"weight {k}={v} must be a finite number ≥ 0")
            w[self.names.index(k)] = v
        if w.sum() <= 0:
            raise InputError("the blending weights must have a positive sum")
        return w / w.sum()

    # -- prediction -----------------------------------------------------------------------------------
    def predict(self, given: dict, want=None, weights: dict | None = None, T: int | None = None) -> Prediction:
        return self.predict_many([given], want, weights, T)[0]

    @torch.inference_mode()
    def predict_many(self, givens: list[dict], want=None, weights: dict | None = None, T: int | None = None) -> list[Prediction]:
        """Many queries in one batched forward pass (they may give different channels). T: time
        points of the generated trajectories (default: the dataset's own grid)."""
        if not givens:
            return []
        T = self.channels.T if T is None else T
        if not 1 <= int(T) <= MAX_T:
            raise InputError(f"T must be in 1..{MAX_T}, got {T}")
        want = self._want(want)
        checked = [self._check_given(g) for g in givens]
        B, H, W = len(checked), *self.channels.image_size
        w = np.stack([self._weights(list(g), weights) for g in checked])  # (B, C)
        image = torch.zeros(B, 1, H, W)
        obs_t, obs_y, obs_mask = {}, {}, {}
        for name, dim in self.channels.traj.items():
            n = max((len(g[name][0]) for g in checked if name in g), default=1)
            t, y, m = np.zeros((B, n, 1), np.float32), np.zeros((B, n, dim), np.float32), np.zeros((B, n), np.float32)
            for b, g in enumerate(checked):
                if name in g:
                    k = len(g[name][0])
                    t[b, :k, 0], y[b, :k], m[b, :k] = g[name][0], self.norm.norm(name, g[name][1]), 1.0
            obs_t[name], obs_y[name], obs_mask[name] = torch.from_numpy(t), torch.from_numpy(y), torch.from_numpy(m)
        for b, g in enumerate(checked):
            if "object" in g:
                image[b, 0] = torch.from_numpy(self.norm.norm("object", g["object"][..., None])[..., 0])
        grid = torch.linspace(0.0, 1.0, int(T)).view(1, -1, 1).expand(B, -1, -1) if T > 1 else torch.ones(B, 1, 1)
        if self.kind == BLENDED and not self.ensemble:
            latent = self.model.encode(image, obs_t, obs_y, obs_mask, torch.from_numpy(w))
            modes = self.model.decode_modes(latent, {c: grid for c in self.channels.traj}, want)
            pred = {c: m.point() for c, m in modes.items()}
            durations = self.model.decode_durations(latent, want)  # {} for a fixed-length model
        else:  # a baseline or an ensemble reads the same inputs as a batch (targets: the grid; no target values)
            targets = {c: torch.zeros(B, grid.shape[1], d) for c, d in self.channels.traj.items()}
            batch = Batch(image, obs_t, obs_y, obs_mask, {c: grid for c in self.channels.traj}, targets,
                          torch.ones(B, len(self.names)), torch.from_numpy(w))
            pred, durations = self.model.predict_with_durations(batch, want) if self.ensemble else (self.model.predict(batch, want), {})
            modes = {}
        results = []
        for b, g in enumerate(checked):
            outputs = {}
            for c in want:
                mean, std = (x[b].numpy() for x in pred[c])
                if c == "object":
                    mean, std = mean[0][..., None], std[0][..., None]  # (H, W, 1) for the scalar stats
                std_norm = float(std.mean())
                std = self.std_maps.get(c, IDENTITY).apply(std)
                mean, std = self.norm.denorm(c, mean), self.norm.denorm_std(c, std)
                if c == "object":
                    mean, std = mean[..., 0], std[..., 0]
                res = ChannelResult(mean, std, float(std.mean()), std_norm, self.thresholds.get(c), c in self.std_maps)
                if c in durations:
                    res.duration, res.duration_std = self.duration(c, *(float(x[b]) for x in durations[c]))
                if c in modes and modes[c].mean.shape[1] > 1:
                    gate = modes[c].weight[b].numpy()
                    order = np.argsort(-gate, kind="stable")
                    alt = modes[c].mean[b].numpy()[order]  # (K, n, d) or (K, 1, H, W)
                    res.mode_weights = gate[order]
                    res.mode_means = (self.norm.denorm(c, alt.transpose(0, 2, 3, 1))[..., 0] if c == "object"
                                      else self.norm.denorm(c, alt))
                outputs[c] = res
            weights_used = {n: float(w[b, i]) for i, n in enumerate(self.names) if w[b, i] > 0}
            results.append(Prediction(list(g), weights_used, outputs, str(self.path)))
        return results


    def duration(self, channel: str, mean: float, std: float) -> tuple[float, float]:
        """A duration head's normalised log-duration (mean, std) -> (seconds, std in seconds)."""
        seconds = float(self.norm.seconds(channel, np.array([mean]))[0])
        sigma = float(self.norm.denorm_std(duration_key(channel), np.array([std]))[0])
        return seconds, seconds * sigma

    def feasibility_many(self, givens: list[dict], agent: str, actions: list[np.ndarray] | None = None,
                         thresholds: dict[str, float] | None = None, weights: dict | None = None) -> list[Feasibility]:
        """For each query (which gives the object image): can `agent` cause the effect it asks for?
        Its action (`actions`, default: generated from the query) goes back into the model with the
        object image, and the effect predicted for it is compared with the query's effect; beyond the
        checkpoint's threshold (`thresholds` overrides them), it cannot. In one batched pass each.
        `weights`: the query's blending weights (None: equal), for reading the requested effect as the
        action was generated; the forward pass gives other channels and blends them equally."""
        thresholds = dict(self.record.feasibility) if thresholds is None else thresholds
        if any("object" not in g for g in givens):
            raise InputError("the feasibility check needs the object image among the given channels")
        first = self.predict_many(givens, want=["effect"] if actions is not None else ["effect", agent], weights=weights)
        requested = [p["effect"].mean for p in first]
        if actions is None:
            actions = [p[agent].mean for p in first]
        forward = self.predict_many([{"object": g["object"], agent: a} for g, a in zip(givens, actions)], want=["effect"])
        out = []
        for req, fwd in zip(requested, forward):
            d = float(np.sqrt(np.mean((self.norm.norm("effect", fwd["effect"].mean) - self.norm.norm("effect", req)) ** 2)))
            out.append(Feasibility(agent, d, thresholds.get(agent)))
        return out


def load(path: str | Path | None = None, root: Path = Path("checkpoints")) -> Predictor:
    """A predictor from a checkpoint, run or ensemble folder; None = the newest run under `root`."""
    if is_ensemble(path):
        ens = load_ensemble(Path(path))
        return Predictor(ens.record, ens.model(), ens.path)
    ck = checkpoint.load(Path(path) if path is not None else checkpoint.newest_run(root))
    return Predictor(ck.record, loaded_model(ck), ck.path)


def given_from_files(p: Predictor, object_path: Path | None, effect_path: Path | None, agent_paths: dict[str, Path],
                     object_method: DepthMethod | None = None) -> dict:
    """Read the CLI's input files into a `given` dict (each checked against the model's channels).
    object_method: the object file is a camera's depth image, brought to the model's size by it
    (data/depth_image.py); None: it already is the model's input, taken as it is."""
    from affcli.io import read_image, read_trajectory

    given: dict = {}
    if object_path is not None and object_method is not None:
        image = read_image(object_path, object_method.scale)  # (h0, w0) m, 0 = no reading
        try:
            given["object"] = prepare(image, tuple(p.channels.image_size), object_method)
        except InputError as err:
            raise InputError(f"{object_path}: {err}") from None
    elif object_path is not None:
        given["object"] = read_image(object_path)
    if effect_path is not None:
        given["effect"] = read_trajectory(effect_path, p.channels.effect_dim)
    for agent, path in agent_paths.items():
        if agent not in p.channels.traj or agent == "effect":
            raise InputError(f"unknown agent {agent!r}; this model's agents are {[a for a, _ in p.channels.agents]}")
        given[agent] = read_trajectory(path, p.channels.traj[agent])
    return given
