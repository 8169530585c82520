"""`affcli ensemble RUN RUN [RUN...] --out DIR`: several runs of one model on one dataset (e.g. its
--seed 0, 1, 2) made one checkpoint (affcli/ensemble.py). What a run's training measures for its own
model is measured here for the mixture, on the first member's evaluation sets (its seed's draws): the
ambiguity thresholds and the feasibility thresholds on the training tuples, and the std
recalibration on the validation rows. The mixture's std adds the members' disagreement to their own
std, which on held-out objects is the larger part of what they do not know; fitted on the validation
rows, the recalibration brings it back where the members agree."""

from __future__ import annotations

from pathlib import Path

from affcli import checkpoint
from affcli.ensemble import ENSEMBLE_FILE, Ensemble, check_members, write_ensemble
from affcli.errors import InputError
from affcli.io import output_dir


def make_ensemble(members: list[Path], out: Path, overwrite: bool = False) -> Path:
    """Write the ensemble of `members` (run or checkpoint folders) to the folder `out`; returns it.
    Refused: a folder that holds anything but an ensemble file (nothing else is ever replaced), an
    existing ensemble without `overwrite`."""
    from affcli.evaluation.calibration import fit_maps
    from affcli.evaluation.evaluator import ambiguity_thresholds, feasibility_thresholds
    from affcli.evaluation.loading import pick_device, run_evaluator

    out = Path(out)
    if out.exists() and out.is_dir():
        other = sorted(p.name for p in out.iterdir() if p.name != ENSEMBLE_FILE)
        if other:
            raise InputError(f"--out {out} holds other files ({', '.join(other[:3])}); an ensemble folder holds only {ENSEMBLE_FILE}")
        if (out / ENSEMBLE_FILE).exists() and not overwrite:
            raise InputError(f"{out} already holds an ensemble; use --overwrite to replace it")
    output_dir(out, create=False)
    cks = [checkpoint.load(m) for m in members]
    check_members(cks)
    ens = Ensemble(out, cks, cks[0].record)
    model, rec = ens.model(), ens.record
    device = pick_device(rec.train)
    evaluator = run_evaluator(rec, {}, strict=False)
    model.to(device)
    calibration = {c: m.to_json() for c, m in fit_maps(model, evaluator, device).items()}
    output_dir(out)
    write_ensemble(out, [ck.path for ck in cks], ambiguity_thresholds(model, evaluator, device),
                   feasibility_thresholds(model, evaluator, device), calibration)
    return out
