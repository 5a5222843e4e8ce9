#!/usr/bin/env bash
# Trains the released small models: a 3,000-sequence corpus (primereach corpus) → text pretraining
# (the bundled mocap with captions, and the corpus's text) → fine-tuning for text, goal pose and
# object location → `primereach release` (EMA weights only, provenance) into models/:
#
#   models/small-text.pt, small-goal-pose.pt, small-object-location.pt
#   models/small-<name>.json      its provenance (release writes it): config, steps, training
#                                 options and corpus, parent checkpoint, command, code commit,
#                                 corpus checksum
#   models/small-<name>.loss.csv  the loss curve (train writes OUT.loss.csv)
#
# Every stage resumes where it stopped (train --checkpoint-every, then --resume), so the script can
# be run again after an interruption, and a stage whose release is newer than its checkpoint is not
# redone. Sized for a few CPU hours on 2 cores; override with
#   PRETRAIN_STEPS=... FINETUNE_STEPS=... WORK=runs/release DATA=../shared/data SEED=1
#   FINETUNE_STEPS_TEXT=... FINETUNE_STEPS_GOAL_POSE=... FINETUNE_STEPS_OBJECT_LOCATION=... (one stage)
#   VELOCITY_LOSS=1000 FOOT_LOSS=1000  fine-tuning's λ_vel and λ_foot (train --velocity-loss, --foot-loss)
#   FROM=released   fine-tune each model further from its current release (models/small-<name>.pt,
#                   copied to $WORK/parent-<name>.pt first) instead of from a fresh pretraining;
#                   its provenance then holds the release it continued as its parent
set -euo pipefail
cd "$(dirname "$0")/.."
B=${B:-build/primereach}
WORK=${WORK:-runs/release}
DATA=${DATA:-../shared/data}
SEED=${SEED:-1}
SEQUENCES=${SEQUENCES:-3000}
PRETRAIN_STEPS=${PRETRAIN_STEPS:-10000}
FINETUNE_STEPS=${FINETUNE_STEPS:-6000}
VELOCITY_LOSS=${VELOCITY_LOSS:-1000}
FOOT_LOSS=${FOOT_LOSS:-1000}
FROM=${FROM:-pretrained}
case "$FROM" in pretrained | released) ;; *) echo "train-release: FROM must be pretrained or released" >&2; exit 64 ;; esac
EVERY=500
mkdir -p "$WORK" models
log() { echo "train-release: $*" >&2; }

# 1. The corpus (a rerun keeps its recordings and gives the same dataset).
"$B" corpus --out "$WORK/corpus" --sequences "$SEQUENCES" --seed "$SEED" --data "$DATA"
CORPUS="$WORK/corpus/dataset"
CORPUS_SHA=$(sed -n 's/.*"dataset_sha256": *"\([0-9a-f]*\)".*/\1/p' "$WORK/corpus/corpus.json")
COMMIT=$(git rev-parse HEAD 2>/dev/null || echo unknown)
DIRTY=$(git status --porcelain --untracked-files=no 2>/dev/null | grep -q . && echo true || echo false)

# train_stage OUT ARGS...: trains OUT, or resumes it when a checkpoint is already there.
train_stage() {
  local out=$1
  shift
  local steps
  steps=$(printf '%s\n' "$@" | awk 'p{print; exit} /^--steps$/{p=1}')
  if [ -f "$out" ]; then
    log "resuming $out to $steps steps"
    "$B" train --resume "$out" --steps "$steps" --out "$out" --checkpoint-every "$EVERY"
  else
    "$B" train "$@" --out "$out" --checkpoint-every "$EVERY"
  fi
}

# 2. Text pretraining: the bundled mocap (captions from its files) when the data path has it, and
#    the corpus's own sequences and text.
PRE="$WORK/pretrained.pt"
PRE_ARGS=(--size small --steps "$PRETRAIN_STEPS" --batch 32 --max-frames 120 --lr 2e-4 --seed "$SEED" --dataset "$CORPUS")
if [ -d "$DATA/mocap/bandai/dataset-1/data" ]; then
  PRE_ARGS+=(--bvh "$DATA/mocap/bandai/dataset-1/data" "$DATA/mocap/cmu")
fi
t0=$(date +%s)
if [ "$FROM" = pretrained ]; then
  train_stage "$PRE" "${PRE_ARGS[@]}"
fi

# 3. Fine-tuning and release, one model per condition.
# Object location first: the model the issue's targets are about, if time runs short.
for pair in object-location:object-location goal-pose:goal-pose text:none; do
  name=${pair%%:*}
  cond=${pair#*:}
  ft="$WORK/finetuned-$name.pt"
  # Released by an earlier run of this work folder (FROM=released: only once this run has trained it).
  if [ -f "models/small-$name.pt" ] && [ "models/small-$name.pt" -nt "$ft" ] && { [ "$FROM" = pretrained ] || [ -f "$ft" ]; }; then
    log "models/small-$name.pt is already released from $ft"
    continue
  fi
  steps_var="FINETUNE_STEPS_$(echo "$name" | tr 'a-z-' 'A-Z_')"
  parent=$PRE
  if [ "$FROM" = released ]; then
    parent="$WORK/parent-$name.pt"
    [ -f "$parent" ] || cp "models/small-$name.pt" "$parent"
  fi
  train_stage "$ft" --init "$parent" --dataset "$CORPUS" --condition "$cond" --steps "${!steps_var:-$FINETUNE_STEPS}" \
    --batch 16 --lr 1e-4 --seed "$SEED" --velocity-loss "$VELOCITY_LOSS" --foot-loss "$FOOT_LOSS"
  "$B" release "$ft" --out "models/small-$name.pt" --note "corpus_sha256=$CORPUS_SHA" --note "code_commit=$COMMIT" \
    --note "worktree_dirty=$DIRTY" --note "corpus_seed=$SEED" \
    --note "command=FROM=$FROM$([ "$FROM" = pretrained ] && echo " PRETRAIN_STEPS=$PRETRAIN_STEPS") $steps_var=${!steps_var:-$FINETUNE_STEPS} VELOCITY_LOSS=$VELOCITY_LOSS FOOT_LOSS=$FOOT_LOSS scripts/train-release.sh" \
    --note "corpus_command=primereach corpus --sequences $SEQUENCES --seed $SEED" \
    --note "loss_curves=models/small-pretrained.loss.csv models/small-$name.loss.csv" \
    --note "seconds_so_far=$(($(date +%s) - t0))"
  cp "$ft.loss.csv" "models/small-$name.loss.csv"
  if [ "$FROM" = pretrained ]; then cp "$PRE.loss.csv" "models/small-pretrained.loss.csv"; fi
  log "released models/small-$name.pt"
done
log "done in $(($(date +%s) - t0)) s"
