#!/usr/bin/env bash
# The main job on a small default, end to end: collect insert and grasp, train the blended CNMP on
# each, evaluate it on the held-out objects for every input configuration (reports/main-job/EVAL),
# then answer the user's short-form query from a held-out rollout with the newest checkpoint.
set -euo pipefail
cd "$(dirname "$0")/.."
. .venv/bin/activate
STEPS="${AFFCLI_STEPS:-1500}"
for s in insert grasp; do
  affcli collect "$s" --seed 0 --rollouts-per-object "${AFFCLI_K:-4}" --out "datasets/$s-small.zarr" --overwrite
  affcli dataset validate "datasets/$s-small.zarr"
  affcli dataset info "datasets/$s-small.zarr"
  affcli train "datasets/$s-small.zarr" --out "checkpoints/$s-small" --steps "$STEPS" --seed 0 --overwrite
  affcli eval "checkpoints/$s-small" --draws 3 --out "reports/main-job/eval-$s"
done
# with the default K=4, grasp rollout 8 is cuboid_36 (a held-out object) lifted by the UR10
affcli dataset export datasets/grasp-small.zarr --rollout 8 --out reports/main-job/input
affcli query --object reports/main-job/input/object.png --effect reports/main-job/input/effect.npy \
  --want ur10 --want baxter --out reports/main-job/query
