#!/bin/bash
# A robot joins a trained model (transfer --new-agent) against retraining everything: grasp, Baxter
# as the newcomer to a UR10-only model, with 1, 2, 4 and 8 of its rollouts per training object; the
# Franka Emika Panda joining the default grasp model (against retraining on the three robots' data,
# with 1-8 of its rollouts per object) and the default roll model. Writes docs/results/new-agent/
# (about 45 minutes on 2 cores; a finished training is not run again). Needs datasets/grasp.zarr and
# the report's runs checkpoints/report/grasp/blended-s0 and checkpoints/report/roll/blended-s0
# (`affcli report grasp`, `affcli report roll`).
set -euo pipefail
cd "$(dirname "$0")/.."
A=.venv/bin/affcli
W=${WORK:-checkpoints/new-agent}
R=docs/results/new-agent
mkdir -p "$W" "$R"
N=1000  # transfer steps: a quarter of a full training's 4000
# grasp's training objects (every one but the held-out cuboid_36 and cuboid_100), as filter options
TRAIN_OBJECTS=$(for o in cuboid_30 cuboid_33 cuboid_39 cuboid_42 cuboid_70 cuboid_85 cuboid_115 cuboid_130 cylinder_35 cylinder_80 cross_40 cross_90; do echo --objects $o; done)
# ev RUN STORE NAME: the run's held-out generation errors on the store, unless written since the run's last checkpoint
ev() {
  [ "$R/eval-$3.json" -nt "$1/latest" ] && return
  $A eval "$1" --dataset "$2" --split test --obs 5 --json --out "$W/eval-$3" > "$R/eval-$3.json.part" && mv "$R/eval-$3.json.part" "$R/eval-$3.json"
}
rows() { .venv/bin/python scripts/new_agent_rows.py "$@"; }
# run NAME STEPS COMMAND...: a training or transfer of STEPS steps into $W/NAME, timed into
# $R/time-NAME.json, unless it finished before (its last checkpoint is there: the script resumes after
# a stop, and a run stopped half-way is started again)
run() {
  local name=$1 steps=$2; shift 2
  if [ -d "$W/$name/ckpt-$(printf %08d $steps)" ]; then return; fi
  local start=$(date +%s.%N)
  "$@" --out "$W/$name" --overwrite -q
  echo "{\"run\": \"$name\", \"seconds\": $(echo "$(date +%s.%N) - $start" | bc)}" > "$R/time-$name.json"
}
# the parent: UR10 only (the same rows of the same store as the full model, Baxter's left out)
$A dataset filter datasets/grasp.zarr --agents ur10 --out "$W/grasp-ur10.zarr" --overwrite
run parent 4000 $A train "$W/grasp-ur10.zarr" --seed 0
ev checkpoints/report/grasp/blended-s0 datasets/grasp.zarr full
ev "$W/parent" "$W/grasp-ur10.zarr" parent  # its own store: it has no Baxter channel
# Baxter's rollouts of the training objects, k per object
for k in 8 4 2 1; do
  $A dataset filter datasets/grasp.zarr --agents baxter --rollouts "$(rows datasets/grasp.zarr baxter $k)" --out "$W/baxter-$k.zarr" --overwrite
  run frozen-$k $N $A transfer "$W/parent" --demo "$W/baxter-$k.zarr" --new-agent baxter --shared frozen --steps $N
  ev "$W/frozen-$k" datasets/grasp.zarr "frozen-$k"
done
# frozen, with the UR10's rollouts in the demo store too: tuples that hold both robots
$A dataset merge "$W/grasp-ur10.zarr" "$W/baxter-1.zarr" --out "$W/joint-1.zarr" --overwrite
run frozen-joint-1 $N $A transfer "$W/parent" --demo "$W/joint-1.zarr" --new-agent baxter --shared frozen --steps $N
ev "$W/frozen-joint-1" datasets/grasp.zarr frozen-joint-1
for k in 8 1; do
  run finetune-$k $N $A transfer "$W/parent" --demo "$W/baxter-$k.zarr" --new-agent baxter --shared finetune --steps $N
  ev "$W/finetune-$k" datasets/grasp.zarr "finetune-$k"
done
# the Panda joins the default grasp model (its rollouts of the training objects only; fine-tuned
# with replay of the model's own data, the default)
[ -d datasets/grasp-panda.zarr ] || $A collect grasp --config examples/new-robot/grasp-panda.toml --seed 0 --out datasets/grasp-panda.zarr -q
$A dataset filter datasets/grasp-panda.zarr $TRAIN_OBJECTS --out "$W/grasp-panda-train.zarr" --overwrite
run panda $N $A transfer checkpoints/report/grasp/blended-s0 --demo "$W/grasp-panda-train.zarr" --new-agent panda --steps $N
ev "$W/panda" datasets/grasp-panda.zarr panda
ev "$W/panda" datasets/grasp.zarr panda-old
# the three robots in one store (the default grasp collection again, now with durations, + the
# Panda's), so that the Panda's rollouts share tuples with the others'; the Panda joins from its
# training objects, and its generated actions are executed on the held-out ones
if [ ! -d "$W/grasp3.zarr" ]; then
  [ -d "$W/grasp.zarr" ] || $A collect grasp --seed 0 --out "$W/grasp.zarr" -q
  $A dataset merge "$W/grasp.zarr" datasets/grasp-panda.zarr --out "$W/grasp3.zarr"
fi
$A dataset filter "$W/grasp3.zarr" $TRAIN_OBJECTS --out "$W/grasp3-train.zarr" --overwrite
run panda3 $N $A transfer checkpoints/report/grasp/blended-s0 --demo "$W/grasp3-train.zarr" --new-agent panda --steps $N
ev "$W/panda3" "$W/grasp3.zarr" panda3
for from in ur10 baxter object+effect; do
  $A execute "$W/panda3" --agent panda --from $from --dataset "$W/grasp3.zarr" --out "$R/panda-execute/from-$from" -q
done
$A execute "$W/panda3" --agent ur10 --from panda --dataset "$W/grasp3.zarr" --out "$R/panda-execute/ur10-from-panda" -q
# against retraining everything on the three robots' data (4000 steps), and how many of the Panda's
# rollouts are enough: k per training object, with every training rollout of the UR10 and Baxter
run full3 4000 $A train "$W/grasp3.zarr" --seed 0
ev "$W/full3" "$W/grasp3.zarr" full3
for k in 1 2 4; do
  $A dataset filter "$W/grasp3.zarr" --rollouts "$(rows "$W/grasp3.zarr" panda $k --with-others)" --out "$W/grasp3-panda-$k.zarr" --overwrite
  run panda3-$k $N $A transfer checkpoints/report/grasp/blended-s0 --demo "$W/grasp3-panda-$k.zarr" --new-agent panda --steps $N
  ev "$W/panda3-$k" "$W/grasp3.zarr" "panda3-$k"
done
# roll: the Panda joins the report's roll model (KUKA + UR10). It acts on four of the six training
# objects; the lying cylinders across and oblique to the push (and the held-out cone) are new to it,
# and there its action is generated from the KUKA's or the UR10's rollout and executed
[ -d "$W/roll.zarr" ] || $A collect roll --seed 0 --out "$W/roll.zarr" -q
[ -d datasets/roll-panda.zarr ] || $A collect roll --config examples/new-robot/roll-panda.toml --seed 0 --out datasets/roll-panda.zarr -q
[ -d "$W/roll3.zarr" ] || $A dataset merge "$W/roll.zarr" datasets/roll-panda.zarr --out "$W/roll3.zarr"
$A dataset filter "$W/roll3.zarr" --out "$W/roll3-demo.zarr" --overwrite \
  --rollouts "$(rows "$W/roll3.zarr" panda 30 --objects cuboid,cylinder_upright,cylinder_lying_along,sphere --with-others)"
$A dataset split "$W/roll3.zarr" --by object --test cylinder_lying_across --test cylinder_lying_oblique --test cone \
  --out "$W/roll3-new.zarr" --overwrite
run roll-panda $N $A transfer checkpoints/report/roll/blended-s0 --demo "$W/roll3-demo.zarr" --new-agent panda --steps $N
ev "$W/roll-panda" "$W/roll3-new.zarr" roll-panda
ev checkpoints/report/roll/blended-s0 "$W/roll.zarr" roll-parent
ev "$W/roll-panda" "$W/roll.zarr" roll-panda-old
for from in kuka ur10 object+effect; do
  $A execute "$W/roll-panda" --agent panda --from $from --dataset "$W/roll3-new.zarr" --limit 60 --out "$R/roll-panda-execute/from-$from" -q
done
$A execute "$W/roll-panda" --agent kuka --from panda --dataset "$W/roll3-new.zarr" --limit 60 --out "$R/roll-panda-execute/kuka-from-panda" -q
.venv/bin/python scripts/new_agent_table.py "$R"
