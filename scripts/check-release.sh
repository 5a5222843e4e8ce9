#!/usr/bin/env bash
# The released models on a second corpus they never saw (issue 16): another seed's generated
# recordings (no mocap), curated; the released object-location model generates its test split with
# and without L_opt at the demo's L_opt settings, the released text model beside it; the table is
# printed and written to $WORK/eval/table.md.
#
#   scripts/check-release.sh            SEED=2 SEQUENCES=200 WORK=runs/check-release MODELS=models
set -euo pipefail
cd "$(dirname "$0")/.."
B=${B:-build/primereach}
WORK=${WORK:-runs/check-release}
MODELS=${MODELS:-models}
SEED=${SEED:-2}
SEQUENCES=${SEQUENCES:-200}
# The demo's L_opt settings (primereach demo --help): 128 iterations of 2 DDIM steps, 8 cm stop.
DNO=(--dno-iters 128 --dno-steps 2 --dno-stop 0.08 --dno-lr 0.1 --dno-jerk 0 --dno-wrist either --dno-checkpoint 0)
for m in small-text small-object-location; do
  [ -f "$MODELS/$m.pt" ] || { echo "check-release: $MODELS/$m.pt is missing (scripts/train-release.sh)" >&2; exit 66; }
done
"$B" corpus --out "$WORK/corpus" --sequences "$SEQUENCES" --seed "$SEED" --no-mocap
DS="$WORK/corpus/dataset"
"$B" generate --checkpoint "$MODELS/small-text.pt" --dataset "$DS" --out "$WORK/pred/mdm" \
  --method "MDM (fine-tuned, released)" --seed 1 --batch 12
"$B" generate --checkpoint "$MODELS/small-object-location.pt" --dataset "$DS" --condition object-location \
  --out "$WORK/pred/pr" --method "P&R w/o L_opt (released)" --seed 1 --batch 12
"$B" generate --checkpoint "$MODELS/small-object-location.pt" --dataset "$DS" --condition object-location \
  --out "$WORK/pred/pr-lopt" --method "P&R w/ L_opt (released)" --seed 1 --batch 12 "${DNO[@]}"
"$B" evaluate --dataset "$DS" --out "$WORK/eval" \
  --pred "$WORK/pred/mdm" --method "MDM (fine-tuned, released)" --condition object-location \
  --pred "$WORK/pred/pr" --method "P&R w/o L_opt (released)" --condition object-location \
  --pred "$WORK/pred/pr-lopt" --method "P&R w/ L_opt (released)" --condition object-location
