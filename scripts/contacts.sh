#!/usr/bin/env bash
# Foot planting's figures in docs/RESULTS.md ("Feet that stay planted"): every
# method scored with `retarget apply --contacts off` and `on` on the six pairs of
# the validation motions, peer-san and X Bot <-> Y Bot (copy and the default
# model), and on each held-out fold (the pairs onto the held-out character: copy,
# and the fold's model as the default serves it, where one was trained:
# scripts/experiments.sh --folds / --serve), then the tables of on / off.
# Needs a build and ../shared/data; about 25 minutes on 2 cores.
#   scripts/contacts.sh          score everything, then print the tables
#   scripts/contacts.sh --table  only the tables, from the results already there
# Do not build while it runs: the build re-unpacks build/data when an archive is newer.
set -euo pipefail
cd "$(dirname "$0")/.."
score=1
[ "${1:-}" = --table ] && score=0
tmp_chart=$(mktemp --suffix=.json)
trap 'rm -f "$tmp_chart"' EXIT
six="Aj:Kaya Aj:BigVegas Kaya:Goblin_m BigVegas:Mremireh_m Goblin_m:Vampire_m Vampire_m:Aj peer-san"
both() {  # METHOD NAME PAIR...: NAME-off and NAME-on
  local method=$1 name=$2
  shift 2
  [ "$score" = 1 ] || return 0
  for c in off on; do APPLY_ARGS="--contacts $c" scripts/score.sh "$method" "$name-$c" "$@" > /dev/null; done
}
both copy ft-copy $six
both models/default ft-default $six
both copy ft-xy-copy xbot-ybot
args=(--label copy --off ft-copy-off --on ft-copy-on --copy ft-copy-off
      --label "default model" --off ft-default-off --on ft-default-on --copy ft-copy-off
      --label "copy, X Bot <-> Y Bot" --off ft-xy-copy-off --on ft-xy-copy-on --copy ft-xy-copy-off)
chars=(Aj BigVegas Goblin_m Kaya Mremireh_m Vampire_m)
for held in "${chars[@]}"; do
  pairs=()
  for c in "${chars[@]}"; do [ "$c" = "$held" ] || pairs+=("$c:$held"); done
  both copy "ft-fold-copy-no$held" "${pairs[@]}"
  args+=(--label "copy, fold $held" --off "ft-fold-copy-no$held-off" --on "ft-fold-copy-no$held-on"
         --copy "ft-fold-copy-no$held-off")
  model=build/experiments/served/residual-legs-ratios-copyroot-s2000-no$held
  if [ -d "$model" ]; then
    both "$model" "ft-fold-model-no$held" "${pairs[@]}"
    args+=(--label "model, fold $held" --off "ft-fold-model-no$held-off"
           --on "ft-fold-model-no$held-on" --copy "ft-fold-copy-no$held-off")
  fi
done
# The picture in docs/RESULTS.md: copy and the default model on the six pairs and peer-san.
python3 scripts/contacts_table.py "${args[@]}" --chart "$tmp_chart" --chart-label copy \
  --chart-label "default model"
if build/bin/retarget chart --spec "$tmp_chart" --out docs/images/contacts-on-off.png > /dev/null; then
  echo
  echo "(wrote docs/images/contacts-on-off.png)"
fi
