#!/bin/bash
# Retrain one category's perception networks on a synthetic world (docs/perception.md, "Status of
# the figures"): the datasets, then the keypoint and the completion network side by side, one
# thread each, each for a fixed number of epochs (so the learning-rate schedule runs to its end
# whatever else loads the machine; 40 minutes is only a safety stop).
#   scripts/retrain.sh CATEGORY [WORLD] [TRAIN_SAMPLES] [KEYPOINT_EPOCHS] [COMPLETION_EPOCHS] [OUT]
# OUT defaults to data/weights_<world>; copy its <category>_* files into kpamctl/perception/weights/
# to ship them.
set -euo pipefail
cat=${1:?category (mug or shoe)}
world=${2:-wide}
n=${3:-4000}
kp_epochs=${4:-5}
completion_epochs=${5:-3}
out=${6:-data/weights_$world}
kpamctl=${KPAMCTL:-.venv/bin/kpamctl}
mkdir -p "$out"
$kpamctl synth-dataset --category "$cat" --split val --n 200 --world "$world" -o "data/${cat}_${world}_val"
$kpamctl synth-dataset --category "$cat" --split train --n "$n" --world "$world" -o "data/${cat}_${world}_train"
pids=()
for kind in keypoints completion; do
  epochs=$kp_epochs
  [ "$kind" = completion ] && epochs=$completion_epochs
  OMP_NUM_THREADS=1 $kpamctl train "$kind" --category "$cat" --data "data/${cat}_${world}_train" \
    --val "data/${cat}_${world}_val" --epochs "$epochs" --max-minutes 40 --out "$out" &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done   # a failed training fails the script
