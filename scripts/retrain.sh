#!/bin/bash
# Retrain one category's perception networks on the synthetic world (docs/perception.md, "Status of
# the figures"): datasets, then the keypoint and completion networks side by side, one thread each.
#   scripts/retrain.sh CATEGORY [WORLD] [TRAIN_SAMPLES] [MAX_MINUTES] [OUT]
# OUT defaults to data/weights_<world>; copy its <category>_* files into kpamctl/perception/weights/
# to ship them.
set -euo pipefail
cat=${1:?category (mug or shoe)}
world=${2:-wide}
n=${3:-4000}
minutes=${4:-17}
out=${5:-data/weights_$world}
kpamctl=${KPAMCTL:-.venv/bin/kpamctl}
mkdir -p "$out"
$kpamctl synth-dataset --category "$cat" --split val --n 200 --world "$world" -o "data/${cat}_${world}_val"
$kpamctl synth-dataset --category "$cat" --split train --n "$n" --world "$world" -o "data/${cat}_${world}_train"
pids=()
for kind in keypoints completion; do
  OMP_NUM_THREADS=1 $kpamctl train "$kind" --category "$cat" --data "data/${cat}_${world}_train" \
    --val "data/${cat}_${world}_val" --max-minutes "$minutes" --out "$out" &
  pids+=($!)
done
for pid in "${pids[@]}"; do wait "$pid"; done   # a failed training fails the script
