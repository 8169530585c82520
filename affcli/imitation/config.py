"""The settings of one `affcli imitate` command, and the one place their combinations are checked."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from affcli.errors import InputError


DURATION_SOURCES = ("auto", "model", "rest")


@dataclass
class ImitateConfig:
    checkpoint: Path | None = None  # run or checkpoint folder; None: checkpoints/move or the newest move run
    demo: Path | None = None  # a `move --demos` store
    index: int | None = None  # one demo (default 0 when neither index nor all is given)
    all: bool = False  # every demo of the store, scored per object kind
    object_path: Path | None = None  # instead of a demo: a depth image ...
    effect_path: Path | None = None  # ... and effect observations (.npz t/y, .npy, .csv)
    execute: bool | None = None  # None: execute when a demo is given (only a demo has a start state)
    force: bool = False  # execute even an action whose std is flagged ambiguous
    threshold: float = 0.03  # m: success = final error below this
    effect_points: int = 1  # effect observations from a demo: 1 = the final displacement at t = 1
    video: Path | None = None  # mp4 of the demo and the imitation side by side (+ a PNG still)
    video_fps: int = 25  # frames per second of the video (fewer: a smaller file, faster to render)
    out: Path | None = None  # folder for the results (JSON, markdown, arrays, CSV)
    export_rate: float | None = None  # Hz: write the joint trajectory as CSV for a real xArm
    seed: int = 0  # torch's seed (prediction and physics are deterministic; kept for the convention)
    nearest_rollout: Path | None = None  # instead of the model: replay the nearest training rollout of this store (retrieve.py)
    # the playback duration: "model" = the duration the model predicts (a model trained on a store
    # with real durations), "rest" = read off when the generated arm comes to rest
    # (playback_duration), "auto" = model where the checkpoint predicts durations, else rest
    duration: str = "auto"
    # blending weights of the given channels in the model's query ({"object": 0.6, "effect": 0.4});
    # None: equal, as every query (docs/model.md, "Ensembles": a seed ensemble imitates better with
    # more weight on the object)
    weights: dict[str, float] | None = None

    @property
    def executes(self) -> bool:
        """Whether the generated actions are played in simulation (default: with a demo)."""
        return self.demo is not None if self.execute is None else self.execute


def validate(ic: ImitateConfig) -> None:
    """Every check on the arguments alone, before anything slow, so that a typo fails at once: the
    first one that fails is an InputError of one line. (Checks that need the data, an --index within
    the store or an ambiguous action, are made where the data is.)"""
    rate_bad = ic.export_rate is not None and (not math.isfinite(ic.export_rate) or ic.export_rate <= 0)
    checks = [  # (wrong, what to say), in the order they are reported
        ((ic.demo is None) == (ic.object_path is None and ic.effect_path is None), "give either --demo DEMOS.zarr or both --object IMAGE and --effect OBS"),
        (ic.demo is None and (ic.object_path is None or ic.effect_path is None), "without --demo, give both --object IMAGE and --effect OBS (e.g. effect_final.npz from `affcli dataset export`)"),
        (ic.demo is None and bool(ic.execute), "--execute needs a demo from the simulator (--demo): only a demo has a start state to rebuild"),
        (ic.all and ic.index is not None, "give --index I or --all, not both"),
        ((ic.all or ic.index is not None) and ic.demo is None, "--index and --all select demos of a --demo store"),
        (ic.all and ic.video is not None, "--video shows one demo: use --index I instead of --all"),
        (ic.all and ic.export_rate is not None, "--export-rate exports one trajectory: use --index I instead of --all"),
        (ic.video is not None and (ic.demo is None or ic.execute is False), "--video shows a demo and its executed imitation: it needs --demo and execution"),
        (rate_bad, f"--export-rate must be a positive rate in Hz, got {ic.export_rate}"),
        (ic.export_rate is not None and ic.out is None, "--export-rate writes OUT/xarm7_joints.csv: give --out DIR"),
        (not (math.isfinite(ic.threshold) and ic.threshold > 0), f"--threshold must be a positive distance, got {ic.threshold * 100:g} cm"),
        (ic.video_fps < 1, f"--video-fps must be ≥ 1, got {ic.video_fps}"),
        (ic.duration not in DURATION_SOURCES, f"--duration must be one of {', '.join(DURATION_SOURCES)}, got {ic.duration!r}"),
        (ic.effect_points < 1, f"--effect-points must be ≥ 1, got {ic.effect_points}"),
        (ic.video is not None and Path(ic.video).suffix.lower() != ".mp4", f"--video writes an mp4 file: give a path ending in .mp4, got {ic.video}"),
        (ic.nearest_rollout is not None and ic.demo is None, "--nearest-rollout retrieves by a demo's object and final displacement: it needs --demo"),
        (ic.nearest_rollout is not None and ic.checkpoint is not None, "give --checkpoint (the model) or --nearest-rollout (retrieval), not both"),
        (ic.nearest_rollout is not None and ic.weights is not None, "--weights blends the model's query: retrieval (--nearest-rollout) has none"),
        (ic.nearest_rollout is not None and not Path(ic.nearest_rollout).exists(), f"robot store {ic.nearest_rollout} does not exist"),
        (ic.demo is not None and not Path(ic.demo).exists(), f"demo store {ic.demo} does not exist (collect one with `affcli collect move --demos`)"),
    ]
    for wrong, message in checks:
        if wrong:
            raise InputError(message)
