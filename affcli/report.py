"""`affcli report SCENARIO`: the paper's evaluation, end to end, in one markdown report.

Collects the dataset if it is missing, trains our model with several seeds and each baseline,
evaluates every run with `affcli eval`'s protocol on the held-out tuples, and writes, next to the
paper's published numbers: the per-input-configuration tables (mean ± std over seeds), the baseline
comparison (the paper's Table IV), the qualitative claims with the numbers that decide them, and the
figures (predictions; insert: latent PCA; roll: curvature of generated images, the transfer table
and the ambiguity of the UR10 channel).

Every step is resumable: a finished run is not trained again (an interrupted one resumes), an
evaluation is cached next to its run (keyed by checkpoint step and draws), so re-running the same
command after a kill continues where it stopped and an unchanged report is rebuilt in seconds.
"""

from __future__ import annotations

import json
import os
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from affcli import checkpoint, paper
from affcli.errors import ConfigError, InputError
from affcli.evaluation.evaluator import EVAL_OBS, predict_batch
from affcli.evaluation.tables import EvalTarget, evaluate_target, fmt, generation_errors, prepare, table_markdown, write_result
from affcli.io import atomic_write_text
from affcli.model.baseline import BaselineConfig
from affcli.model.config import load_config_file
from affcli.model.kinds import BLENDED, KNN
from affcli.model.kinds import CONCAT as CONCAT_KIND
from affcli.train import TrainRun, train

SCENARIOS = ("insert", "grasp", "roll", "move")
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
    transfer_steps: int = 1500  # roll: steps of each transfer run
    init_steps: int | None = None  # roll: steps of the transfer table's initial runs (default: steps)
    baseline_steps: int | None = None  # steps of the concatenation baselines (default: steps)
    transfer: bool = True  # roll: the Table III experiment
    draws: int = 5
    seed: int = 0  # seed of the collection (when the dataset is missing)
    rollouts_per_object: int | None = None  # collection size override (tiny runs in tests)
    threads: int = 0  # torch threads per run (0 = torch's default)

    def validate(self) -> ReportPlan:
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
    if not plan.transfer and plan.scenario == "roll":
        parts.append("--no-transfer")
    return " ".join(parts)


def _say(plan: ReportPlan, text: str) -> None:
    print(f"affcli report: {text}", file=sys.stderr, flush=True)


# -- the runs ----------------------------------------------------------------------------------------
def _store_complete(path: Path) -> bool:
    """A finished dataset store; a missing or unfinished one is collected (a partial store resumes)."""
    from affcli.data.store import DatasetStore

    try:
        return DatasetStore.open(path).complete
    except Exception:
        return False


def _finished(run_dir: Path, steps: int | None = None) -> Path | None:
    """The final checkpoint of a run that reached `steps` (default: its own configured steps); an
    index (knn) is finished once saved. None when the run is missing or unfinished."""
    try:
        ck = checkpoint.load(run_dir)
    except InputError:
        return None
    target = ck.record.train.steps if steps is None else steps
    return ck.path if ck.step >= target or ck.record.model_kind == KNN else None


def ensure_dataset(plan: ReportPlan) -> Path:
    from affcli.collect import CollectConfig, collect

    if _store_complete(plan.dataset):
        return plan.dataset
    _say(plan, f"collecting {plan.dataset}")
    collect(CollectConfig(plan.scenario, plan.dataset, plan.seed, rollouts_per_object=plan.rollouts_per_object), progress=False)
    return plan.dataset


def ensure_run(plan: ReportPlan, name: str, kind: str = BLENDED, seed: int = 0,
               baseline: BaselineConfig | None = None, objects: list[str] | None = None, steps: int | None = None) -> Path:
    """Train (or resume, or just find) one run; returns its final checkpoint."""
    mcfg, tcfg = load_config_file(plan.config)
    tcfg.seed = seed
    if (steps or plan.steps) is not None:
        tcfg.steps = steps or plan.steps
    if plan.threads:
        tcfg.threads = plan.threads
    out = plan.runs / name
    done = _finished(out)
    if done is not None:
        return done
    _say(plan, f"training {out}")
    return train(TrainRun(plan.dataset, out, mcfg, tcfg, resume=True, kind=kind,
                          baseline=baseline or BaselineConfig(), objects=objects), progress=False)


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


# -- claims and figures ----------------------------------------------------------------------------------
def _cell(table: dict, cfg: str, ch: str) -> float:
    return table.get(cfg, {}).get(ch, {}).get("mean", float("nan"))


def claims(scenario: str, ours: dict) -> list[tuple[str, bool, str]]:
    """(claim, holds, the numbers that decide it)."""
    out = []
    if scenario == "insert":
        all_t = ours["all"]
        for ch in ("effect", "ur10"):
            lacking = {c: r[ch]["mean"] for c, r in all_t.items() if ch not in c.split("+") and ch in r}
            best = min(lacking.values())
            single = {c: v for c, v in lacking.items() if "+" not in c}
            worst = max(single, key=single.get)
            out.append((f"one channel suffices to generate {ch}: every single-channel input within 2× of the best input without {ch}",
                        single[worst] <= 2 * best,
                        f"worst single channel `{worst}` {fmt(single[worst])} vs best {fmt(best)} (×{single[worst] / best:.2f})"))
    if scenario == "grasp":
        all_t, nl = ours["all"], ours.get("outcome=not_lifted", {})
        b, ob = _cell(all_t, "baxter", "effect"), _cell(all_t, "object+baxter", "effect")
        out.append(("baxter's action alone cannot decide graspability: effect error ≥ 3× that of object+baxter",
                    b >= 3 * ob, f"baxter {fmt(b)} m vs object+baxter {fmt(ob)} m (×{b / ob:.1f})"))
        o, ob2 = _cell(nl, "object", "effect"), _cell(nl, "object+baxter", "effect")
        out.append(("a large object's image alone cannot decide graspability (non-grasped tuples): effect error ≥ 3× that of object+baxter",
                    o >= 3 * ob2, f"object {fmt(o)} m vs object+baxter {fmt(ob2)} m (×{o / ob2:.1f})"))
        ou, u = _cell(all_t, "object+ur10", "effect"), _cell(all_t, "ur10", "effect")
        out.append(("object+agent inputs decide it: object+ur10 and object+baxter effect errors below 1 cm",
                    max(ou, ob) < 0.01, f"object+ur10 {fmt(ou)} m, object+baxter {fmt(ob)} m (ur10 alone {fmt(u)} m)"))
    return out


@torch.no_grad()
def ambiguity(target: EvalTarget, agent: str = "ur10") -> list[dict]:
    """Mean predicted std of an agent channel with and without that agent among the inputs."""
    s, ev, name = target.session, target.evaluator, target.set_name
    names = s.model.names
    others = [n for n in names if n != agent]
    thr = s.record.ambiguity.get(agent)
    rows = []
    for given in (others, names, ["object"], ["object", agent]):
        batch = target.batch(given)
        std = predict_batch(s.model, batch.to(s.device))[agent][1].cpu().numpy()  # (B, T, d) normalised
        has = batch.present[:, names.index(agent)].bool().numpy()
        per = std[has].reshape(has.sum(), -1).mean(axis=1)
        rad = ev.norm.denorm_std(agent, std[has]).mean()
        rows.append({"given": "+".join(given), "std_rad": float(rad), "std_normalised": float(per.mean()),
                     "flagged": float(np.mean(per > thr)) if thr is not None else float("nan"), "n": int(has.sum())})
    return rows


@torch.no_grad()
def curvature_by_outcome(target: EvalTarget, fov_deg: float) -> dict:
    """Mean curvature of true and generated depth images per outcome, the generated ones from every
    input configuration without the object (the object must come from effect and actions)."""
    from affcli.analysis.curvature import mean_curvature
    from affcli.evaluation.tables import input_configurations

    s, ev, name = target.session, target.evaluator, target.set_name
    ts = ev.sampler.sources[ev.names.index(name)][0].ts
    outcomes = ts.rollouts.manifest["outcomes"]
    tuple_outcome = np.array([k["outcome"] for k in ts.keys])
    found: dict = {"true": {o: [] for o in outcomes}, "generated": {o: [] for o in outcomes}}
    examples: dict = {}  # outcome -> (given, generated depth (H, W) m, curvature), for the figure
    for given in input_configurations([n for n in s.model.names if n != "object"]):
        batch = target.batch(given)
        gen = predict_batch(s.model, batch.to(s.device))["object"][0].cpu().numpy()[:, 0]
        for b, t in enumerate(batch.tuples):
            o = outcomes[tuple_outcome[t]]
            depth = ev.norm.denorm("object", gen[b][..., None])[..., 0]
            found["generated"][o].append(mean_curvature(depth, fov_deg))
            if len(given) == 1 and given[0] != "effect" and len(examples.get(o, [])) < 3:
                examples.setdefault(o, []).append(("+".join(given), depth, found["generated"][o][-1]))
            if given == tuple(n for n in s.model.names if n != "object"):
                found["true"][o].append(mean_curvature(ev.norm.denorm("object", batch.image[b, 0].numpy()[..., None])[..., 0], fov_deg))
    stats = {kind: {o: {"mean": float(np.nanmean(v)), "std": float(np.nanstd(v)), "n": len(v)} for o, v in d.items() if v}
             for kind, d in found.items()}
    return stats, examples


def plot_curvature(stats: dict, examples: dict, path: Path) -> Path:
    """Bars of mean curvature per outcome (true and generated images) and generated examples."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from affcli.io import atomic_savefig

    outcomes = list(stats["generated"])
    n_ex = max((len(v) for v in examples.values()), default=0)
    fig, axes = plt.subplots(1, 1 + n_ex * len(outcomes), figsize=(3.2 * (1 + n_ex * len(outcomes)), 3), squeeze=False)
    ax = axes[0, 0]
    x = np.arange(len(outcomes))
    for k, kind in enumerate(("true", "generated")):
        vals = [stats[kind].get(o, {}).get("mean", np.nan) for o in outcomes]
        errs = [stats[kind].get(o, {}).get("std", 0.0) for o in outcomes]
        ax.bar(x + 0.2 * (2 * k - 1), vals, 0.4, yerr=errs, label=f"{kind} images")
    ax.set_xticks(x, outcomes)
    ax.set_ylabel("mean surface variation")
    ax.legend(fontsize=7)
    col = 1
    for o in outcomes:
        for given, depth, curv in examples.get(o, []):
            axes[0, col].imshow(depth, cmap="viridis")
            axes[0, col].set_title(f"{o}, given {given}\ncurvature {curv:.2g}", fontsize=7)
            axes[0, col].set_xticks([])
            axes[0, col].set_yticks([])
            col += 1
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_savefig(fig, path, dpi=90)
    plt.close(fig)
    return path


def transfer_experiment(plan: ReportPlan, main_run: Path, ro) -> list[dict]:
    """The six settings of Table III (roll) on the rollouts `ro` of plan.dataset; runs and demo
    stores are made when missing."""
    from affcli.analysis.transfer_table import DEMO_AGENT, DEMO_DIRECTION, Setting, evaluate_setting
    from affcli.collect import CollectConfig, collect
    from affcli.data.tuples import select_objects
    from affcli.transfer import TransferRun, transfer

    trained = {o["name"] for o in ro.manifest["objects"] if o.get("split", "train") == "train"}
    rows = []
    for (initial, demo, result), label in zip(paper.TRANSFER, paper.TRANSFER_LABELS):
        setting = Setting(initial, demo, label, result)
        chosen = {ro.manifest["objects"][i]["name"] for i in select_objects(ro.manifest["objects"], list(initial))}
        if chosen == trained:
            before = main_run  # the main run trains on exactly these objects
        else:
            before = ensure_run(plan, "init-" + "-".join(initial), objects=list(initial), steps=plan.init_steps)
        demo_store = plan.dataset.parent / f"{plan.dataset.name.removesuffix('.zarr')}-demo-{demo}-{DEMO_AGENT}-{DEMO_DIRECTION}.zarr"
        if not _store_complete(demo_store):
            _say(plan, f"collecting {demo_store}")
            collect(CollectConfig("roll", demo_store, plan.seed, objects=[demo], agents=[DEMO_AGENT],
                                  rollouts_per_object=plan.rollouts_per_object, overrides={"directions": [DEMO_DIRECTION]}), progress=False)
        out = plan.runs / f"{before.parent.name}-then-{demo}"
        after = _finished(out, plan.transfer_steps)
        if after is None:
            _say(plan, f"transfer {out}")
            after = transfer(TransferRun(before, demo_store, steps=plan.transfer_steps, out=out, resume=True), progress=False)
        rows.append(evaluate_setting(before, after, ro, setting))
    return rows


# -- the report ----------------------------------------------------------------------------------------------
def _paper_table_md(table: dict, channels: list[str]) -> str:
    configs = list(table)
    lines = ["| output \\ given (paper) | " + " | ".join(configs) + " |", "|" + "---|" * (len(configs) + 1)]
    for ch in channels:
        if any(ch in table[c] for c in configs):
            lines.append(f"| {ch} | " + " | ".join(fmt(table[c][ch]) if ch in table[c] else "–" for c in configs) + " |")
    return "\n".join(lines)


def _baseline_md(gen: dict[str, dict[str, float]], channels: list[str], units: dict, scenario: str) -> list[str]:
    models = list(gen)
    lines = ["| model | " + " | ".join(f"{c} ({units.get(c, '')})" for c in channels) + " |", "|" + "---|" * (len(channels) + 1)]
    for m in models:
        lines.append(f"| {m} | " + " | ".join(fmt(gen[m][c]["mean"], gen[m][c].get("std")) if c in gen[m] else "–" for c in channels) + " |")
    if scenario == "insert":
        lines += ["", "The paper's Table IV (insert, its own data):", "",
                  "| model | object (pixels) | effect (N) | ur10 (rad) |", "|---|---|---|---|"]
        lines += [f"| {m} | " + " | ".join(fmt(v[c]) for c in ("object", "effect", "ur10")) + " |" for m, v in paper.BASELINES.items()]
    ours = gen.get(BLENDED, {})
    others = [m for m in models if m != BLENDED]
    if ours and others:
        lines.append("")
        for c in channels:
            if c in ours and all(c in gen[m] for m in others):
                best = min(others, key=lambda m: gen[m][c]["mean"])
                ratio = gen[best][c]["mean"] / ours[c]["mean"]
                lines.append(f"- {c}: best baseline `{best}` {fmt(gen[best][c]['mean'])} vs ours {fmt(ours[c]['mean'])}: "
                             f"the baseline's error is ×{ratio:.2f} ours ({'ours lower' if ratio > 1 else 'ours HIGHER'})")
    return lines


def build_report(plan: ReportPlan) -> Path:
    plan.validate()
    plan.check_inputs()
    from affcli.analysis.predictions import plot_predictions
    from affcli.data.tuples import load_rollouts

    dataset = ensure_dataset(plan)
    ours_ckpts = [ensure_run(plan, f"blended-s{k}", seed=k) for k in plan.seeds]
    base_ckpts = {}
    for name in plan.baselines:
        if name == KNN:
            base_ckpts[name] = ensure_run(plan, KNN, kind=KNN)
        else:
            b = next(c for c in CONCAT if c.name == name)
            base_ckpts[name] = ensure_run(plan, name, kind=CONCAT_KIND, baseline=b, steps=plan.baseline_steps)
    _say(plan, "evaluating")
    ours_res = [cached_eval(plan, c) for c in ours_ckpts]
    ours = aggregate(ours_res)
    meta = ours_res[0]
    channels, units = meta["channels"], meta["units"]
    T = checkpoint.load_record(ours_ckpts[0]).channels.T
    comparisons = {}  # observation count -> model -> channel -> {mean[, std]}
    for obs in ((EVAL_OBS, T) if base_ckpts else ()):
        per_seed = [generation_errors(cached_eval(plan, c, obs)["groups"]["all"]) for c in ours_ckpts]
        gen = {BLENDED: {c: {"mean": float(np.mean([p[c] for p in per_seed])),
                                    **({"std": float(np.std([p[c] for p in per_seed]))} if len(per_seed) > 1 else {})}
                                for c in channels if all(c in p for p in per_seed)}}
        for n, c in base_ckpts.items():
            gen[n] = {ch: {"mean": v} for ch, v in generation_errors(cached_eval(plan, c, obs)["groups"]["all"]).items()}
        comparisons[obs] = gen
    out = plan.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "img").mkdir(exist_ok=True)
    ro = load_rollouts(dataset)
    objects = ro.manifest["objects"]
    md = [f"# {plan.scenario}: affcli against the paper", "",
          f"Regenerate with `{command_line(plan)}` (resumable; runs in `{plan.runs}`). Machine: {platform.machine()}, {os.cpu_count()} cores, "
          f"torch {torch.__version__}.", "",
          f"Dataset `{dataset}`: {ro.n} rollouts; training objects "
          + ", ".join(o["name"] for o in objects if o.get("split", "train") == "train") + "; held out: "
          + (", ".join(o["name"] for o in objects if o.get("split", "train") != "train") or "per-row split (move: every 5th target)")
          + f". Evaluation: {meta['n_tuples']} held-out tuples, {plan.draws} draws per run (other rollouts of each "
          f"tuple, other observation times), {EVAL_OBS} observation points per given trajectory for every model (the "
          "baseline comparison also with whole trajectories). Errors are RMS over the time grid: image in normalised depth (the paper: pixels "
          "of its own normalisation, so only the pattern compares), effect in "
          f"{units.get('effect')}, joints in rad.", ""]
    over = (f"mean ± std over {len(plan.seeds)} seeds: {', '.join(map(str, plan.seeds))}" if len(plan.seeds) > 1
            else f"one seed: {plan.seeds[0]}")
    md += [f"## Our model, per input configuration ({over})", ""]
    paper_groups = paper.BY_GROUP.get(plan.scenario, {})
    for g, table in ours.items():
        title = "all held-out tuples" if g == "all" else g.replace("outcome=", "held-out tuples with outcome ")
        md += [f"### {title}", "", table_markdown(table, channels, units), ""]
        if g in paper_groups:
            md += ["The paper's table for this case:", "", _paper_table_md(paper_groups[g], channels), ""]
    # baselines: generation error (configurations that do not give the channel), group "all"
    if comparisons:
        md += ["## Against the baselines", "",
               "Generation error: per channel, the mean RMS over the input configurations that do not give that "
               f"channel (held-out tuples; ours: {over}; baselines: seed 0). Every model "
               "gets the same observations of the given trajectories; each run's full tables are in `runs/`.", ""]
        for obs, gen in comparisons.items():
            md += [f"### {obs} observation points per given trajectory" if obs < T else "### Whole given trajectories", ""]
            md += _baseline_md(gen, channels, units, plan.scenario if obs == EVAL_OBS else "") + [""]
    found = claims(plan.scenario, ours)
    figures = ["## Figures", ""]
    target = prepare(ours_ckpts[0], "test")
    for given in (["object"], channels):
        name = "+".join(given)
        p = plot_predictions(target, list(given), out / "img" / f"predictions-{name}.png")
        figures += [f"Held-out tuples, given `{name}` (seed 0): predicted mean ± 2 std (dashed, band) vs truth (solid).", "",
                    f"![predictions {name}](img/{p.name})", ""]
    extra: dict = {}
    if plan.scenario == "insert":
        from affcli.analysis.latent_pca import plot_latent_pca

        pca = plot_latent_pca(ours_ckpts[0].parent, out / "img" / "latent-pca.png", [o["name"] for o in objects], ro.manifest["outcomes"])
        extra["latent_pca"] = pca
        sep = pca["separation"]
        figures += ["The blended latent of every training tuple over training, PCA (the paper's Fig. 5). Outcome "
                    "separation (distance between the inserted and not-inserted centroids over the mean distance "
                    f"to one's own centroid): {sep[0]:.2f} at step {pca['steps'][0]}, {max(sep):.2f} at its highest "
                    f"(step {pca['steps'][int(np.argmax(sep))]}), {sep[-1]:.2f} at step {pca['steps'][-1]}.", "",
                    "![latent PCA](img/latent-pca.png)", ""]
    if plan.scenario == "move":
        figures += ["Effect-based imitation (the paper's §IV-D), executed and scored in simulation with `affcli imitate`, "
                    "is reported in [../move.md](../move.md).", ""]
    if plan.scenario == "roll":
        fov = ro.manifest["config"]["camera"]["fov_deg"]
        curv, examples = curvature_by_outcome(prepare(ours_ckpts[0], "train"), fov)
        extra["curvature"] = curv
        plot_curvature(curv, examples, out / "img" / "curvature.png")
        figures += ["### Curvature of generated depth images (the paper's Fig. 9)", "",
                    "Surface variation of the object's point cloud (open3d, 12 neighbours), averaged over the object; "
                    "generated images come from every input configuration without the object (training tuples, seed 0).", "",
                    "| images | " + " | ".join(curv["true"]) + " |", "|---|" + "---|" * len(curv["true"])]
        for kind in ("true", "generated"):
            figures.append(f"| {kind} | " + " | ".join(fmt(v["mean"], v["std"]) + f" (n={v['n']})" for v in curv[kind].values()) + " |")
        figures += ["", "![curvature](img/curvature.png)"]
        gr = curv["generated"]
        if "rolled" in gr and "not_rolled" in gr:
            ok = gr["rolled"]["mean"] > gr["not_rolled"]["mean"]
            found.append(("rollable inputs give more curved generated objects", ok,
                          f"rolled {fmt(gr['rolled']['mean'])} vs not rolled {fmt(gr['not_rolled']['mean'])}"))
        figures.append("")
        amb = ambiguity(target)
        extra["ambiguity"] = amb
        figures += ["### Ambiguity: the UR10 channel with and without UR10 input", "",
                    "Two UR10 pushes (fingers, palm) cause the same effect, so without the UR10's own action its channel "
                    "has two answers; the predicted std shows it (held-out tuples, seed 0).", "",
                    "| given | UR10 mean std (rad) | normalised | flagged ambiguous | n |", "|---|---|---|---|---|"]
        figures += [f"| {r['given']} | {fmt(r['std_rad'])} | {fmt(r['std_normalised'])} | {r['flagged']:.0%} | {r['n']} |" for r in amb]
        figures.append("")
        if plan.transfer:
            rows = transfer_experiment(plan, ours_ckpts[0], ro)
            extra["transfer"] = rows
            figures += transfer_md(rows)
            agree = sum(r[q]["pass"] == r["paper"][i] for r in rows for i, q in enumerate(("robot_to_robot", "direction")))
            found.append(("the transfer table's pattern matches the paper's", agree == 2 * len(rows),
                          f"{agree} of {2 * len(rows)} cells agree"))
    if found:
        md += ["## The paper's qualitative claims", ""]
        md += [f"- {'✓' if ok else '✗'} {text}: {numbers}" for text, ok, numbers in found] + [""]
    md += figures
    atomic_write_text(out / "report.md", "\n".join(md))
    data = {"scenario": plan.scenario, "seeds": list(plan.seeds), "ours": ours, "generation_by_obs": comparisons,
            "claims": [list(c) for c in found], **extra}
    atomic_write_text(out / "report.json", json.dumps(data, indent=1, default=float))
    return out / "report.md"


def transfer_md(rows: list[dict]) -> list[str]:
    from affcli.analysis.transfer_table import ACCURACY, DEMO_AGENT, DEMO_DIRECTION

    mark = lambda ok: "✓" if ok else "✗"  # noqa: E731
    head = "| | " + " | ".join(r["setting"] for r in rows) + " |"
    lines = ["### Transfer and generalisation (the paper's Table III)", "",
             f"Initial training on the named objects (all robots and directions), then `affcli transfer` with the new "
             f"object pushed by {DEMO_AGENT} to the {DEMO_DIRECTION} only. (a) robot-to-robot: the other robot's pushes of "
             f"the new object to the {DEMO_DIRECTION} + its image → effect; (b) direction: pushes in the other directions. "
             f"✓ when ≥ {ACCURACY:.0%} of the generated effects have the right class (rolled or not). In our object set "
             "\"all objects except cone\" and \"cuboid, cylinder, sphere\" are the same objects, so those two columns "
             "are one run.", "",
             head, "|" + "---|" * (len(rows) + 1),
             "| new demonstration | " + " | ".join(r["demo"] for r in rows) + " |"]
    for q, label in (("robot_to_robot", "robot to robot"), ("direction", "direction generalisation")):
        i = 0 if q == "robot_to_robot" else 1
        lines.append(f"| {label}: ours | " + " | ".join(
            f"{mark(r[q]['pass'])} {r[q]['after']['accuracy']:.0%} (before {r[q]['before']['accuracy']:.0%})" for r in rows) + " |")
        lines.append(f"| {label}: paper | " + " | ".join(mark(r["paper"][i]) for r in rows) + " |")
        lines.append(f"| {label}: effect RMS after (before), cm | " + " | ".join(
            f"{100 * r[q]['after']['effect_rms_m']:.1f} ({100 * r[q]['before']['effect_rms_m']:.1f})" for r in rows) + " |")
    lines.append("")
    return lines
