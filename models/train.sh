#!/usr/bin/env bash
# Trains a built-in model from scratch and copies its final weights and curves into
# models/NAME/ (the card, models/NAME/README.md, is written by hand from the run's numbers).
#
#   models/train.sh cornell    [MTGRASP=path/to/mtgrasp] [DATA=path/to/cornell]
#   models/train.sh vmrd-sim   [MTGRASP=...]   (three stages: train.toml, finetune.toml, stage3.toml; then calibrate)
#
# Runs from the workspace root; writes runs/model-NAME (the training run, resumable: rerun
# the same command after an interruption) and, for vmrd-sim, runs/synth-vmrd-sim (the
# simulated piles), then stage 2's runs/model-vmrd-sim-bench and runs/synth-vmrd-bench,
# stage 3's runs/model-vmrd-sim-stage3, and the calibration piles
# runs/synth-vmrd-calibration (models/vmrd-sim/calibration.toml).
# The shipped weights are the run's *last* checkpoint (the final epoch),
# not the best-scoring one, so that the held-out numbers in the card were not used to
# choose the weights.
set -euo pipefail
cd "$(dirname "$0")/.."
name="${1:?usage: models/train.sh cornell|vmrd-sim}"
bin="${MTGRASP:-target/release/mtgrasp}"
[ -x "$bin" ] || cargo build --release
run="runs/model-$name"
# the revision the run started at (a resumed run keeps the first one)
mkdir -p runs
[ -f "$run.revision" ] || git rev-parse HEAD > "$run.revision" 2>/dev/null || true
resume=()
[ -d "$run/checkpoints/last" ] && resume=(--resume)
case "$name" in
  cornell)
    data="${DATA:-${MTGRASP_DATA:-../shared/data}/cornell}"
    "$bin" train --config models/cornell/train.toml --data "$data" --out "$run" "${resume[@]}"
    ;;
  vmrd-sim)
    # Stage 1: the demo's network on 6,000 piles of the demo's eight classes.
    data=runs/synth-vmrd-sim
    synth_resume=()
    [ -f "$data/synth.json" ] && synth_resume=(--resume)
    "$bin" synth vmrd --kind mixed --size 320x240 \
      --classes box,banana,apple,cup,screwdriver,tape,bottle,umbrella \
      --scenes 6000 --seed 7 --out "$data" "${synth_resume[@]}"
    "$bin" train --config models/vmrd-sim/train.toml --data "$data" --out "$run" "${resume[@]}"
    # Stage 2: fine-tuned from stage 1 on 8,000 piles drawn as sim-bench draws them (its
    # ten classes with the covers, the robot's gripper labels); what models/ ships.
    stage1="$run/checkpoints/last/model.safetensors"
    data=runs/synth-vmrd-bench
    run=runs/model-vmrd-sim-bench
    [ -f "$run.revision" ] || git rev-parse HEAD > "$run.revision" 2>/dev/null || true
    synth_resume=()
    [ -f "$data/synth.json" ] && synth_resume=(--resume)
    "$bin" synth vmrd --bench-piles --kind mixed --size 320x240 \
      --scenes 8000 --seed 17 --out "$data" "${synth_resume[@]}"
    resume=()
    [ -d "$run/checkpoints/last" ] && resume=(--resume)
    "$bin" train --config models/vmrd-sim/finetune.toml --data "$data" --out "$run" \
      --init "$stage1" "${resume[@]}"
    # Stage 3: six more epochs on the same piles from stage 2 (its curves still rose), the
    # learning rate restarted at 4e-4; what models/ ships.
    stage2="$run/checkpoints/last/model.safetensors"
    run=runs/model-vmrd-sim-stage3
    [ -f "$run.revision" ] || git rev-parse HEAD > "$run.revision" 2>/dev/null || true
    resume=()
    [ -d "$run/checkpoints/last" ] && resume=(--resume)
    "$bin" train --config models/vmrd-sim/stage3.toml --data "$data" --out "$run" \
      --init "$stage2" "${resume[@]}"
    ;;
  *) echo "unknown model $name (cornell or vmrd-sim)" >&2; exit 2 ;;
esac
mkdir -p "models/$name"
cp "$run/checkpoints/last/model.safetensors" "models/$name/model.safetensors.tmp"
mv "models/$name/model.safetensors.tmp" "models/$name/model.safetensors"
cp "$run/curves.png" "models/$name/curves.png"
cp "$run/metrics.csv" "models/$name/metrics.csv"
if [ -f "$run.revision" ]; then cp "$run.revision" "models/$name/revision.txt"; fi
echo "models/$name/model.safetensors written from $run/checkpoints/last"
if [ "$name" = vmrd-sim ]; then
  # The decision thresholds, chosen on 300 validation piles no training or test set used
  # (seed 2001), written beside the weights (mtgrasp calibrate).
  val=runs/synth-vmrd-calibration
  [ -f "$val/synth.json" ] || "$bin" synth vmrd --bench-piles --kind mixed --size 320x240 \
    --scenes 300 --seed 2001 --test-fraction 1 --out "$val"
  "$bin" calibrate --data "$val" --image-set test --weights "models/$name" \
    --out "models/$name/calibration.toml" --force
fi
