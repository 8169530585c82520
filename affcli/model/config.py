"""Configurations of the blended multi-channel CNMP and of its training, as validated dataclasses.

The channel layout (`Channels`) comes from a dataset's manifest; ModelConfig and TrainConfig are the
user's choices (a TOML file with [model] and [train] tables, or command-line flags).
"""

from __future__ import annotations

import tomllib
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path

from affcli.errors import ConfigError


@dataclass(frozen=True)
class Channels:
    """What the model reads and writes: the object image, the effect and one trajectory per agent."""

    image_size: tuple[int, int]  # (H, W) of the object depth image
    effect_dim: int  # d of the effect trajectory (3 for force or displacement)
    agents: tuple[tuple[str, int], ...]  # ((agent name, dof), ...) in the manifest's order
    T: int  # time points per trajectory in the dataset (uniform on t in [0, 1])
    effect_units: str = ""
    # which recording of the action the joint channels are: "commanded" (the controller's targets, the
    # paper's action) or "measured" (stores collected before the choice existed hold measured joints)
    action_channel: str = "measured"
    # the store records each rollout's real duration (its `duration` array): the model then also
    # predicts every generated trajectory's duration (cnmp.DurationHead); stores without it are
    # fixed-length, on normalised time only, as before
    timed: bool = False

    @property
    def names(self) -> list[str]:
        """Channel order used in every tensor with a channel axis: object, effect, agents..."""
        return ["object", "effect", *(a for a, _ in self.agents)]

    @property
    def traj(self) -> dict[str, int]:
        """Trajectory channels and their dims."""
        return {"effect": self.effect_dim, **dict(self.agents)}

    @classmethod
    def from_manifest(cls, m: dict) -> Channels:
        return cls(tuple(m["image_size"]), int(m["effect"]["dim"]),
                   tuple((a, int(e["dof"])) for a, e in m["agents"].items()), int(m["T"]),
                   m["effect"].get("units", ""), m.get("action_channel", "measured"), "duration" in m.get("arrays", {}))

    def to_json(self) -> dict:
        return {"image_size": list(self.image_size), "effect_dim": self.effect_dim,
                "agents": [list(a) for a in self.agents], "T": self.T, "effect_units": self.effect_units,
                "action_channel": self.action_channel, **({"timed": True} if self.timed else {})}

    @classmethod
    def from_json(cls, obj: dict) -> Channels:
        return cls(tuple(obj["image_size"]), int(obj["effect_dim"]), tuple((a, int(d)) for a, d in obj["agents"]),
                   int(obj["T"]), obj.get("effect_units", ""), obj.get("action_channel", "measured"),
                   bool(obj.get("timed", False)))


@dataclass
class ModelConfig:
    latent: int = 128  # size of every channel's latent and of the blended L^F
    # width of the trajectory encoder/decoder MLPs; None (the default): the scenario's own
    # (SCENARIO_MODEL_DEFAULTS), else 128, resolved when a run starts like velocity_loss below
    hidden: int | None = None
    layers: int = 3  # linear layers per trajectory encoder and decoder
    conv_channels: tuple[int, int, int] = (16, 32, 64)  # image encoder/decoder feature maps (3 stride-2 stages)
    std_floor: float = 0.01  # added to softplus(raw std), in normalised units: keeps the NLL finite
    time_frequencies: int = 6  # Fourier features of t for the trajectory MLPs (0 = the raw t only)
    beta_nll: float = 0.5  # weight each point's NLL by std^(2 beta) (0 = plain NLL; see cnmp.gaussian_nll)
    modes: int = 1  # alternatives per decoded channel, with a gate (1 = one Gaussian; cnmp.Modes)
    # weight of a loss on the agents' speed (cnmp.velocity_loss): the change of the predicted mean
    # between neighbouring grid points against the recorded one, as a squared error relative to the
    # batch's recorded changes. A point-wise NLL barely sees a strike's stroke, whose speed decides
    # how far the object rolls; this term is all stroke. Training then draws its target points in
    # neighbouring pairs (Sampler.draw). 0 = off: the random stream and the loss of the runs before it.
    # None (the default) = the scenario's own default, SCENARIO_MODEL_DEFAULTS, resolved when a run
    # starts (for_scenario) and stored resolved in its record
    velocity_loss: float | None = None

    def validate(self, channels: Channels | None = None) -> ModelConfig:
        for name in ("latent", "hidden", "layers"):
            if getattr(self, name) is not None and int(getattr(self, name)) < 1:
                raise ConfigError(f"model.{name} must be ≥ 1, got {getattr(self, name)}")
        if len(self.conv_channels) != 3 or min(self.conv_channels) < 1:
            raise ConfigError(f"model.conv_channels must be three positive ints, got {self.conv_channels}")
        if not 0 <= self.time_frequencies <= 12:
            raise ConfigError(f"model.time_frequencies must be in 0..12, got {self.time_frequencies}")
        if not 1 <= self.modes <= 8:
            raise ConfigError(f"model.modes must be in 1..8, got {self.modes}")
        if not 0 <= self.beta_nll <= 1:
            raise ConfigError(f"model.beta_nll must be in [0, 1], got {self.beta_nll}")
        if self.velocity_loss is not None and not 0 <= self.velocity_loss <= 100:
            raise ConfigError(f"model.velocity_loss must be in [0, 100], got {self.velocity_loss}")
        if not 0 < self.std_floor < 1:
            raise ConfigError(f"model.std_floor must be in (0, 1), got {self.std_floor}")
        if channels is not None and any(s % 8 for s in channels.image_size):
            raise ConfigError(f"image size {channels.image_size} must be divisible by 8 (three stride-2 stages)")
        self.conv_channels = tuple(int(c) for c in self.conv_channels)
        return self

    def for_scenario(self, scenario: str, blended: bool = True) -> ModelConfig:
        """A copy with every setting left at None resolved: the scenario's default where it has one
        (for the blended CNMP only: the baselines are the published recipes, and have no such loss),
        else the general one (BASE_MODEL_DEFAULTS)."""
        own = {**BASE_MODEL_DEFAULTS, **(SCENARIO_MODEL_DEFAULTS.get(scenario, {}) if blended else {})}
        return replace(self, **{f.name: own[f.name] for f in fields(self) if getattr(self, f.name) is None})


# model settings whose default depends on the scenario (ModelConfig fields left at None), and their
# value everywhere else. move: a strike's outcome is its stroke's speed, which the point-wise NLL
# barely sees; with velocity_loss 1.0 the move report's imitation rose from 71.7 to 76.3 % and its
# strikes from 46 to 59 % (3 seeds), the generation errors within 2 % (docs/model.md, "A loss on the
# actions' speed"). The other scenarios' outcomes do not hinge on a few fast samples, and on roll it
# cost the effect 6 % on average (3 seeds). hidden 256 on move: with 128 the decoder rounded the
# strike's stroke off (4-10 of 100 samples: 2 samples wider, its peak speed 7 % low on the lying
# cylinder) even on training rollouts; twice as wide, the stroke's width and peak are the recorded
# ones (docs/model.md, "A wider trajectory MLP on move")
BASE_MODEL_DEFAULTS: dict[str, float | int] = {"velocity_loss": 0.0, "hidden": 128}
SCENARIO_MODEL_DEFAULTS: dict[str, dict[str, float | int]] = {"move": {"velocity_loss": 1.0, "hidden": 256}}


@dataclass
class TrainConfig:
    steps: int = 4000  # optimiser steps in total (a resumed run continues up to this)
    batch_size: int = 64  # affordance tuples per step
    # Adam learning rate (the CNMP papers use 1e-4 with batch 1; we batch 64) and its schedule
    # (lr_at): a linear warm-up from 0 over warmup_steps, then constant ("constant") or a half cosine
    # down to lr * lr_final at the last step ("cosine"). A function of the step alone, so a resumed
    # run continues it bit for bit. None (the default): the scenario's own, SCENARIO_TRAIN_DEFAULTS
    # (1e-3 constant; move 2e-3, 200 warm-up steps, cosine to 0.05x: docs/model.md, "A decaying
    # learning rate on move")
    lr: float | None = None
    warmup_steps: int | None = None
    lr_decay: str | None = None
    lr_final: float | None = None
    # an exponential moving average of the weights over the optimiser steps (avg <- ema * avg +
    # (1 - ema) * weights after each step; 0 = off): evaluations, `best`, the candidates and every
    # checkpoint's model.safetensors are the average, while training goes on from the weights
    # themselves (a checkpoint keeps them in training.safetensors for resuming). None (the
    # default): the scenario's own, SCENARIO_TRAIN_DEFAULTS
    ema: float | None = None
    max_obs: int = 10  # observations per trajectory channel: uniform in 1..max_obs per sample
    n_targets: int = 25  # target time points per trajectory channel per sample
    # the share of those target points drawn in proportion to the trajectory's speed instead of
    # uniformly (Sampler.draw): a strike's stroke is 4-10 of move's 100 samples and decides how far
    # the object rolls, so uniform targets rarely land on it (0 = all uniform, the random stream of
    # the runs before it)
    speed_targets: float = 0.0
    # which channels speed_targets applies to: "all" trajectory channels, or the agents' "actions" only
    speed_targets_on: str = "all"
    keep_prob: float = 0.5  # channel dropping: each present channel is kept with this probability
    # (a sample that would keep none keeps one at random), so every non-empty subset is seen
    # query forms used at run time: with this probability a trajectory channel is observed at its
    # final point (t = 1) only, as imitation gives the effect (the final displacement) and as a user
    # who knows only an outcome does; uniform random points almost never include t = 1 alone
    final_obs_prob: float = 0.25
    # the query form a command actually makes, trained on as such: with this probability a sample
    # is given exactly the channels query_given (those it has), at the query's equal weights, each
    # trajectory channel among them observed at its final point (t = 1) only, and is asked for the
    # rest. Imitation's query is the object image + the final displacement; random channel dropping
    # and random blend weights give it in about 1 sample of 30, at unequal weights (0 = off, the
    # random stream of the runs before it). None (the default): the scenario's own,
    # SCENARIO_TRAIN_DEFAULTS (move: 0.5; docs/model.md, "Training on the imitation query")
    query_share: float | None = None
    query_given: tuple[str, ...] = ("object", "effect")
    # validation: every val_every-th training rollout of a group (Rollouts.val_mask) is kept out of
    # training; the run's `best` checkpoint is the one with the lowest validation error (0 = none)
    val_every: int = 10
    # or whole training objects (names or families) kept out as the validation rows instead: the
    # checkpoint, the std map and the other choices made on them are then made for objects the model
    # has not seen, as the held-out objects are (the carve above judges seen objects' other rollouts)
    val_objects: tuple[str, ...] = ()
    # the object image of a training sample comes from a random rollout of the same object, not from
    # the rollout that gives the effect: its start-pose noise must not name the rollout (Sampler.draw)
    image_of_object: bool = True
    # with image_of_object: which image the decoded image is scored against. "shown": the image the
    # sample shows (the random rollout's), so the decoder can only learn the object's image averaged
    # over its rollouts' start poses. "anchor": the image of the rollout that gives the effect, as the
    # evaluation scores it; where an agent's action comes from that rollout (move's single-rollout
    # tuples) the action says where the object stood, and the decoder can learn it; but the latent is
    # then asked for a pose that the effect and another rollout's image cannot tell (docs/model.md).
    # "action": for a sample given an agent's action, the image of that action's rollout; the shown
    # image for the others. The encoder still sees the other rollout's image only, so the image names
    # no rollout
    image_target: str = "shown"
    # with image_of_object: the samples of one object in a batch share one random image of it, so
    # the image encoder runs once per object instead of once per distinct image (docs/performance.md;
    # None: the scenario's default, as with image_targets)
    share_images: bool | None = None
    # samples per batch whose object image is a loss target (0 = all). The image decoder is about a
    # third of a step at batch 64; 16, with share_images, makes a step 2.3x faster but left the
    # held-out image error higher in 3 of 4 runs on insert and grasp (docs/performance.md,
    # "Training"): off there; on for move (SCENARIO_TRAIN_DEFAULTS). None: the scenario's default
    image_targets: int | None = None
    # how the run's `best` checkpoint is chosen: "error", the lowest validation error (val_every /
    # val_objects above); "executed" (move only): of the checkpoints of the run's last quarter (one
    # per evaluation), the one whose actions for the validation rows, executed in simulation, reach
    # the recorded outcome most often (affcli/selection.py; the validation error breaks ties). Either
    # needs validation rows: without them the run's last checkpoint is what it gives. None (the
    # default): the scenario's own, SCENARIO_TRAIN_DEFAULTS, resolved when a run starts
    select: str | None = None
    eval_every: int = 250  # steps between held-out evaluations (progress line + metrics.jsonl)
    checkpoint_every: int = 1000  # steps between checkpoints (one is always written at the end)
    checkpoint_seconds: float = 300.0  # and one after this much wall-clock time since the last (and on Ctrl-C)
    latents_every: int = 100  # steps between dumps of every training tuple's latent (0 = never)
    seed: int = 0
    device: str = "auto"  # auto = cuda when available, else cpu
    threads: int = 0  # torch CPU threads (0 = one per free core, re-measured every 5 s; affcli/threads.py)

    def validate(self) -> TrainConfig:
        for name in ("steps", "batch_size", "max_obs", "n_targets", "eval_every", "checkpoint_every"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"train.{name} must be ≥ 1, got {getattr(self, name)}")
        if self.latents_every < 0 or self.threads < 0 or self.seed < 0 or (self.image_targets or 0) < 0:
            raise ConfigError("train.latents_every, train.threads, train.image_targets and train.seed must be ≥ 0")
        if not self.checkpoint_seconds > 0:
            raise ConfigError(f"train.checkpoint_seconds must be > 0, got {self.checkpoint_seconds}")
        if self.lr is not None and not 0 < self.lr < 1:
            raise ConfigError(f"train.lr must be in (0, 1), got {self.lr}")
        if (self.warmup_steps or 0) < 0 or self.lr_decay not in (None, *LR_DECAYS) or not 0 <= (self.lr_final or 0.0) <= 1:
            raise ConfigError(f"train.warmup_steps must be ≥ 0, train.lr_decay one of {', '.join(LR_DECAYS)} and "
                              f"train.lr_final in [0, 1]; got {self.warmup_steps}, {self.lr_decay!r}, {self.lr_final}")
        if not 0 <= (self.ema or 0.0) < 1:
            raise ConfigError(f"train.ema must be in [0, 1), got {self.ema}")
        if not 0 <= self.final_obs_prob <= 1:
            raise ConfigError(f"train.final_obs_prob must be in [0, 1], got {self.final_obs_prob}")
        if not 0 <= (self.query_share or 0.0) <= 1:
            raise ConfigError(f"train.query_share must be in [0, 1], got {self.query_share}")
        self.query_given = tuple(str(v) for v in self.query_given)
        if self.query_share and not self.query_given:
            raise ConfigError("train.query_given must name at least one channel when train.query_share > 0")
        if not 0 <= self.speed_targets <= 1:
            raise ConfigError(f"train.speed_targets must be in [0, 1], got {self.speed_targets}")
        if self.image_target not in ("shown", "anchor", "action"):
            raise ConfigError(f"train.image_target must be shown, anchor or action, got {self.image_target!r}")
        if self.speed_targets_on not in ("all", "actions"):
            raise ConfigError(f"train.speed_targets_on must be all or actions, got {self.speed_targets_on!r}")
        self.val_objects = tuple(str(v) for v in self.val_objects)
        if self.val_every < 0 or self.val_every == 1:
            raise ConfigError(f"train.val_every must be 0 (no validation) or ≥ 2, got {self.val_every}")
        if self.select not in (None, *SELECTIONS):
            raise ConfigError(f"train.select must be one of {', '.join(SELECTIONS)}, got {self.select!r}")
        if not 0 < self.keep_prob <= 1:
            raise ConfigError(f"train.keep_prob must be in (0, 1], got {self.keep_prob}")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError(f"train.device must be auto, cpu or cuda, got {self.device!r}")
        return self


    def for_scenario(self, scenario: str, blended: bool = True) -> TrainConfig:
        """A copy with every setting left at None resolved, as ModelConfig.for_scenario does."""
        own = {**BASE_TRAIN_DEFAULTS, **(SCENARIO_TRAIN_DEFAULTS.get(scenario, {}) if blended else {})}
        return replace(self, **{f.name: own[f.name] for f in fields(self) if getattr(self, f.name) is None})


LR_DECAYS = ("constant", "cosine")
SELECTIONS = ("error", "executed")
EXECUTED_SELECTION = ("move",)  # the scenarios whose validation rows have an executed query (affcli/imitation)
# move: a strike lands within 3 cm of a 30 cm roll only if its stroke's speed is right to 2-3 %,
# and how often it does swung from 56 % to 84 % between two checkpoints 750 steps apart of one run
# while the validation error barely moved; the executed validation rows ranked the checkpoints of
# two runs as the test demos did (docs/model.md, "Choosing the checkpoint by executing it").
# Baselines keep the error (their published recipe), as with SCENARIO_MODEL_DEFAULTS
# move: the image encoder once per object and a batch's image loss on 16 of its 64 samples
# (share_images, image_targets) take a step from 0.14 to 0.075 s at one thread, for 1-2 points of
# imitation (3 seeds); the weights' moving average (ema 0.995: about the last 200 steps) then took
# the imitation of both demo sets from 88-90 to 91-93 % and its strikes from 77-81 to 84-87 %, and
# made the candidates' executed validation rows steadier (56-60 of 64 instead of 49-60); with the
# full images it gained little (2 seeds), so the sure gain of the three is the time (docs/model.md,
# "Move's training: images once per object, and a moving average of the weights")
# move's learning rate: 2e-3 with 200 warm-up steps and a half cosine to 0.05x over the run lowered
# every generation error of 3 seeds (effect -3 %, xarm7 -2 %, the forward query -12 %) and reached
# within 10 % of the best validation error 750 / 500 / 0 steps sooner, imitation unchanged
# (docs/model.md, "A decaying learning rate on move")
BASE_TRAIN_DEFAULTS: dict[str, str | int | float | bool] = {"select": "error", "ema": 0.0, "image_targets": 0,
                                                            "share_images": False, "query_share": 0.0, "lr": 1e-3,
                                                            "warmup_steps": 0, "lr_decay": "constant", "lr_final": 0.1}
SCENARIO_TRAIN_DEFAULTS: dict[str, dict[str, str | int | float | bool]] = {
    "move": {"select": "executed", "ema": 0.995, "image_targets": 16, "share_images": True, "query_share": 0.5,
             "lr": 2e-3, "warmup_steps": 200, "lr_decay": "cosine", "lr_final": 0.05}}


def lr_at(cfg: TrainConfig, step: int) -> float:
    """The learning rate of optimiser step `step` (0-based) under cfg's schedule."""
    import math

    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    if cfg.lr_decay == "constant":
        return cfg.lr
    span = max(cfg.steps - cfg.warmup_steps, 1)
    frac = min((step - cfg.warmup_steps) / span, 1.0)
    return cfg.lr * (cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + math.cos(math.pi * frac)))


def from_dict(cls, obj: dict, where: str):
    """A dataclass from a dict, refusing unknown keys (a typo must not be silently ignored)."""
    if not isinstance(obj, dict):
        raise ConfigError(f"{where}: expected a table of settings, got {type(obj).__name__}")
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(obj) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown keys {unknown} (known: {sorted(names)})")
    defaults = {f.name: f.default for f in fields(cls)}
    # a setting whose default the scenario sets (None) has its general default's type
    defaults.update({ModelConfig: BASE_MODEL_DEFAULTS, TrainConfig: BASE_TRAIN_DEFAULTS}.get(cls, {}))
    for key, value in obj.items():
        _check_type(where, key, value, defaults[key])
    try:
        return cls(**{k: tuple(v) if isinstance(defaults[k], tuple) else v for k, v in obj.items()})
    except TypeError as err:
        raise ConfigError(f"{where}: {err}") from None


def _check_type(where: str, key: str, value, default) -> None:
    """A setting must have its default's type (an int is fine for a float; a bool is never a number)."""
    import math

    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)
    elif isinstance(default, str):
        ok = isinstance(value, str)
    elif isinstance(default, tuple) and _names(default):  # a list of names (val_objects, query_given)
        ok = isinstance(value, list | tuple) and all(isinstance(v, str) for v in value)
    elif isinstance(default, tuple):
        ok = (isinstance(value, list | tuple) and len(value) == len(default)
              and all(isinstance(v, int) and not isinstance(v, bool) for v in value))
    else:
        ok = True
    if not ok:
        want = ("a list of names" if isinstance(default, tuple) and _names(default) else "a list of %d integers" % len(default) if isinstance(default, tuple)
                else "a finite number" if isinstance(default, float) else "true or false" if isinstance(default, bool)
                else "an integer" if isinstance(default, int) else "a string")
        raise ConfigError(f"{where}: {key} must be {want}, got {value!r}")


def _names(default: tuple) -> bool:
    """Whether a tuple setting is a list of names (empty, or of strings) rather than of integers."""
    return all(isinstance(v, str) for v in default)


def load_config_file(path: Path | None) -> tuple[ModelConfig, TrainConfig]:
    """[model] and [train] tables of a TOML file (defaults for what it leaves out)."""
    if path is None:
        return ModelConfig(), TrainConfig()
    try:
        data = tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a folder, not a TOML file") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"config file {path} is not valid TOML: {err}") from None
    unknown = sorted(set(data) - {"model", "train"})
    if unknown:
        raise ConfigError(f"{path}: unknown tables {unknown} (use [model] and [train])")
    return (from_dict(ModelConfig, data.get("model", {}), f"{path} [model]"),
            from_dict(TrainConfig, data.get("train", {}), f"{path} [train]"))


def to_json(cfg) -> dict:
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(cfg).items()}
