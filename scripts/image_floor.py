"""How low can a held-out generated image's error go for a model that answers with training images?

For every held-out rollout of a store, the training image nearest to its true depth image, chosen
knowing that truth (an oracle retrieval: no model chooses better among the training images), and
the nearest training object's mean image (what a decoder that returns class means can reach at
best). RMS in the run's normalised depth, over every pixel of every held-out rollout, as `affcli
eval` scores the generated image (evaluation/evaluator.py: rms_errors).

    .venv/bin/python scripts/image_floor.py STORE RUN [STORE RUN ...] [--out FILE.json]

RUN gives the normalisation (any run trained on STORE's training split). A figure below the best
concatenation variant's image error times 0.8 (the model-quality target) says the target can be
met by choosing among training images; above it, only a generator that makes images of objects it
has not seen (an opening width between the training ones, say) can meet it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from affcli import checkpoint
from affcli.data.tuples import load_rollouts
from affcli.io import atomic_write_text


def floors(store: Path, run: Path) -> dict:
    norm = checkpoint.load_record(run).norm
    ro = load_rollouts(store)
    train = ro.train_mask()
    flat = lambda rows: norm.norm("object", ro.depth[rows].astype(np.float32)).reshape(len(rows), -1)  # noqa: E731
    tr_rows, te_rows = np.flatnonzero(train), np.flatnonzero(~train)
    tr, te = flat(tr_rows), flat(te_rows)  # (n_train, H*W), (n_test, H*W)
    nearest = np.concatenate([((te[i:i + 32, None] - tr[None]) ** 2).mean(-1).min(1) for i in range(0, len(te), 32)])
    objects = np.unique(ro.object[tr_rows])
    means = np.stack([tr[ro.object[tr_rows] == o].mean(0) for o in objects])  # (n_objects, H*W)
    mean_err = ((te[:, None] - means[None]) ** 2).mean(-1).min(1)
    names = [o["name"] for o in ro.manifest["objects"]]
    per = {names[o]: {"nearest_training_image": float(np.sqrt(nearest[ro.object[te_rows] == o].mean())),
                      "nearest_object_mean_image": float(np.sqrt(mean_err[ro.object[te_rows] == o].mean()))}
           for o in np.unique(ro.object[te_rows])}
    return {"store": str(store), "run": str(run), "held_out_rollouts": int(len(te_rows)),
            "nearest_training_image": float(np.sqrt(nearest.mean())),
            "nearest_object_mean_image": float(np.sqrt(mean_err.mean())), "per_object": per}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("pairs", nargs="+", help="STORE RUN [STORE RUN ...]")
    ap.add_argument("--out", type=Path, default=None, help="write the figures as JSON here too")
    a = ap.parse_args()
    if len(a.pairs) % 2:
        ap.error("give STORE RUN pairs")
    res = [floors(Path(s), Path(r)) for s, r in zip(a.pairs[::2], a.pairs[1::2])]
    for r in res:
        print(f"{r['store']}: nearest training image {r['nearest_training_image']:.3f}, nearest training object's "
              f"mean image {r['nearest_object_mean_image']:.3f} ({r['held_out_rollouts']} held-out rollouts)")
    if a.out is not None:
        atomic_write_text(a.out, json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
