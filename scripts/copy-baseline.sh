#!/usr/bin/env bash
# Scores the copy baseline on the shared data (docs/RESULTS.md was made with it):
# Mixamo validation motions for several character pairs, and peer-san (Aj -> BigVegas)
# beside the SAN peer's own outputs. Needs a build (scripts/build.sh) and ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
bin=build/bin/retarget
data=build/data
out=build/results/copy
[ -d "$data/mixamo" ] || { echo "copy-baseline: $data/mixamo missing (build with ../shared/data present)" >&2; exit 1; }

pairs=("Aj Kaya" "Aj BigVegas" "Kaya Goblin_m" "BigVegas Mremireh_m" "Goblin_m Vampire_m" "Vampire_m Aj")
echo "| source -> target | pairs | windows | local MSE | global MSE | normalised | foot skate |"
echo "|---|---|---|---|---|---|---|"
row() {  # label json
  python3 - "$1" "$2" <<'PY'
import json, sys
label, s = sys.argv[1], json.loads(sys.argv[2])
f = lambda k: "%.3f +- %.3f" % tuple(s[k])
print(f"| {label} | {s['pairs']} | {s['windows']} | {f('local_mse')} | {f('global_mse')} | {f('norm')} | {f('skate')} |")
PY
}
while IFS= read -r motion; do motion=${motion%$'\r'}; [ -n "$motion" ] && validation+=("${motion%.bvh}"); done < "$data/mixamo/validation_motions.txt"
for pair in "${pairs[@]}"; do
  read -r src tgt <<<"$pair"
  dir="$out/${src}_to_${tgt}"
  mkdir -p "$dir"
  for motion in "${validation[@]}"; do
    [ -f "$data/mixamo/$src/$motion.bvh" ] || continue
    "$bin" apply --method copy --source "$data/mixamo/$src/$motion.bvh" \
      --target "$data/mixamo/rest/$tgt.bvh" --out "$dir/$motion.bvh" > /dev/null
  done
  row "$src -> $tgt (validation motions)" "$("$bin" eval --pred "$dir" --truth "$data/mixamo/$tgt" --json 2>/dev/null)"
done

peer="$data/peer-san"
mkdir -p "$out/peer-san"
for f in "$peer"/input/*.bvh; do
  name=$(basename "$f")
  "$bin" apply --method copy --source "$f" --target "$peer/target/$name" --out "$out/peer-san/$name" > /dev/null
done
row "peer-san Aj -> BigVegas, copy" "$("$bin" eval --pred "$out/peer-san" --truth "$peer/target" --json 2>/dev/null)"
row "peer-san Aj -> BigVegas, SAN results/" "$("$bin" eval --pred "$peer/results" --truth "$peer/target" --json 2>/dev/null)"
