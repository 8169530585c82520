"""The run record: everything a training run is, typed and versioned, and the only reader and
writer of a checkpoint's meta.json content (docs/architecture.md, "The run record").

A run is fully described by its record — model kind and configs, the channel layout, the
normalisation, where its data comes from (each data source with its rows, mixing weight and manifest
hash), the evaluation sets, the step and RNG state of its latest checkpoint, the ambiguity
thresholds — so that resuming rebuilds the same sampler and continues the same random stream, and
`affcli eval` / `affcli query` rebuild the same model from a checkpoint alone.

meta.json = the checkpoint container's keys (`format`, `format_version`, `saved`, `optim_structure`:
how the optimizer tensors in optim.safetensors nest) + the record's keys. `write_meta`/`read_meta`
are the only code that touches the file. Schema versions: 1 is the layout checkpoints have had since
the first release (written without a `schema_version` key); this module writes `schema_version: 1`
and refuses a higher one.
"""

from __future__ import annotations

import copy
import json
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from affcli.data.normalize import Normalizer
from affcli.data.sources import DataSource
from affcli.errors import InputError
from affcli.model.baseline import BaselineConfig
from affcli.model.config import Channels, ModelConfig, TrainConfig, from_dict, to_json
from affcli.model.kinds import BLENDED, TRAINABLE, check_kind
from affcli.model.kinds import label as kind_label

SCHEMA_VERSION = 1
FORMAT = "affcli-checkpoint"  # the container: meta.json + model.safetensors (+ optim.safetensors)
FORMAT_VERSION = 1
CONTAINER_KEYS = ("format", "format_version", "saved", "optim_structure")


RECORD_KEYS = {"schema_version", "model_kind", "model", "train", "channels", "norm", "scenario", "dataset",
               "sources", "eval_sets", "objects", "outcomes", "step", "parent", "baseline", "knn_size", "rng",
               "ambiguity", "demo", "replay_ratio", "val_score", "calibration", "feasibility", "world_size",
               "rank_rngs", "train_only"}

# train settings added after runs were first recorded, at the value that reproduces such a run (a
# record without them was trained without validation, final-point observations, or images of
# other rollouts; resumed, it must go on as it began; settings added at their default need no entry)
LEGACY_TRAIN = {"final_obs_prob": 0.0, "val_every": 0, "image_of_object": False, "select": "error", "ema": 0.0,
                "image_targets": 0, "share_images": False, "query_share": 0.0, "warmup_steps": 0, "lr_decay": "constant",
                "lr_final": 0.1}
# a record written before the scenario's defaults (ModelConfig.for_scenario) trained without the loss
LEGACY_MODEL = {"velocity_loss": 0.0}


@dataclass
class RunRecord:
    model_kind: str  # affcli/model/kinds.py: BLENDED or a baseline
    model: ModelConfig
    train: TrainConfig
    channels: Channels
    norm: Normalizer
    scenario: str
    dataset: DataSource  # the dataset the run was started on (resume checks it)
    sources: list[DataSource]  # training data, each with rows and weight
    eval_sets: dict[str, DataSource]  # name -> held-out or training rows, evaluated during training
    objects: list[str]  # object names of the dataset, in manifest order
    outcomes: list[str]
    step: int = 0
    parent: dict | None = None  # transfer: {"path": parent checkpoint, "step": its step}
    baseline: BaselineConfig | None = None  # baseline-concat's options
    knn_size: int | None = None  # knn: rollouts in the index (sizes its buffers when loading)
    rng: dict | None = None  # numpy bit-generator state at `step`
    ambiguity: dict[str, float] = field(default_factory=dict)  # channel -> std threshold (normalised)
    demo: DataSource | None = None  # transfer: the new demonstration
    replay_ratio: float | None = None  # transfer: share of each batch replayed from old data
    val_score: float | None = None  # Evaluator.selection_score of these weights (runs with validation rows)
    # channel -> the map of its predicted std fitted on the validation rows ({factor, power, ref}:
    # evaluation/calibration.StdMap); empty: not recalibrated (no validation rows, no std, an older run)
    calibration: dict[str, dict[str, float]] = field(default_factory=dict)
    # agent -> the forward model's error quantile beyond which an effect is one it cannot cause
    # (evaluation/evaluator.py:feasibility_thresholds); empty for an older run
    feasibility: dict[str, float] = field(default_factory=dict)
    # data-parallel runs (affcli/distributed.py): the processes that train it (each draws its share
    # of a batch from its own generator, so a resumed run needs as many) and the generator states of
    # ranks 1.. at `step` (rank 0's is `rng`)
    world_size: int = 1
    rank_rngs: list[dict] | None = None
    # transfer --new-agent with the shared space frozen: the channels whose encoder, decoder (and
    # duration head) train; every other weight stays the parent's. None: every weight trains
    train_only: list[str] | None = None

    # -- views ---------------------------------------------------------------------------------------
    @property
    def label(self) -> str:
        """Short name of the model: blended-cnmp, concat-nll-time, knn ..."""
        return kind_label(self.model_kind, self.baseline)

    @property
    def trainable(self) -> bool:
        return self.model_kind in TRAINABLE

    @property
    def has_latent(self) -> bool:
        return self.model_kind == BLENDED

    def copy(self, **changes) -> RunRecord:
        return replace(copy.deepcopy(self), **changes)

    # -- JSON ----------------------------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION, "model_kind": self.model_kind, "model": to_json(self.model),
            "train": to_json(self.train), "channels": self.channels.to_json(), "norm": self.norm.to_json(),
            "scenario": self.scenario, "dataset": self.dataset.to_json(),
            "sources": [s.to_json() for s in self.sources],
            "eval_sets": {k: v.to_json() for k, v in self.eval_sets.items()},
            "objects": list(self.objects), "outcomes": list(self.outcomes), "parent": self.parent, "step": self.step,
        }
        if self.baseline is not None:
            out["baseline"] = to_json(self.baseline)
        if self.world_size > 1:  # a single-process record keeps the keys it has always had
            out["world_size"] = self.world_size
        for key in ("knn_size", "rng", "replay_ratio", "val_score", "rank_rngs", "train_only"):
            if getattr(self, key) is not None:
                out[key] = getattr(self, key)
        if self.ambiguity:
            out["ambiguity"] = dict(self.ambiguity)
        if self.calibration:
            out["calibration"] = dict(self.calibration)
        if self.feasibility:
            out["feasibility"] = dict(self.feasibility)
        if self.demo is not None:
            out["demo"] = self.demo.to_json()
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any], where: str = "run") -> RunRecord:
        """A record from meta.json content; InputError naming `where` if it is not a valid record."""
        if not isinstance(obj, dict):
            raise InputError(f"{where}: meta.json is not a JSON object")
        unknown = sorted(set(obj) - RECORD_KEYS)
        if unknown:
            raise InputError(f"{where}: meta.json has keys this affcli does not know: {unknown}")
        version = obj.get("schema_version", 1)
        if not isinstance(version, int) or isinstance(version, bool) or version > SCHEMA_VERSION or version < 1:
            raise InputError(f"{where}: run record schema version {version!r} is not supported "
                             f"(this affcli reads versions up to {SCHEMA_VERSION}); upgrade affcli")
        try:
            kind = check_kind(str(obj.get("model_kind", BLENDED)))
            baseline = BaselineConfig(**obj["baseline"]).validate() if "baseline" in obj else None
            step = obj.get("step", 0)
            if not isinstance(step, int) or isinstance(step, bool) or step < 0:
                raise ValueError(f"step must be a non-negative integer, got {step!r}")
            world_size = obj.get("world_size", 1)
            if not isinstance(world_size, int) or isinstance(world_size, bool) or world_size < 1:
                raise ValueError(f"world_size must be a positive integer, got {world_size!r}")
            eval_sets = obj["eval_sets"]
            if not isinstance(eval_sets, dict):
                raise ValueError("eval_sets must be an object")
            record = cls(
                model_kind=kind,
                model=from_dict(ModelConfig, {**LEGACY_MODEL, **obj["model"]}, f"{where}: model config").validate(),
                train=from_dict(TrainConfig, {**LEGACY_TRAIN, **obj["train"]}, f"{where}: train config").validate(),
                channels=Channels.from_json(obj["channels"]),
                norm=Normalizer.from_json(obj["norm"]),
                scenario=str(obj["scenario"]),
                dataset=DataSource.from_json(obj["dataset"]),
                sources=[DataSource.from_json(s) for s in obj["sources"]],
                eval_sets={str(k): DataSource.from_json(v) for k, v in eval_sets.items()},
                objects=[str(o) for o in obj.get("objects", [])],
                outcomes=[str(o) for o in obj.get("outcomes", [])],
                step=step,
                parent=obj.get("parent"),
                baseline=baseline,
                knn_size=None if obj.get("knn_size") is None else int(obj["knn_size"]),
                rng=obj.get("rng"),
                ambiguity={str(k): float(v) for k, v in obj.get("ambiguity", {}).items()},
                demo=DataSource.from_json(obj["demo"]) if obj.get("demo") else None,
                replay_ratio=None if obj.get("replay_ratio") is None else float(obj["replay_ratio"]),
                val_score=None if obj.get("val_score") is None else float(obj["val_score"]),
                calibration={str(k): {str(kk): float(vv) for kk, vv in v.items()} for k, v in obj.get("calibration", {}).items()},
                feasibility={str(k): float(v) for k, v in obj.get("feasibility", {}).items()},
                world_size=world_size,
                rank_rngs=None if obj.get("rank_rngs") is None else [dict(r) for r in obj["rank_rngs"]],
                train_only=None if obj.get("train_only") is None else [str(c) for c in obj["train_only"]],
            )
        except InputError:
            raise
        except (KeyError, TypeError, ValueError, AttributeError) as err:
            raise InputError(f"{where}: meta.json is not a valid run record ({type(err).__name__}: {err})") from None
        if not record.sources or any(s.rows is None or s.weight is None for s in record.sources):
            raise InputError(f"{where}: meta.json is not a valid run record (every training source needs rows and a weight)")
        if any(s.rows is None for s in record.eval_sets.values()):
            raise InputError(f"{where}: meta.json is not a valid run record (every evaluation set needs rows)")
        return record

    def same_dataset(self, path: str | Path) -> bool:
        return Path(path).resolve() == Path(self.dataset.path).resolve()


def write_meta(folder: Path, record: RunRecord, optim_structure: dict | None = None) -> None:
    """meta.json of a checkpoint folder being written (fsynced; the folder is renamed into place later)."""
    meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "saved": time.strftime("%Y-%m-%dT%H:%M:%S"),
            **record.to_json()}
    if optim_structure is not None:
        meta["optim_structure"] = optim_structure
    path = Path(folder) / "meta.json"
    with open(path, "w") as f:
        f.write(json.dumps(meta, indent=1, sort_keys=True))
        f.flush()
        os.fsync(f.fileno())


def read_meta(folder: Path) -> tuple[RunRecord, dict | None]:
    """(the record, the optimizer structure or None) of a checkpoint folder; InputError naming the
    folder if meta.json is unreadable, not an affcli checkpoint, of another version or malformed."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / "meta.json").read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"checkpoint {folder}: meta.json is unreadable ({err})") from None
    where = f"checkpoint {folder}"
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise InputError(f"{where}: meta.json is not an affcli checkpoint")
    if meta.get("format_version") != FORMAT_VERSION:
        raise InputError(f"{where}: format version {meta.get('format_version')} is not {FORMAT_VERSION}")
    structure = meta.get("optim_structure")
    record = RunRecord.from_json({k: v for k, v in meta.items() if k not in CONTAINER_KEYS}, where)
    return record, structure if isinstance(structure, dict) else None
