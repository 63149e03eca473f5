#!/usr/bin/env bash
# Train models/general (issue 6) with one command, resumable at every step:
#
#   scripts/train_general.sh            # run (or continue) the whole pipeline
#
#   1 maps      MAPS varied-generator maps (seeds MAP_SEED..)          -> $DATA/maps
#   2 dataset   PAIRS start/goal pairs per map (SAMPLING: mixed = half Cs -> Cg, half
#               anywhere in free space), shortest_clearance teacher, resampled to NODES
#               nodes                                                  -> $DATA/dataset
#   2b paper_maps PAPER_MAP_PAIRS Cs -> Cg pairs on each of the paper's 10 maps (models/paper/
#               maps), the same teacher and nodes, trained on with the rest, so that the
#               general model keeps the paper protocol (0: skip) -> $DATA/paper_maps
#   3 cae       train the CAE on varied images (recipe's cae section)  -> $WORK/cae
#   4 lstm      train the LSTM (the recipe's lstm section)             -> $WORK/lstm
#   4b finetune each stage of FINETUNES in order, from the weights of the one before (train
#               lstm --init; the general recipes: a stronger collision term at a low rate,
#               the paper maps' pairs repeated, steps from the cell's centre)
#                                                  -> $WORK/lstm_finetune, lstm_finetune2, ...
#   5 evaluate  unseen maps, paper and varied generator, Cs -> Cg and anywhere (per-map min,
#               median, mean); the paper's 10 maps; Fig. 8 on training map 0 (the paper's
#               map 1 with paper_maps, as models/paper's card); each with one recall per
#               query and with up to ATTEMPTS symmetric recalls (*_attempts); the same for
#               BASELINE (models/paper) when it has a model.pt          -> $WORK/eval*/
#   6 ship      model.pt, curves, recipe, metrics.json, MODEL_CARD.md   -> $OUT_MODEL
#
# Interrupted? Run it again: finished steps are skipped ($WORK/.done/<step>), the dataset build
# and both trainings continue where they stopped (dataset manifest, last.pt). To redo a step,
# delete its marker. Settings (environment variables, defaults in brackets):
#   MAPS [1000] PAIRS [100] SAMPLING [mixed] NODES [32] FILTER [resample] MAP_SEED [100000]
#   PAPER_MAP_PAIRS [2000]
#   WORKERS [0 = all cores]
#   RECIPE [models/configs/general.yaml] THREADS [all cores] NICE [10]
#   FINETUNES [models/configs/general_finetune.yaml, then general_finetune_paper.yaml:3, then
#            general_finetune_cell.yaml:3; empty: no fine-tuning]: space-separated RECIPE[:N]
#            stages; N: the paper maps' pairs count N times in that stage's data [1]
#   CAE_IMAGES, CAE_EPOCHS [the recipe's]; LSTM_EPOCHS [the recipes']: given, it sets the
#            epochs of the LSTM stage and of every fine-tune stage
#   EVAL_MAPS [20] EVAL_PAIRS [500] TABLE3_PAIRS [10000] PERTURB_MAPS [20] PERTURB_PAIRS [500]
#   ATTEMPTS [8: every evaluation also with up to 8 symmetric recalls per query, as the
#            planner makes them; 1: only the paper's single recall]
#   WORK [runs/general] DATA [data/general] BASELINE [models/paper]
#   OUT_MODEL [$WORK/model; with SHIP=1: models/general, the shipped model]
#   SHIP [0]: 1 writes the result over the shipped models/general (its metrics.json decides
#            which model is the default), refused with QUICK=1
#   QUICK [0]: 1 is a smoke run of the whole pipeline in a few minutes (tiny maps, pairs,
#            epochs and evaluations; WORK runs/general_quick, DATA data/general_quick); any
#            setting above still overrides it
#
#   QUICK=1 scripts/train_general.sh     # smoke run, model in runs/general_quick/model
#   SHIP=1 scripts/train_general.sh      # the real run, shipped to models/general
# The pipeline runs the sources (src/), so no `make build` is needed first; the ROS node sees
# a shipped model after `make build` installs src/lstm_planner_models into share/.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

QUICK="${QUICK:-0}" SHIP="${SHIP:-0}"
if [ "$QUICK" = 1 ]; then
  # Smoke-run sizes; each is only a default, so an explicit setting still wins.
  MAPS="${MAPS:-4}" PAIRS="${PAIRS:-10}" PAPER_MAP_PAIRS="${PAPER_MAP_PAIRS:-8}"
  CAE_IMAGES="${CAE_IMAGES:-64}" CAE_EPOCHS="${CAE_EPOCHS:-1}" LSTM_EPOCHS="${LSTM_EPOCHS:-1}"
  EVAL_MAPS="${EVAL_MAPS:-2}" EVAL_PAIRS="${EVAL_PAIRS:-10}" TABLE3_PAIRS="${TABLE3_PAIRS:-10}"
  PERTURB_MAPS="${PERTURB_MAPS:-2}" PERTURB_PAIRS="${PERTURB_PAIRS:-10}"
  ATTEMPTS="${ATTEMPTS:-1}" WORK="${WORK:-runs/general_quick}" DATA="${DATA:-data/general_quick}"
  if [ "$SHIP" = 1 ]; then
    echo "train_general.sh: QUICK=1 makes a smoke model; it is never shipped (drop SHIP=1)" >&2
    exit 2
  fi
fi
MAPS="${MAPS:-1000}" PAIRS="${PAIRS:-100}" NODES="${NODES:-32}" MAP_SEED="${MAP_SEED:-100000}"
FILTER="${FILTER:-resample}" SAMPLING="${SAMPLING:-mixed}"
PAPER_MAP_PAIRS="${PAPER_MAP_PAIRS:-2000}"
WORKERS="${WORKERS:-0}" RECIPE="${RECIPE:-models/configs/general.yaml}"
default_finetunes="models/configs/general_finetune.yaml"
default_finetunes+=" models/configs/general_finetune_paper.yaml:3"
default_finetunes+=" models/configs/general_finetune_cell.yaml:3"
FINETUNES="${FINETUNES-$default_finetunes}"
THREADS="${THREADS:-$(nproc)}" NICE="${NICE:-10}"
CAE_IMAGES="${CAE_IMAGES:-}" CAE_EPOCHS="${CAE_EPOCHS:-}" LSTM_EPOCHS="${LSTM_EPOCHS:-}"
EVAL_MAPS="${EVAL_MAPS:-20}" EVAL_PAIRS="${EVAL_PAIRS:-500}" TABLE3_PAIRS="${TABLE3_PAIRS:-10000}"
PERTURB_MAPS="${PERTURB_MAPS:-20}" PERTURB_PAIRS="${PERTURB_PAIRS:-500}"
ATTEMPTS="${ATTEMPTS:-8}"
WORK="${WORK:-runs/general}" DATA="${DATA:-data/general}"
BASELINE="${BASELINE:-models/paper}"
if [ "$SHIP" = 1 ]; then OUT_MODEL="${OUT_MODEL:-models/general}"; fi
OUT_MODEL="${OUT_MODEL:-$WORK/model}"

done_dir="$WORK/.done"
mkdir -p "$done_dir"
log="$WORK/pipeline.log"

# lstm-planner from the sources, in the project's environment, niced (the CPU is shared).
lp() {
  nice -n "$NICE" "$root/scripts/with_env.sh" bash -c \
    'PYTHONPATH="$0/src/lstm_planner_core${PYTHONPATH:+:$PYTHONPATH}" exec python -m lstm_planner_core.cli "$@"' \
    "$root" "$@"
}

step() {  # step NAME CMD...: run CMD unless NAME is marked done, then mark it
  local name="$1"
  shift
  if [ -f "$done_dir/$name" ]; then
    echo "== $name: done before (rm $done_dir/$name to redo)" | tee -a "$log"
    return 0
  fi
  echo "== $name: $*" | tee -a "$log"
  "$@" 2>&1 | tee -a "$log"
  touch "$done_dir/$name"
}

opt() { [ -n "$2" ] && printf '%s %s' "$1" "$2" || true; }         # opt --flag VALUE-or-empty
resume() { [ -f "$1/last.pt" ] && printf -- '--resume %s' "$1/last.pt" || true; }

train_cae() {
  # shellcheck disable=SC2046
  lp train cae --config "$RECIPE" --out "$WORK/cae" --threads "$THREADS" --no-progress \
    $(opt --images "$CAE_IMAGES") $(opt --epochs "$CAE_EPOCHS") $(resume "$WORK/cae")
}

train_lstm() {
  # shellcheck disable=SC2046
  lp train lstm --config "$RECIPE" --data "${datasets[@]}" --cae "$WORK/cae/model.pt" \
    --out "$WORK/lstm" --threads "$THREADS" --no-progress \
    $(opt --epochs "$LSTM_EPOCHS") $(resume "$WORK/lstm")
}

finetune_lstm() {  # finetune_lstm RECIPE PAPER_REPEATS FROM_RUN OUT_RUN
  local data=("$DATA/dataset") i
  if [ "$PAPER_MAP_PAIRS" -gt 0 ]; then
    for ((i = 0; i < $2; i++)); do data+=("$DATA/paper_maps"); done
  fi
  # shellcheck disable=SC2046
  lp train lstm --config "$1" --data "${data[@]}" --init "$3/model.pt" --out "$4" \
    --threads "$THREADS" --no-progress $(opt --epochs "$LSTM_EPOCHS") $(resume "$4")
}

evaluate() {  # evaluate MODEL OUT_ROOT: one recall per query, then ATTEMPTS (-> *_attempts)
  local model="$1" out="$2" attempts suffix settings=(1)
  if [ "$ATTEMPTS" != 1 ]; then settings+=("$ATTEMPTS"); fi
  for attempts in "${settings[@]}"; do
    suffix=""
    if [ "$attempts" != 1 ]; then suffix="_attempts"; fi
    lp evaluate unseen --model "$model" --preset paper --maps "$EVAL_MAPS" \
      --pairs "$EVAL_PAIRS" --attempts "$attempts" --out "$out/unseen$suffix"
    lp evaluate unseen --model "$model" --preset varied --maps "$EVAL_MAPS" \
      --pairs "$EVAL_PAIRS" --attempts "$attempts" --out "$out/unseen_varied$suffix"
    lp evaluate unseen --model "$model" --preset varied --sampling anywhere \
      --maps "$EVAL_MAPS" --pairs "$EVAL_PAIRS" --attempts "$attempts" \
      --out "$out/unseen_varied_anywhere$suffix"
    lp evaluate table3 --model "$model" --maps models/paper/maps --pairs "$TABLE3_PAIRS" \
      --attempts "$attempts" --out "$out/table3_paper_maps$suffix"
    lp evaluate perturb --model "$model" --data "$perturb_data" --map-index 0 \
      --maps-per-shift "$PERTURB_MAPS" --pairs "$PERTURB_PAIRS" --attempts "$attempts" \
      --out "$out/perturb$suffix"
  done
}

command="MAPS=$MAPS PAIRS=$PAIRS SAMPLING=$SAMPLING NODES=$NODES FILTER=$FILTER"
command+=" PAPER_MAP_PAIRS=$PAPER_MAP_PAIRS"
command+=" MAP_SEED=$MAP_SEED${CAE_IMAGES:+ CAE_IMAGES=$CAE_IMAGES}"
command+="${CAE_EPOCHS:+ CAE_EPOCHS=$CAE_EPOCHS}${LSTM_EPOCHS:+ LSTM_EPOCHS=$LSTM_EPOCHS}"
command+=" FINETUNES=\"$FINETUNES\""
if [ "$SHIP" = 1 ]; then command+=" SHIP=1"; fi
if [ "$QUICK" = 1 ]; then command="QUICK=1 $command"; fi
command+=" scripts/train_general.sh"

ship() {
  mkdir -p "$OUT_MODEL"
  cp "$final/model.pt" "$OUT_MODEL/model.pt"
  for run in "${runs[@]}"; do   # lstm_learning_curve.png, lstm_finetune_..., ...
    run="$(basename "$run")"
    for f in learning_curve.csv learning_curve.png recipe.yaml; do
      [ -f "$WORK/$run/$f" ] && cp "$WORK/$run/$f" "$OUT_MODEL/${run}_$f"
    done
  done
  for f in learning_curve.png reconstructions.png; do
    [ -f "$WORK/cae/$f" ] && cp "$WORK/cae/$f" "$OUT_MODEL/cae_$f"
  done
  nice -n "$NICE" "$root/scripts/with_env.sh" bash -c \
    'PYTHONPATH="$0/src/lstm_planner_core${PYTHONPATH:+:$PYTHONPATH}" exec python "$@"' \
    "$root" scripts/general_model_card.py --work "$WORK" --lstm-run "$final" \
    --model "$OUT_MODEL" \
    --baseline "$BASELINE" --data "${datasets[@]}" \
    --recipe "$RECIPE${FINETUNES:+, then $FINETUNES}" \
    --command "$command"
}

echo "== train_general $(date -u +%FT%TZ): MAPS=$MAPS PAIRS=$PAIRS SAMPLING=$SAMPLING" \
  "NODES=$NODES FILTER=$FILTER" \
  "RECIPE=$RECIPE WORK=$WORK DATA=$DATA OUT_MODEL=$OUT_MODEL" | tee -a "$log"
step maps lp maps generate --out "$DATA/maps" --count "$MAPS" --seed "$MAP_SEED" \
  --preset varied --quiet
step dataset lp dataset build --out "$DATA/dataset" --maps "$DATA/maps" --pairs "$PAIRS" \
  --sampling "$SAMPLING" --teacher shortest_clearance --filter "$FILTER" --nodes "$NODES" \
  --workers "$WORKERS" --no-progress
datasets=("$DATA/dataset")
perturb_data="$DATA/dataset"       # Fig. 8 on a trained map: the first one
if [ "$PAPER_MAP_PAIRS" -gt 0 ]; then
  step paper_maps lp dataset build --out "$DATA/paper_maps" --maps models/paper/maps \
    --pairs "$PAPER_MAP_PAIRS" --sampling paper --teacher shortest_clearance \
    --filter "$FILTER" --nodes "$NODES" --workers "$WORKERS" --no-progress
  datasets+=("$DATA/paper_maps")
  perturb_data="$DATA/paper_maps"  # the paper's map 1, as models/paper's Fig. 8
fi
step cae train_cae
step lstm train_lstm
final="$WORK/lstm"                 # the LSTM that is evaluated and shipped
runs=("$final")
stage=1
for spec in $FINETUNES; do
  name="lstm_finetune$([ "$stage" -gt 1 ] && echo "$stage" || true)"
  repeats="${spec##*:}"
  [ "$repeats" = "$spec" ] && repeats=1
  step "$name" finetune_lstm "${spec%%:*}" "$repeats" "$final" "$WORK/$name"
  final="$WORK/$name"
  runs+=("$final")
  stage=$((stage + 1))
done
step eval evaluate "$final/model.pt" "$WORK/eval"
if [ -f "$BASELINE/model.pt" ]; then
  step eval_baseline evaluate "$BASELINE/model.pt" "$WORK/eval_baseline"
else
  echo "== eval_baseline: skipped, no $BASELINE/model.pt (general is not promoted without it)" \
    | tee -a "$log"
fi
ship 2>&1 | tee -a "$log"
if [ "$SHIP" = 1 ]; then
  echo "== done: $OUT_MODEL (commit it with its card; make build installs it)" | tee -a "$log"
else
  echo "== done: $OUT_MODEL (SHIP=1 writes models/general instead)" | tee -a "$log"
fi
