"""`affcli eval` end to end: the tables of every input configuration (affcli/evaluation/tables.py),
the calibration of the predicted std (affcli/analysis/calibration_report.py) and the prediction
figures (affcli/analysis/predictions.py) of one checkpoint, in one folder."""

from __future__ import annotations

from pathlib import Path

from affcli.analysis.calibration_report import calibration, write_calibration
from affcli.analysis.predictions import plot_predictions
from affcli.errors import InputError
from affcli.evaluation.evaluator import EVAL_OBS
from affcli.evaluation.tables import DRAWS, EvalResult, config_name, evaluate_target, prepare, write_result
from affcli.io import output_dir


def run_eval(path: Path, out: Path, split: str = "test", dataset: Path | None = None, draws: int = DRAWS,
             plot_given: list[list[str]] | None = None, seed: int | None = None, obs: int = EVAL_OBS) -> tuple[EvalResult, list[Path]]:
    """`affcli eval`: the tables (md, json, csv) and prediction figures (one per configuration in
    plot_given; default: the object alone, and every channel) in `out`."""
    output_dir(out, create=False)  # refuse a bad --out before the evaluation runs
    target = prepare(path, split, dataset, seed, obs)
    names = target.session.model.names
    for given in plot_given or []:
        unknown = [g for g in given if g not in names]
        if unknown:
            raise InputError(f"--plot-given: unknown channel(s) {unknown}; this model has {names}")
    res = evaluate_target(target, draws)
    res.calibration = calibration(target, draws)
    files = write_result(res, out)
    if res.calibration is not None:
        files += write_calibration(res.calibration, res.meta, out)
    for given in plot_given if plot_given is not None else [["object"], names]:
        files.append(plot_predictions(target, list(given), out / f"predictions-{config_name(given)}.png"))
    return res, files

