#!/usr/bin/env bash
# Scores one retargeting method on the shared data: for each pair, every
# validation motion (build/data/mixamo/validation_motions.txt) of SRC is
# retargeted onto TGT's rest skeleton and scored against TGT's own clip;
# "peer-san" scores Aj -> BigVegas on peer-san/input against peer-san/target.
#
#   scripts/score.sh METHOD NAME PAIR...
#     METHOD  copy, or a model path (MODELS_DIR/<name>[/<version>])
#     NAME    results go to build/results/NAME/<pair>/ and build/results/NAME/scores.jsonl
#     PAIR    SRC:TGT (e.g. Aj:Kaya), peer-san, or xbot-ybot (two bodies outside the six:
#             Mixamo's 'dance' and 'dance1' on X Bot and Y Bot, ../shared/data/gltf, both
#             directions; each row is one clip's windows, MSEs in m2)
#   APPLY_ARGS  extra flags for every `retarget apply` (e.g. "--contacts off")
#
# Prints one markdown row per pair (local/global MSE, normalised error, foot
# skate, contact slide, foot penetration: mean +- SE over 120-frame windows, as
# `retarget eval`).
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 3 ] || { sed -n '2,14p' "$0" >&2; exit 2; }
method=$1 name=$2
shift 2
bin=build/bin/retarget
data=build/data
out=build/results/$name
[ -d "$data/mixamo" ] || { echo "score: $data/mixamo missing (unpack ../shared/data first: scripts/build.sh)" >&2; exit 1; }
if [ "$method" = copy ]; then
  how=(--method copy)
else
  [ -d "$method" ] || { echo "score: model '$method' does not exist" >&2; exit 1; }
  how=(--model "$method")
fi
# shellcheck disable=SC2206  # word splitting is the point
how+=(${APPLY_ARGS:-})
mkdir -p "$out"
: > "$out/scores.jsonl"

validation=()
while IFS= read -r motion; do
  motion=${motion%$'\r'}
  [ -n "$motion" ] && validation+=("${motion%.bvh}")
done < "$data/mixamo/validation_motions.txt"

record() {  # pair-label eval-json
  python3 - "$1" "$2" "$method" "$out/scores.jsonl" <<'PY'
import json, sys
label, s, method, path = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3], sys.argv[4]
with open(path, "a") as f:
    f.write(json.dumps({"pair": label, "method": method, "scores": s}) + "\n")
g = lambda k: "%.3f +- %.3f" % tuple(s[k])
print(f"| {label} | {s['pairs']} | {s['windows']} | {g('local_mse')} | {g('global_mse')} | {g('norm')} | {g('skate')} | {g('slide')} | {g('penetration')} |")
PY
}

for pair in "$@"; do
  if [ "$pair" = peer-san ]; then
    peer=$data/peer-san
    dir=$out/peer-san
    rm -rf "$dir"
    for f in "$peer"/input/*.bvh; do  # each input has its own target skeleton file
      "$bin" apply "${how[@]}" --source "$f" --target "$peer/target/$(basename "$f")" \
        --out "$dir/$(basename "$f")" > /dev/null
    done
    record "peer-san Aj -> BigVegas" "$("$bin" eval --pred "$dir" --truth "$peer/target" --json 2>/dev/null)"
    continue
  fi
  if [ "$pair" = xbot-ybot ]; then
    gltf=../shared/data/gltf/xbot-ybot-dance
    [ -f "$gltf/Xbot.glb" ] || { echo "score: $gltf missing" >&2; exit 1; }
    mkdir -p "$out/xbot-ybot"
    for direction in Xbot:Ybot Ybot:Xbot; do
      src=${direction%%:*} tgt=${direction#*:}
      for clip in dance dance1; do
        result=$out/xbot-ybot/${src}_to_${tgt}_$clip.glb
        # REF is the target file itself: apply uses its skeleton only; the result keeps
        # REF's animations first and adds 'retargeted', which is what is scored.
        "$bin" apply "${how[@]}" --source "$gltf/$src.glb" --source-animation "$clip" \
          --target "$gltf/$tgt.glb" --out "$result" > /dev/null
        record "$src -> $tgt $clip" "$("$bin" eval --pred "$result" --pred-animation retargeted \
          --truth "$gltf/$tgt.glb" --truth-animation "$clip" --trim --json 2>/dev/null)"
      done
    done
    continue
  fi
  src=${pair%%:*} tgt=${pair#*:}
  [ -d "$data/mixamo/$src" ] && [ -f "$data/mixamo/rest/$tgt.bvh" ] ||
    { echo "score: unknown pair '$pair' (want SRC:TGT of $data/mixamo)" >&2; exit 2; }
  dir=$out/${src}_to_${tgt}
  # One apply over a folder of the validation clips: the model loads once per pair.
  picked=$(mktemp -d)
  for motion in "${validation[@]}"; do
    [ -f "$data/mixamo/$src/$motion.bvh" ] && ln -s "$PWD/$data/mixamo/$src/$motion.bvh" "$picked/"
  done
  rm -rf "$dir"
  "$bin" apply "${how[@]}" --source "$picked" --target "$data/mixamo/rest/$tgt.bvh" --out "$dir" > /dev/null
  rm -rf "$picked"
  record "$src -> $tgt" "$("$bin" eval --pred "$dir" --truth "$data/mixamo/$tgt" --json 2>/dev/null)"
done
