"""An ensemble folder: several runs of one model on one dataset, used as one checkpoint by `query`,
`imitate`, `execute` and `eval` (affcli/model/ensemble.py mixes their predictions). It holds one
file, `ensemble.json`: the members (run or checkpoint folders, as absolute paths) and what the
ensemble's own answers were measured to need, as a run's record holds them for its model
(`affcli ensemble` fits them: affcli/make_ensemble.py): the ambiguity and feasibility thresholds,
and the std recalibration fitted on the validation rows. The members' weights stay in their own
folders; nothing is copied.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch

from affcli import checkpoint
from affcli.errors import InputError
from affcli.io import atomic_write_text
from affcli.model.ensemble import EnsembleModel
from affcli.model.kinds import BLENDED, CONCAT, KNN, build_model
from affcli.run_record import RunRecord

ENSEMBLE_FILE = checkpoint.ENSEMBLE_FILE


def is_ensemble(path) -> bool:
    return path is not None and (Path(path) / ENSEMBLE_FILE).is_file()


@dataclass
class Ensemble:
    path: Path  # the ensemble folder
    members: list[checkpoint.Checkpoint]
    # the first member's record, with the ensemble's thresholds and calibration: what a record tells
    # about a model (channels, normalisation, evaluation sets, dataset) is the same for every member
    record: RunRecord

    def model(self) -> EnsembleModel:
        return EnsembleModel([loaded_model(ck) for ck in self.members]).eval()


def loaded_model(ck: checkpoint.Checkpoint) -> torch.nn.Module:
    """The model of a checkpoint, its weights loaded, in eval mode."""
    rec = ck.record
    model = build_model(rec.model_kind, rec.channels, rec.model, rec.baseline, rec.knn_size)
    checkpoint.load_weights(model, ck)
    return model.eval()


def check_members(members: list[checkpoint.Checkpoint]) -> None:
    """InputError unless the checkpoints can be one ensemble: at least two, of a model with a std (the
    mixture needs one) and one alternative per channel, trained on the same rows of the same dataset
    with the same channels and normalisation."""
    if len(members) < 2:
        raise InputError("an ensemble needs at least two runs")
    first = members[0].record
    for ck in members:
        rec = ck.record
        if rec.model_kind == KNN or (rec.model_kind == CONCAT and rec.baseline.loss != "nll"):
            raise InputError(f"{ck.path} is a {rec.label} model without a std; an ensemble mixes Gaussian predictions")
        if rec.model_kind == BLENDED and rec.model.modes > 1:
            raise InputError(f"{ck.path} has {rec.model.modes} modes per channel; an ensemble takes one-Gaussian models")
        for what, a, b in (("channels", rec.channels.to_json(), first.channels.to_json()),
                           ("normalisation", rec.norm.to_json(), first.norm.to_json()),
                           ("training data", [s.to_json() for s in rec.sources], [s.to_json() for s in first.sources])):
            if a != b:
                raise InputError(f"{ck.path} and {members[0].path} differ in their {what}: an ensemble's members are runs of "
                                 "one dataset (e.g. several --seed)")


def write_ensemble(out: Path, members: list[Path], ambiguity: dict, feasibility: dict, calibration: dict) -> Path:
    """ensemble.json in `out` (members as absolute paths)."""
    data = {"members": [str(Path(m).resolve()) for m in members], "ambiguity": ambiguity, "feasibility": feasibility,
            "calibration": calibration}
    atomic_write_text(Path(out) / ENSEMBLE_FILE, json.dumps(data, indent=1))
    return Path(out) / ENSEMBLE_FILE


def _read(path: Path) -> tuple[list[Path], dict]:
    """(member checkpoint folders, the ensemble's thresholds and calibration) of the file in `path`."""
    file = Path(path) / ENSEMBLE_FILE
    try:
        data = json.loads(file.read_text())
        return [Path(m) for m in data["members"]], {k: dict(data[k]) for k in ("ambiguity", "feasibility", "calibration")}
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise InputError(f"{file} is not a readable ensemble file ({err})") from None


def member_paths(path: Path) -> list[Path]:
    """The member checkpoint folders of the ensemble in `path`, without loading them."""
    return _read(path)[0]


def load_ensemble(path: Path) -> Ensemble:
    """The ensemble in folder `path`; InputError when its file or a member is missing or unreadable."""
    paths, extra = _read(path)
    members = [checkpoint.load(p) for p in paths]
    check_members(members)
    return Ensemble(Path(path), members, members[0].record.copy(**extra))
