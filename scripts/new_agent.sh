#!/bin/bash
# A robot joins a trained model (transfer --new-agent) against retraining everything: grasp, Baxter
# as the newcomer to a UR10-only model, with 1, 2, 4 and 8 of its rollouts per training object; and
# the Franka Emika Panda joining the default grasp model. Writes docs/results/new-agent/ (about 20
# minutes on 2 cores). Needs datasets/grasp.zarr and the report's run checkpoints/report/grasp/blended-s0
# (`affcli report grasp`).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/affcli
W=${WORK:-checkpoints/new-agent}
R=docs/results/new-agent
mkdir -p "$W" "$R"
# grasp's training objects (every one but the held-out cuboid_36 and cuboid_100), as filter options
TRAIN_OBJECTS=$(for o in cuboid_30 cuboid_33 cuboid_39 cuboid_42 cuboid_70 cuboid_85 cuboid_115 cuboid_130 cylinder_35 cylinder_80 cross_40 cross_90; do echo --objects $o; done)
ev() { $A eval "$1" --dataset "$2" --split test --obs 5 --json --out "$W/eval-$3" > "$R/eval-$3.json"; }
# the parent: UR10 only (the same rows of the same store as the full model, Baxter's left out)
$A dataset filter datasets/grasp.zarr --agents ur10 --out "$W/grasp-ur10.zarr" --overwrite
[ -f "$W/parent/best/meta.json" ] || $A train "$W/grasp-ur10.zarr" --out "$W/parent" --seed 0 -q --overwrite
ev checkpoints/report/grasp/blended-s0 datasets/grasp.zarr full
ev "$W/parent" "$W/grasp-ur10.zarr" parent  # its own store: it has no Baxter channel
# Baxter's rollouts of the training objects, k per object
rows() { .venv/bin/python - "$1" <<'PY'
import sys, numpy as np
from affcli.data.tuples import load_rollouts
ro = load_rollouts("datasets/grasp.zarr"); k = int(sys.argv[1])
tr = ro.train_mask(); b = ro.agents.index("baxter")
print(",".join(str(r) for o in np.unique(ro.object[tr]) for r in np.flatnonzero(tr & (ro.agent == b) & (ro.object == o))[:k]))
PY
}
for k in 8 4 2 1; do
  $A dataset filter datasets/grasp.zarr --agents baxter --rollouts "$(rows $k)" --out "$W/baxter-$k.zarr" --overwrite
  start=$(date +%s.%N)
  $A transfer "$W/parent" --demo "$W/baxter-$k.zarr" --new-agent baxter --shared frozen --steps 1000 --out "$W/frozen-$k" --overwrite -q
  echo "{\"run\": \"frozen-$k\", \"seconds\": $(echo "$(date +%s.%N) - $start" | bc)}" > "$R/time-frozen-$k.json"
  ev "$W/frozen-$k" datasets/grasp.zarr "frozen-$k"
done
# frozen, with the UR10's rollouts in the demo store too: tuples that hold both robots
$A dataset merge "$W/grasp-ur10.zarr" "$W/baxter-1.zarr" --out "$W/joint-1.zarr" --overwrite
$A transfer "$W/parent" --demo "$W/joint-1.zarr" --new-agent baxter --shared frozen --steps 1000 --out "$W/frozen-joint-1" --overwrite -q
ev "$W/frozen-joint-1" datasets/grasp.zarr frozen-joint-1
for k in 8 1; do
start=$(date +%s.%N)
$A transfer "$W/parent" --demo "$W/baxter-$k.zarr" --new-agent baxter --shared finetune --steps 1000 --out "$W/finetune-$k" --overwrite -q
echo "{\"run\": \"finetune-$k\", \"seconds\": $(echo "$(date +%s.%N) - $start" | bc)}" > "$R/time-finetune-$k.json"
ev "$W/finetune-$k" datasets/grasp.zarr "finetune-$k"
done
# the Panda joins the default grasp model (its rollouts of the training objects only; fine-tuned
# with replay of the model's own data, the default)
[ -d datasets/grasp-panda.zarr ] || $A collect grasp --config examples/new-robot/grasp-panda.toml --seed 0 --out datasets/grasp-panda.zarr -q
$A dataset filter datasets/grasp-panda.zarr $TRAIN_OBJECTS --out "$W/grasp-panda-train.zarr" --overwrite
$A transfer checkpoints/report/grasp/blended-s0 --demo "$W/grasp-panda-train.zarr" --new-agent panda --steps 1000 --out "$W/panda" --overwrite -q
ev "$W/panda" datasets/grasp-panda.zarr panda
ev "$W/panda" datasets/grasp.zarr panda-old
# the three robots in one store (the default grasp collection again, now with durations, + the
# Panda's), so that the Panda's rollouts share tuples with the others'; the Panda joins from its
# training objects, and its generated actions are executed on the held-out ones
[ -d "$W/grasp.zarr" ] || $A collect grasp --seed 0 --out "$W/grasp.zarr" -q
$A dataset merge "$W/grasp.zarr" datasets/grasp-panda.zarr --out "$W/grasp3.zarr" --overwrite
$A dataset filter "$W/grasp3.zarr" $TRAIN_OBJECTS --out "$W/grasp3-train.zarr" --overwrite
$A transfer checkpoints/report/grasp/blended-s0 --demo "$W/grasp3-train.zarr" --new-agent panda --steps 1000 --out "$W/panda3" --overwrite -q
for from in ur10 baxter object+effect; do
  $A execute "$W/panda3" --agent panda --from $from --dataset "$W/grasp3.zarr" --out "$R/panda-execute/from-$from" -q
done
$A execute "$W/panda3" --agent ur10 --from panda --dataset "$W/grasp3.zarr" --out "$R/panda-execute/ur10-from-panda" -q
.venv/bin/python scripts/new_agent_table.py "$R"
