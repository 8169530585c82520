"""What `affcli report` makes: the plan (scenario, seeds, baselines, paths, step counts), its checks
before anything runs, and the command line that regenerates it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from affcli.errors import ConfigError, InputError
from affcli.model.baseline import BaselineConfig
from affcli.model.config import load_config_file
from affcli.model.kinds import KNN
from affcli.sim.scenarios import SCENARIOS

CONCAT = tuple(BaselineConfig(loss, time) for time in (False, True) for loss in ("nll", "mse"))
BASELINES = tuple(b.name for b in CONCAT) + (KNN,)


@dataclass
class ReportPlan:
    scenario: str
    seeds: int | tuple[int, ...] = 3  # training seeds of our model: a count (0 .. seeds-1) or the seeds
    baselines: tuple[str, ...] = BASELINES  # trained once each, with seed 0
    out: Path | None = None  # default docs/results/SCENARIO
    runs: Path | None = None  # default checkpoints/report/SCENARIO
    dataset: Path | None = None  # default datasets/SCENARIO.zarr (collected when missing)
    config: Path | None = None  # TOML [model]/[train] for every run
    steps: int | None = None  # training steps of every run (default: the config's)
    transfer_steps: int = 1500  # scenarios with a transfer table (roll): steps of each transfer run
    init_steps: int | None = None  # ... steps of the transfer table's initial runs (default: steps)
    baseline_steps: int | None = None  # steps of the concatenation baselines (default: steps)
    transfer: bool = True  # scenarios with a transfer table (roll): the Table III experiment
    execution: bool = True  # the executed-in-simulation section (every held-out rollout run in PyBullet)
    draws: int = 5
    seed: int = 0  # seed of the collection (when the dataset is missing)
    rollouts_per_object: int | None = None  # collection size override (tiny runs in tests)
    threads: int = 0  # torch threads per run (0 = one per free core, re-measured every 5 s; affcli/threads.py)
    engine: str = "local"  # "ray": the collection and the training runs as Ray tasks (affcli/ray_cluster.py)
    address: str | None = None  # the Ray cluster (None: found or started locally; "auto"; "HOST:PORT")

    def validate(self) -> ReportPlan:
        from affcli.ray_cluster import check_engine

        check_engine(self.engine, self.address)
        if self.scenario not in SCENARIOS:
            raise InputError(f"unknown scenario {self.scenario!r}; choose from {list(SCENARIOS)}")
        if isinstance(self.seeds, int):
            if self.seeds < 1:
                raise ConfigError(f"--seeds must be ≥ 1, got {self.seeds}")
            self.seeds = tuple(range(self.seeds))
        self.seeds = tuple(int(k) for k in self.seeds)
        if not self.seeds or min(self.seeds) < 0 or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"--seeds must be a count or distinct seeds ≥ 0, got {self.seeds}")
        unknown = [b for b in self.baselines if b not in BASELINES]
        if unknown:
            raise ConfigError(f"unknown baseline(s) {unknown}; choose from {list(BASELINES)}")
        self.out = Path(self.out or Path("docs/results") / self.scenario)
        self.runs = Path(self.runs or Path("checkpoints/report") / self.scenario)
        self.dataset = Path(self.dataset or Path("datasets") / f"{self.scenario}.zarr")
        return self

    def check_inputs(self) -> None:
        """Refuse bad paths and files before any collection or training starts."""
        from affcli.data.store import DatasetStore
        from affcli.io import output_dir

        output_dir(self.out, "--out", create=False)
        output_dir(self.runs, "--runs", create=False)
        load_config_file(self.config)
        if self.dataset.exists() or self.dataset.is_symlink():  # a missing one is collected
            held = DatasetStore.open(self.dataset).manifest["scenario"]  # StoreError: foreign or corrupt
            if held != self.scenario:
                raise InputError(f"--dataset {self.dataset} is a {held!r} dataset, not {self.scenario!r}")


def command_line(plan: ReportPlan) -> str:
    """The `affcli report` command that makes this plan (options at their defaults left out)."""
    from affcli.report import scenarios

    default = ReportPlan(plan.scenario).validate()
    seeds = str(len(plan.seeds)) if plan.seeds == tuple(range(len(plan.seeds))) else ",".join(map(str, plan.seeds))
    parts = ["affcli report", plan.scenario, f"--seeds {seeds}"]
    if plan.baselines != default.baselines:
        parts.append("--baselines " + (",".join(plan.baselines) or "none"))
    for flag, value in (("--steps", plan.steps), ("--config", plan.config), ("--draws", plan.draws if plan.draws != default.draws else None),
                        ("--transfer-steps", plan.transfer_steps if plan.transfer_steps != default.transfer_steps else None),
                        ("--init-steps", plan.init_steps), ("--baseline-steps", plan.baseline_steps)):
        if value is not None:
            parts.append(f"{flag} {value}")
    if not plan.transfer and scenarios.get(plan.scenario).has_transfer_table:
        parts.append("--no-transfer")
    if not plan.execution:
        parts.append("--no-execution")
    return " ".join(parts)
