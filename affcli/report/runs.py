"""The report's runs, every step resumable: the dataset (collected when missing), training runs
(a finished one is found, an interrupted one resumes) and evaluations cached next to their run
(keyed by checkpoint step and draws), plus the mean over seeds of the evaluation tables."""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from affcli import checkpoint
from affcli.errors import InputError
from affcli.evaluation.evaluator import EVAL_OBS
from affcli.evaluation.tables import evaluate_target, prepare, write_result
from affcli.io import atomic_write_text
from affcli.model.baseline import BaselineConfig
from affcli.model.config import load_config_file
from affcli.model.kinds import BLENDED, KNN
from affcli.report.plan import ReportPlan
from affcli.selection import select_executed, train_and_select
from affcli.train import TrainRun, new_record


def say(text: str) -> None:
    print(f"affcli report: {text}", file=sys.stderr, flush=True)


def store_complete(path: Path) -> bool:
    """A finished dataset store; a missing or unfinished one is collected (a partial store resumes)."""
    from affcli.data.store import DatasetStore

    try:
        return DatasetStore.open(path).complete
    except Exception:
        return False


def finished(run_dir: Path, steps: int | None = None) -> Path | None:
    """The final checkpoint of a run that reached `steps` (default: its own configured steps); an
    index (knn) is finished once saved. None when the run is missing or unfinished (a run configured
    for fewer steps is unfinished: resumed, it continues to `steps`). A run configured for more steps
    than `steps` is not this run, and it is not the report's to cut short or delete: InputError."""
    try:
        ck = checkpoint.load(run_dir, newest=True)
    except InputError:
        return None
    if ck.record.model_kind == KNN:
        return checkpoint.resolve(run_dir)
    target = ck.record.train.steps if steps is None else steps
    if ck.record.train.steps > target:
        raise InputError(f"{run_dir} holds a run of {ck.record.train.steps} steps, and this report asks for {target}: "
                         "give the report another --runs folder, or remove that run")
    return checkpoint.resolve(run_dir) if ck.step >= target else None  # the run's best checkpoint, when it has one


def ensure_dataset(plan: ReportPlan) -> Path:
    from affcli.collect import CollectConfig, collect

    if store_complete(plan.dataset):
        return plan.dataset
    say(f"collecting {plan.dataset}")
    collect(CollectConfig(plan.scenario, plan.dataset, plan.seed, rollouts_per_object=plan.rollouts_per_object,
                          engine=plan.engine, address=plan.address), progress=False)
    return plan.dataset


def ensure_run(plan: ReportPlan, name: str, kind: str = BLENDED, seed: int = 0,
               baseline: BaselineConfig | None = None, objects: list[str] | None = None, steps: int | None = None) -> Path:
    """Train (or resume, or just find) one run; returns its final checkpoint. A folder holding a run
    of other settings is refused (check_settings)."""
    mcfg, tcfg = _configs(plan, seed, steps)
    check_settings(plan, plan.runs / name, mcfg, tcfg, kind, baseline, objects)
    return _ensure_checked(plan, name, mcfg, tcfg, kind, baseline, objects)


def _ensure_checked(plan: ReportPlan, name: str, mcfg, tcfg, kind: str, baseline: BaselineConfig | None,
                    objects: list[str] | None) -> Path:
    """ensure_run after its settings check."""
    out = plan.runs / name
    done = finished(out, tcfg.steps)  # a run of fewer steps (an earlier, shorter report) resumes to them
    if done is not None:
        if select_executed(out) is not None:  # stopped after training, before it chose its best
            say(f"chose {out}/best by executing its candidates")
        return checkpoint.resolve(out)
    say(f"training {out}")
    train_and_select(TrainRun(plan.dataset, out, mcfg, tcfg, resume=True, kind=kind,
                   baseline=baseline or BaselineConfig(), objects=objects, threads=plan.threads or None), progress=False,
          steps_override=tcfg.steps)
    return checkpoint.resolve(out)  # its best checkpoint, when it has one


# settings a report may change on a run it finds: it extends a shorter one (steps), and the cores
# it runs on are not part of the model (threads)
FREE_SETTINGS = {"steps", "threads"}


def check_settings(plan: ReportPlan, out: Path, mcfg, tcfg, kind: str = BLENDED, baseline: BaselineConfig | None = None,
                   objects: list[str] | None = None) -> None:
    """A run folder the report would reuse or resume must hold a run of the settings it would train
    now (its --config with the scenario's defaults resolved, as `affcli train` records them): one of
    an earlier default or another config would enter the tables as if it were this report's.
    InputError naming the settings that differ; nothing when the folder holds no run yet."""
    try:
        have = checkpoint.load_record(out)
    except InputError:
        return
    want = new_record(plan.dataset, mcfg, tcfg, kind, baseline, objects)
    differ = [f"{part}.{key}" for part in ("model", "train", "baseline")
              for a, b in [(_plain(getattr(have, part)), _plain(getattr(want, part)))]
              for key in sorted(set(a) | set(b)) if key not in FREE_SETTINGS and a.get(key) != b.get(key)]
    if differ:
        raise InputError(f"{out} holds a run trained with other settings than this report's ({', '.join(differ)}): "
                         "give the report another --runs folder, or remove that run")


def _plain(cfg) -> dict:
    """A config dataclass as JSON reads it back (tuples as lists), {} for None."""
    return json.loads(json.dumps(asdict(cfg))) if cfg is not None else {}


def _configs(plan: ReportPlan, seed: int, steps: int | None):
    """A run's [model] and [train] settings: the report's --config with the run's seed and steps."""
    mcfg, tcfg = load_config_file(plan.config)
    tcfg.seed, tcfg.steps = seed, _steps(plan, steps)
    return mcfg, tcfg


@dataclass(frozen=True)
class RunJob:
    """One training run of the report: ensure_run's arguments after the plan."""
    name: str
    kind: str = BLENDED
    seed: int = 0
    baseline: BaselineConfig | None = None
    steps: int | None = None


def ensure_runs(plan: ReportPlan, jobs: list[RunJob]) -> list[Path]:
    """ensure_run for every job, in order here, or at once as Ray tasks (--engine ray) of one CPU and
    one torch thread each (unless --threads says otherwise). Every run has its own folder and resumes
    on its own, so a run a stopped report left unfinished continues on either engine."""
    if plan.engine != "ray":
        return [_ensure_job(plan, job) for job in jobs]
    from affcli.ray_cluster import cluster_cpus, connect, ordered_map

    # a Ray worker's folder is not this one: every path it gets is absolute
    remote_plan = replace(plan, dataset=plan.dataset.resolve(), runs=plan.runs.resolve(), out=plan.out.resolve(),
                          config=plan.config.resolve() if plan.config else None, threads=plan.threads or 1)
    for job in jobs:  # once, here, before any Ray task: a stale run is one error line, not a failed task
        check_settings(plan, plan.runs / job.name, *_configs(plan, job.seed, job.steps), job.kind, job.baseline)
    # a finished run stays here: ensure_run finds it (and one stopped before it chose its best chooses now)
    found = {job.name: _ensure_checked_job(plan, job) for job in jobs
             if finished(plan.runs / job.name, _steps(plan, job.steps)) is not None}
    todo = [job for job in jobs if job.name not in found]
    for job in todo:
        say(f"training {plan.runs / job.name} (a Ray task)")
    with connect(plan.address) as ray:
        found.update(zip((j.name for j in todo),
                         ordered_map(ray, _ensure_checked_job, ((remote_plan, j) for j in todo), in_flight=cluster_cpus(ray))))
    return [found[job.name] for job in jobs]


def _steps(plan: ReportPlan, steps: int | None) -> int:
    """The steps a run of the report trains for: its own (`steps`), the report's --steps, or the config's."""
    return steps or plan.steps or load_config_file(plan.config)[1].steps


def _ensure_job(plan: ReportPlan, job: RunJob) -> Path:
    return ensure_run(plan, job.name, kind=job.kind, seed=job.seed, baseline=job.baseline, steps=job.steps)


def _ensure_checked_job(plan: ReportPlan, job: RunJob) -> Path:
    """_ensure_job for a job whose settings ensure_runs has checked."""
    return _ensure_checked(plan, job.name, *_configs(plan, job.seed, job.steps), job.kind, job.baseline, None)


def cached_eval(plan: ReportPlan, ckpt: Path, obs: int = EVAL_OBS) -> dict:
    """table.json of a checkpoint's held-out evaluation, computed once per (step, draws, obs)."""
    path = ckpt.parent / f"eval-test-d{plan.draws}-o{obs}.json"
    step = checkpoint.load(ckpt).step
    if path.exists():
        cached = json.loads(path.read_text())
        if cached.get("step") == step and Path(cached.get("checkpoint", "")).name == Path(ckpt).name:
            return cached
    target = prepare(ckpt, "test", obs=obs)
    res = evaluate_target(target, plan.draws)
    write_result(res, plan.out / "runs" / (ckpt.parent.name + ("" if obs == EVAL_OBS else "-whole")))
    data = res.to_json()
    atomic_write_text(path, json.dumps(data))
    return data


def aggregate(results: list[dict]) -> dict:
    """Mean ± std over seeds of each cell's draw-mean: group -> config -> channel -> stats."""
    out: dict = {}
    for g, table in results[0]["groups"].items():
        out[g] = {}
        for cfg, row in table.items():
            out[g][cfg] = {}
            for ch, v in row.items():
                vals = [r["groups"][g][cfg][ch]["mean"] for r in results]
                out[g][cfg][ch] = {"mean": float(np.mean(vals)), "n": v["n"], "seeds": len(vals)}
                if len(vals) > 1:  # a spread over seeds needs more than one
                    out[g][cfg][ch]["std"] = float(np.std(vals))
    return out
