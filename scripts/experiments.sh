#!/usr/bin/env bash
# The learned model's experiments of docs/RESULTS.md, at one step budget:
#   Table 1 re-run: the "nkn" variant (configs/cpu.json) with n = 1, 2, 4, 8;
#   ablation: "residual" trained as the paper trains (cycle + adversarial, no
#   pairs), with the paired term (configs/residual-cpu.json), and correcting
#   only the legs with the trajectory term (configs/residual-legs-cpu.json);
# every run with one character (BigVegas, or HELD_OUT) held out of training,
# then scored on the validation motions of known pairs, of pairs onto the
# held-out character, and (PEER=1) on peer-san, beside copy.
#
#   scripts/experiments.sh STEPS [RUN...]   train and score RUNs (default: all) at STEPS
#   scripts/experiments.sh --table          the tables of every run scored so far
#   scripts/experiments.sh --chart RUN OUT.png  RUN's per-pair local and global MSE over copy's
#                                           as bars (retarget chart; BigVegas or HELD_OUT out)
#   HELD_OUT=Aj scripts/experiments.sh ...  hold out another character instead
#   scripts/experiments.sh --folds STEPS RUN  leave-one-out: RUN trained with each of the six
#                                           characters held out in turn (two at a time),
#                                           each fold scored on the pairs onto its held-out
#                                           character, then the summary below
#   scripts/experiments.sh --serve STEPS RUN AS ARGS...  each fold's trained RUN served another
#                                           way (scripts/retrust.py ARGS: --no-trust, --inside X
#                                           --beyond Y, --serve-root-scale false), scored on the
#                                           fold's new pairs as exp-RUN-AS-sSTEPS[-noX]
#   scripts/experiments.sh --summary NAME [MODEL] [--chart OUT.png]  the six-fold table of results exp-NAME[-noX]
#                                           (ratios to copy, targets), and with MODEL (a model
#                                           trained on all six) X Bot <-> Y Bot beside copy
#   RUN: nkn-n1 nkn-n2 nkn-n4 nkn-n8 (each may take modifiers: nkn-n2-seed2, -h256,
#        -lr0.001, -warm100 (-warm0: none), -decay9000 (lr x 0.1 from step 9,000),
#        -fps60 (training rate), -win120 (window),
#        -noadv, -batchdraw, -element, -frame, -nomargin, -paperlr;
#        e.g. nkn-n2-noadv-seed3)
#        residual-unpaired residual-paired residual-legs
#        residual-legs-notraj residual-legs-rootscale residual-legs-rootscale-notraj
#        residual-legs-rootscale-noheight residual-legs-ratios residual-legs-ratios-noprior
# A run's model is build/experiments/models/RUN-sSTEPS (RUN-sSTEPS-noCHARACTER
# when HELD_OUT is not BigVegas). Trains two at a time (each one torch
# thread). Needs a build and the data.
set -euo pipefail
cd "$(dirname "$0")/.."
root=build/experiments
models=$root/models
characters=(Aj Kaya Goblin_m Vampire_m Mremireh_m BigVegas)

# Sets held_out, suffix (of run and result names), known_pairs (a cycle through
# the five trained characters) and new_pairs (each of them onto the held-out one).
hold_out() {
  held_out=$1
  case " ${characters[*]} " in *" $held_out "*) ;; *)
    echo "experiments: HELD_OUT '$held_out' is not one of: ${characters[*]}" >&2; exit 2 ;; esac
  suffix=""
  [ "$held_out" = BigVegas ] || suffix=-no$held_out
  local trained=() c
  for c in "${characters[@]}"; do [ "$c" = "$held_out" ] || trained+=("$c"); done
  known_pairs=() new_pairs=()
  for i in "${!trained[@]}"; do
    known_pairs+=("${trained[$i]}:${trained[$(((i + 1) % ${#trained[@]}))]}")
  done
  for c in "${trained[@]}"; do new_pairs+=("$c:$held_out"); done
}

if [ "${1:-}" = --table ]; then
  for c in "${characters[@]}"; do
    hold_out "$c"
    [ -s "build/results/exp-copy$suffix/scores.jsonl" ] || continue
    args=()
    for f in build/results/exp-*"$suffix"/scores.jsonl; do
      name=${f#build/results/exp-}
      name=${name%/scores.jsonl}
      case $name in copy*|default*|peer-*) continue ;; esac
      if [ -z "$suffix" ]; then case $name in *-no[A-Z]*) continue ;; esac; fi
      args+=(--run "$name=$f")
    done
    echo "## $held_out held out"
    echo
    python3 scripts/results_table.py --copy "build/results/exp-copy$suffix/scores.jsonl" \
      --known "${known_pairs[@]}" --new "${new_pairs[@]}" "${args[@]}"
    echo
  done
  exit 0
fi
hold_out "${HELD_OUT:-BigVegas}"
if [ "${1:-}" = --chart ]; then
  [ $# -eq 3 ] || { sed -n '2,37p' "$0" >&2; exit 2; }
  run=$2 png=$3 spec=$(mktemp --suffix=.json)
  trap 'rm -f "$spec"' EXIT
  python3 scripts/results_table.py --copy "build/results/exp-copy$suffix/scores.jsonl" \
    --known "${known_pairs[@]}" --new "${new_pairs[@]}" \
    --run "$run=build/results/exp-$run/scores.jsonl" --chart "$spec" --chart-run "$run" > /dev/null
  build/bin/retarget chart --spec "$spec" --out "$png"
  exit 0
fi
if [ "${1:-}" = --folds ]; then
  [ $# -eq 3 ] || { sed -n '2,37p' "$0" >&2; exit 2; }
  mkdir -p "$root"
  pids=()
  for c in "${characters[@]}"; do
    HELD_OUT=$c NEW_ONLY=1 "$0" "$2" "$3" > "$root/fold-$3-s$2-$c.log" 2>&1 &
    pids+=($!)
    if [ ${#pids[@]} -ge 2 ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
  done
  for pid in "${pids[@]}"; do wait "$pid"; done
  exec "$0" --summary "$3-s$2"
fi
if [ "${1:-}" = --serve ]; then
  [ $# -ge 5 ] || { sed -n '2,37p' "$0" >&2; exit 2; }
  steps=$2 run=$3 as=$4
  shift 4
  for c in "${characters[@]}"; do
    hold_out "$c"
    trained=$models/$run-s$steps$suffix
    [ -d "$trained" ] || { echo "experiments: $trained not trained yet; fold $c skipped" >&2; continue; }
    version=$(ls "$trained" | sort -n | tail -1)
    served=$run-$as-s$steps$suffix
    python3 scripts/retrust.py "$trained/$version" "$root/served" "$served" "$@" > /dev/null
    scripts/score.sh "$root/served/$served" "exp-$served" "${new_pairs[@]}" > /dev/null
    echo "scored $served"
  done
  exit 0
fi
if [ "${1:-}" = --summary ]; then
  [ $# -ge 2 ] || { sed -n '2,37p' "$0" >&2; exit 2; }
  name=$2 model= chart_png=
  shift 2
  while [ $# -gt 0 ]; do
    case $1 in
      --chart) chart_png=${2:?experiments: --chart needs OUT.png}; shift 2 ;;
      *) model=$1; shift ;;
    esac
  done
  if [ -n "$model" ]; then
    [ -s build/results/exp-copy-xy/scores.jsonl ] ||
      scripts/score.sh copy exp-copy-xy xbot-ybot > /dev/null
    scripts/score.sh "$model" "exp-$name-xy" xbot-ybot > /dev/null
  fi
  if [ -z "$chart_png" ]; then
    exec python3 scripts/folds_table.py --name "$name" --characters "${characters[@]}" ${model:+--xy}
  fi
  spec=$(mktemp --suffix=.json)
  trap 'rm -f "$spec"' EXIT
  python3 scripts/folds_table.py --name "$name" --characters "${characters[@]}" ${model:+--xy} \
    --chart "$spec"
  [ -s "$spec" ] || { echo "experiments: no fold of $name is scored yet: no chart" >&2; exit 1; }
  build/bin/retarget chart --spec "$spec" --out "$chart_png"
  exit 0
fi
[ $# -ge 1 ] || { sed -n '2,37p' "$0" >&2; exit 2; }
steps=$1
shift
runs=("$@")
[ ${#runs[@]} -gt 0 ] || runs=(nkn-n1 nkn-n2 nkn-n4 nkn-n8 residual-unpaired residual-paired)
mkdir -p "$root/configs" "$models"

config_for() {  # run -> JSON config on stdout
  python3 - "$1" "$steps" "$held_out" "$suffix" <<'PY'
import json, sys
run, steps, held, suffix = sys.argv[1], int(sys.argv[2]), sys.argv[3], sys.argv[4]
base = ("configs/cpu.json" if run.startswith("nkn") else
        "configs/residual-legs-cpu.json" if run.startswith("residual-legs") else
        "configs/residual-cpu.json")
c = json.load(open(base))
c.update(model_name="%s-s%d%s" % (run, steps, suffix), steps=steps, held_out_characters=[held],
         checkpoint_interval=max(1, min(steps // 4, 1000)), log_interval=max(1, steps // 20))
if run.startswith("nkn-n"):
    # nkn-nN[-MODIFIER...]: the plain network with mask n = N and these changes.
    parts = run[5:].split("-")
    c["n"] = float(parts[0])
    modifiers = {
        "noadv": dict(adversarial_weight=0),           # the adversarial term off
        "batchdraw": dict(same_skeleton_draw="batch"),  # one A = B draw per batch
        "element": dict(loss_reduction="element"),      # means over every element
        "frame": dict(loss_reduction="frame"),          # NKN's per-frame sums
        "nomargin": dict(discriminator_margin=0),       # D updated every step
        "paperlr": dict(learning_rate=1e-4),            # the paper's rate (50,000 steps)
    }
    for m in parts[1:]:
        if m.startswith("seed"):
            c["seed"] = int(m[4:])
        elif m.startswith("lr"):                    # e.g. lr0.001
            c["learning_rate"] = float(m[2:])
        elif m.startswith("warm") and m[4:].isdigit():  # e.g. warm100
            c["warmup_steps"] = int(m[4:])
        elif m.startswith("decay") and m[5:].isdigit():  # e.g. decay9000: lr x 0.1 from then
            c["learning_rate_decay_step"] = int(m[5:])
        elif m.startswith("fps") and m[3:].isdigit():  # e.g. fps60 (fps0: each file's own)
            c["fps"] = int(m[3:])
        elif m.startswith("win") and m[3:].isdigit():  # training window, frames
            c["window"] = int(m[3:])
        elif m.startswith("h") and m[1:].isdigit():
            c["hidden_size"] = int(m[1:])
        elif m in modifiers:
            c.update(modifiers[m])
        else:
            sys.exit("experiments: unknown modifier '%s' in run '%s' (seedS, hN, lrX, warmN, decayN, fpsN, winN, %s)"
                     % (m, run, ", ".join(modifiers)))
if run == "residual-unpaired":  # the paper's losses on the residual network
    ref = json.load(open("configs/cpu.json"))
    for k in ("learning_rate", "adam_beta1", "adversarial_weight", "same_skeleton_probability"):
        c[k] = ref[k]
    c.update(cycle_weight=1, paired_weight=0)
if run == "residual-legs-notraj":  # residual-legs without the trajectory term
    c.update(trajectory_weight=0)
if run.startswith("residual-legs-rootscale"):  # root travel scaled per skeleton pair
    c.update(root_scale_from_skeletons=True)
if run == "residual-legs-rootscale-notraj":  # ... without the trajectory term
    c.update(trajectory_weight=0)
if run == "residual-legs-rootscale-noheight":  # ... height by copy's rule x the factor alone
    c.update(root_height_head=False)
if run.startswith("residual-legs-ratios"):
    # The root height by copy's rule when served; the decoder's term in training only.
    c.update(serve_root_height_head=False, same_body_width=0.03,
             trust_region={"inside": 0.05, "beyond": 0.3})
if run.startswith("residual-legs-ratios"):  # bounded root scale from body-ratio differences
    c.update(root_scale_from_body_ratios=True, root_scale_bound=0.1, root_scale_prior_weight=1e-3)
if run == "residual-legs-ratios-noprior":
    c.update(root_scale_prior_weight=0)
print(json.dumps(c, indent=1))
PY
}

train() {
  local run=$1 name=$1-s$steps$suffix
  config_for "$run" > "$root/configs/$name.json"
  build/bin/retarget-train --config "$root/configs/$name.json" --data build/data/mixamo \
    --out "$models" > "$root/$name.train.log" 2>&1
  echo "trained $name: $(tail -1 "$root/$name.train.log")"
}

pids=()
for run in "${runs[@]}"; do
  train "$run" &
  pids+=($!)
  if [ ${#pids[@]} -ge 2 ]; then wait "${pids[0]}"; pids=("${pids[@]:1}"); fi
done
for pid in "${pids[@]}"; do wait "$pid"; done

[ -s "build/results/exp-copy$suffix/scores.jsonl" ] ||
  scripts/score.sh copy "exp-copy$suffix" ${known_pairs[@]+"${known_pairs[@]}"} "${new_pairs[@]}" peer-san > /dev/null
# NEW_ONLY=1 (a fold of --folds): only the pairs onto the held-out character.
[ -z "${NEW_ONLY:-}" ] || known_pairs=()
for run in "${runs[@]}"; do
  scripts/score.sh "$models/$run-s$steps$suffix" "exp-$run-s$steps$suffix" ${known_pairs[@]+"${known_pairs[@]}"} "${new_pairs[@]}" \
    ${PEER:+peer-san} > /dev/null
  echo "scored $run-s$steps$suffix"
done
