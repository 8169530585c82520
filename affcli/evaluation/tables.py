"""`affcli eval`: reconstruction errors per input configuration (the paper's Tables I, II).

For every non-empty subset of the channels, the model is conditioned on that subset of each held-out
tuple (one rollout per agent, drawn like in training) and generates every channel; the RMS error of
each generated channel is taken over the whole time grid, in physical units (the image in normalised
depth). Only tuples that have every given channel enter a configuration (a tuple of the grasp
scenario with a large object has no baxter grasp to give). This is repeated over several draws
(other rollouts of each tuple, other observation times) and reported as mean ± std over the draws,
for all tuples and per outcome (the paper's graspable / non-graspable tables).

Every model kind is evaluated on the same draws with the same information: `obs` observation points
per given trajectory channel (default EVAL_OBS = 5; obs = T gives whole trajectories, which the
next-step baseline reads directly and otherwise interpolates, see affcli/model/baseline.py).
"""

from __future__ import annotations

import csv
import io
import itertools
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from affcli.data.sources import DataSource, source_tuples
from affcli.errors import InputError
from affcli.evaluation.evaluator import EVAL_OBS, Evaluator, duration_errors, predict_batch, predict_with_durations, rms_errors
from affcli.evaluation.loading import EvalSession, load_for_eval
from affcli.io import atomic_write_text, output_dir
from affcli.model.ensemble import model_label

DRAWS = 5


def input_configurations(names: list[str]) -> list[tuple[str, ...]]:
    """Every non-empty subset of the channels, the largest first (the paper's table order)."""
    return [c for r in range(len(names), 0, -1) for c in itertools.combinations(names, r)]


def config_name(given) -> str:
    return "+".join(given)


def session_for(path) -> EvalSession:
    """The model of a checkpoint with its evaluation sets (training and held-out tuples)."""
    return load_for_eval(path)


@torch.no_grad()
def errors_by_configuration(s: EvalSession, split: str, configs=None) -> dict[str, dict[str, float]]:
    """{"object+effect": {channel: RMS}, ...} on one evaluation set ("train", "test", ...), one
    draw; trajectories in physical units, the image in normalised depth."""
    out = {}
    for given in configs or input_configurations(s.model.names):
        batch = s.evaluator.batch(split, list(given)).to(s.device)
        out[config_name(given)] = rms_errors(predict_batch(s.model, batch), batch, s.evaluator.channels, s.evaluator.norm)
    return out


@dataclass
class EvalResult:
    """The tables of one checkpoint: groups -> configuration -> channel -> stats."""

    meta: dict  # checkpoint, model, scenario, split, draws, channels, units
    groups: dict[str, dict[str, dict[str, dict[str, float]]]]  # {"all": {"object": {"effect": {mean, std, n}}}}
    calibration: dict | None = None  # `affcli eval`'s calibration of the std (analysis/calibration_report.py)
    # a timed model: group -> configuration -> channel -> {rms_s, median_rel} of the predicted
    # duration (mean over the draws; evaluator.duration_errors); None for a fixed-length model
    durations: dict | None = None

    def to_json(self) -> dict:
        out = {**self.meta, "groups": self.groups, "generation": {g: generation_errors(t) for g, t in self.groups.items()}}
        if self.durations is not None:
            out["durations"] = self.durations
            out["duration_generation"] = {g: duration_generation(t) for g, t in self.durations.items()}
        if self.calibration is not None:
            out["calibration"] = {c: {k: {m: v for m, v in st.items() if m not in ("levels", "observed")} for k, st in both.items()}
                                  for c, both in self.calibration["channels"].items()}
        return out


def _generating(table: dict) -> dict[str, list[dict]]:
    """Per channel, its entries of the configurations that do not give it (pure generation; the
    error of a given channel is mostly how well the model reads its own input)."""
    out = {}
    for channel in dict.fromkeys(c for row in table.values() for c in row):  # table order, not a set's hash order
        entries = [row[channel] for cfg, row in table.items() if channel in row and channel not in cfg.split("+")]
        if entries:
            out[channel] = entries
    return out


def generation_errors(table: dict) -> dict[str, float]:
    """Per channel: the mean RMS over the configurations that do not give it."""
    return {c: float(np.mean([e["mean"] for e in entries])) for c, entries in _generating(table).items()}


def duration_generation(table: dict) -> dict[str, dict[str, float]]:
    """Per channel: the mean of each duration error over the configurations that do not give it."""
    return {c: {k: float(np.mean([e[k] for e in entries])) for k in entries[0]} for c, entries in _generating(table).items()}


def _eval_set(s: EvalSession, split: str, dataset: Path | None, seed: int | None) -> tuple[Evaluator, str]:
    """The evaluator and set name to use: the run's own split, or a split of another dataset; the
    draws are seeded by `seed` (None: the run's own seed, the draws of its training log)."""
    if split not in ("train", "test", "all", *s.evaluator.names):
        raise InputError(f"--split must be train, test or all (with --dataset), got {split!r}")
    if dataset is None:
        if split not in s.evaluator.names:
            raise InputError(f"the checkpoint has no {split!r} evaluation set (it has {s.evaluator.names}); "
                             "its dataset has no held-out objects, pass --split train or --dataset")
        if seed is None:
            return s.evaluator, split
        ts = s.evaluator.tuples(split)
    else:
        if split not in ("train", "test", "all"):
            raise InputError(f"--split must be train, test or all, got {split!r}")
        ts = source_tuples(DataSource(str(Path(dataset).resolve()), rows=split), {})
    seed = s.record.train.seed if seed is None else seed
    return Evaluator({split: ts}, s.evaluator.channels, s.evaluator.norm, seed), split


@dataclass
class EvalTarget:
    """A loaded model and the tuple set it is evaluated on."""

    path: Path
    session: EvalSession
    evaluator: Evaluator
    set_name: str
    split: str
    dataset: Path | None
    obs: int = EVAL_OBS  # observation points per given trajectory channel (capped at T: whole trajectories)

    def batch(self, given, draw: int = 0):
        return self.evaluator.batch(self.set_name, list(given), n_obs=min(self.obs, self.evaluator.channels.T), draw=draw)


def prepare(path: Path, split: str = "test", dataset: Path | None = None, seed: int | None = None,
            obs: int = EVAL_OBS) -> EvalTarget:
    if obs < 1:
        raise InputError(f"--obs must be ≥ 1, got {obs}")
    s = session_for(path)
    ev, name = _eval_set(s, split, dataset, seed)
    return EvalTarget(Path(path), s, ev, name, split, dataset, obs)


def evaluate(path: Path, split: str = "test", dataset: Path | None = None, draws: int = DRAWS,
             configs: list[tuple[str, ...]] | None = None, seed: int | None = None, obs: int = EVAL_OBS) -> EvalResult:
    return evaluate_target(prepare(path, split, dataset, seed, obs), draws, configs)


@torch.no_grad()
def evaluate_target(target: EvalTarget, draws: int = DRAWS, configs: list[tuple[str, ...]] | None = None) -> EvalResult:
    if draws < 1:
        raise InputError(f"--draws must be ≥ 1, got {draws}")
    s, ev, name, split, dataset = target.session, target.evaluator, target.set_name, target.split, target.dataset
    names = s.model.names
    ts = ev.tuples(name)
    outcomes = ts.rollouts.manifest["outcomes"]
    tuple_outcome = np.array([k.get("outcome", -1) for k in ts.keys])
    groups = {"all": None, **{f"outcome={o}": i for i, o in enumerate(outcomes) if (tuple_outcome == i).any()}}
    if len(groups) == 2:  # a single outcome: its table is the "all" table
        groups = {"all": None}
    acc: dict = {g: {} for g in groups}  # group -> config -> channel -> [RMS per draw]
    dur: dict = {g: {} for g in groups}  # group -> config -> channel -> [duration errors per draw]
    for given in configs or input_configurations(names):
        cols = [names.index(c) for c in given]
        for d in range(draws):
            batch = target.batch(given, draw=d)
            pred, durations = predict_with_durations(s.model, batch.to(s.device))
            has_given = batch.present[:, cols].bool().all(dim=1).numpy()
            for g, code in groups.items():
                rows = has_given & (True if code is None else tuple_outcome[batch.tuples] == code)
                if rows.any():
                    for ch, v in rms_errors(pred, batch, ev.channels, ev.norm, rows).items():
                        acc[g].setdefault(config_name(given), {}).setdefault(ch, []).append((v, int(rows.sum())))
                    for ch, v in duration_errors(durations, batch, ev.channels, ev.norm, rows).items():
                        dur[g].setdefault(config_name(given), {}).setdefault(ch, []).append(v)
    tables = {g: {cfg: {ch: {"mean": float(np.mean([v for v, _ in vals])), "std": float(np.std([v for v, _ in vals])),
                             "n": vals[0][1]} for ch, vals in row.items()} for cfg, row in t.items()} for g, t in acc.items()}
    units = {"object": "normalised depth", "effect": ev.channels.effect_units or "effect units",
             **{a: "rad" for a, _ in ev.channels.agents}}
    meta = {"checkpoint": str(s.path), "model": model_label(s.record.label, s.model), "scenario": s.record.scenario,
            "split": split, "dataset": str(dataset or s.record.dataset.path), "draws": draws, "channels": names,
            "units": units, "step": s.record.step, "n_tuples": int(ts.n),
            "obs": min(target.obs, ev.channels.T)}
    durations = ({g: {cfg: {ch: {k: float(np.mean([v[k] for v in vals])) for k in vals[0]} for ch, vals in row.items()}
                      for cfg, row in t.items()} for g, t in dur.items()} if any(dur.values()) else None)
    return EvalResult(meta, tables, durations=durations)


# -- writing ---------------------------------------------------------------------------------------------
def fmt(mean: float, std: float | None = None) -> str:
    """3 significant digits; ± std when given."""
    text = f"{mean:.3g}"
    return text if std is None else f"{text} ± {std:.2g}"


def table_markdown(table: dict, channels: list[str], units: dict, std_key: str = "std") -> str:
    """Rows = generated channels, columns = input configurations (the paper's layout)."""
    configs = list(table)
    head = "| output \\ given | " + " | ".join(configs) + " |"
    lines = [head, "|" + "---|" * (len(configs) + 1)]
    for ch in channels:
        cells = [fmt(table[c][ch]["mean"], table[c][ch].get(std_key)) if ch in table[c] else "–" for c in configs]
        lines.append(f"| {ch} ({units.get(ch, '')}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def result_markdown(res: EvalResult) -> str:
    m = res.meta
    parts = [f"# Evaluation: {m['model']} on {m['scenario']} ({m['split']} split)", "",
             f"Checkpoint `{m['checkpoint']}` (step {m['step']}), {m['n_tuples']} tuples of `{m['dataset']}`; "
             f"{m['obs']} observation points per given trajectory; "
             f"RMS error per generated channel, mean ± std over {m['draws']} draws.", ""]
    gen = res.to_json()["generation"]
    for g, table in res.groups.items():
        parts += [f"## {'all tuples' if g == 'all' else g.replace('=', ': ')}", "", table_markdown(table, m["channels"], m["units"]), "",
                  "Generation error (mean over the configurations that do not give the channel): "
                  + ", ".join(f"{ch} {fmt(v)}" for ch, v in sorted(gen[g].items())), ""]
    if res.durations is not None:
        table = res.durations["all"]
        configs = list(table)
        parts += ["## Predicted durations (all tuples)", "",
                  "RMS error in seconds (median relative error) of each rollout's predicted real duration.", "",
                  "| duration of \\ given | " + " | ".join(configs) + " |", "|" + "---|" * (len(configs) + 1)]
        for ch in dict.fromkeys(c for row in table.values() for c in row):
            cells = [f"{fmt(table[c][ch]['rms_s'])} ({100 * table[c][ch]['median_rel']:.1f} %)" if ch in table[c] else "–" for c in configs]
            parts.append(f"| {ch} (s) | " + " | ".join(cells) + " |")
        parts.append("")
    return "\n".join(parts)


def result_csv(res: EvalResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["group", "given", "channel", "units", "rms_mean", "rms_std", "n_tuples"])
    for g, table in res.groups.items():
        for cfg, row in table.items():
            for ch, v in row.items():
                w.writerow([g, cfg, ch, res.meta["units"].get(ch, ""), f"{v['mean']:.6g}", f"{v['std']:.6g}", v["n"]])
    return buf.getvalue()


def write_result(res: EvalResult, out: Path) -> list[Path]:
    output_dir(out)
    files = {"table.md": result_markdown(res), "table.json": json.dumps(res.to_json(), indent=1), "table.csv": result_csv(res)}
    for name, text in files.items():
        atomic_write_text(out / name, text)
    return [out / n for n in files]
