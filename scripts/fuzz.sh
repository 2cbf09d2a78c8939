#!/usr/bin/env bash
# Fuzzes every parser with libFuzzer (preset fuzz, clang 14; fuzz/README.md). Seeds are
# made at run time in a temp folder, never stored in the repository: heads of shared BVH
# files, the shared separate-JSON glTF, a small GLB the project writes itself, joint maps,
# the shipped training configs, a manifest the trainer writes, the fuzzer's own requests.
#
#   scripts/fuzz.sh [--time S | --runs N] [--corpus DIR] [FUZZER...]
#     --time S      each fuzzer runs S seconds (default 20: CI's smoke run)
#     --runs N      each fuzzer runs N inputs instead (fuzz/README.md: N = 1,000,000)
#     --corpus DIR  keep each corpus in DIR/<fuzzer> (default: a temp folder, removed)
#     FUZZER        bvh gltf joint_map manifest config session_request (default: all)
#
# One line per fuzzer: executions, seconds, corpus files, coverage (libFuzzer's cov and
# ft), peak RSS. A crash, sanitizer report, leak or timeout prints the fuzzer's log and
# exits 1. Needs the default build (seeds: build/bin/retarget, retarget-train) and
# ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
limit=(-max_total_time=20) corpus=""
fuzzers=()
while [ $# -gt 0 ]; do
  case $1 in
    --time) limit=(-max_total_time="$2"); shift 2 ;;
    --runs) limit=(-runs="$2"); shift 2 ;;
    --corpus) corpus=$2; shift 2 ;;
    bvh|gltf|joint_map|manifest|config|session_request) fuzzers+=("$1"); shift ;;
    *) sed -n '2,17p' "$0" >&2; exit 2 ;;
  esac
done
[ ${#fuzzers[@]} -gt 0 ] || fuzzers=(bvh gltf joint_map manifest config session_request)
shared=../shared/data
for needed in build/bin/retarget build/bin/retarget-train "$shared/gltf/SimpleSkinning.gltf"; do
  [ -e "$needed" ] || { echo "fuzz: $needed is missing (scripts/build.sh, ../shared/data)" >&2; exit 1; }
done

cmake --preset fuzz > /dev/null
cmake --build --preset fuzz --target "${fuzzers[@]/%/_fuzzer}" > /dev/null

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
seeds=$work/seeds
for fuzzer in bvh gltf joint_map manifest config session_request; do mkdir -p "$seeds/$fuzzer"; done
for f in "$shared/bvh/pirouette.bvh" "$shared/bvh/bandai/dataset-1_bow_active_001.bvh"; do
  head -c 20000 "$f" > "$seeds/bvh/$(basename "$f")"
done
cp "$shared/gltf/SimpleSkinning.gltf" "$seeds/gltf/"
build/bin/retarget generate --out "$work/procedural" --frames 3 > /dev/null
build/bin/retarget apply --method copy --source "$work/procedural/average/walk.bvh" \
  --target "$work/procedural/tall/walk.bvh" --out "$seeds/gltf/walk.glb" > /dev/null
printf '{"Hips": "Hips", "LeftUpLeg": "LeftUpLeg"}' > "$seeds/joint_map/partial.json"
printf '{"Head": "NoSuchJoint"}' > "$seeds/joint_map/unknown.json"
cp configs/cpu.json configs/paper.json configs/residual-cpu.json "$seeds/config/"
# A manifest as the trainer writes it: one step of a tiny model on the procedural clips.
printf '{"model_name": "seed", "hidden_size": 8, "layers": 1, "batch_size": 2, "window": 2,
  "steps": 1, "characters": ["average", "tall"], "validation_windows": 1,
  "validation_window": 2}' > "$work/seed_config.json"
printf 'walk.bvh\n' > "$work/procedural/validation_motions.txt"
build/bin/retarget-train --config "$work/seed_config.json" --data "$work/procedural" \
  --out "$work/models" > "$work/seed_train.log" 2>&1 || { cat "$work/seed_train.log" >&2; exit 1; }
cp "$work"/models/seed/*/manifest.json "$seeds/manifest/"
build-fuzz/bin/session_request_fuzzer --write-seeds "$seeds/session_request"

for fuzzer in "${fuzzers[@]}"; do
  dir=${corpus:-$work/corpus}/$fuzzer
  mkdir -p "$dir"
  log=$work/$fuzzer.log
  started=$(date +%s)
  if ! "build-fuzz/bin/${fuzzer}_fuzzer" "$dir" "$seeds/$fuzzer" "${limit[@]}" -max_len=20000 \
      -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 > "$log" 2>&1; then
    tail -40 "$log" >&2
    echo "fuzz: the $fuzzer fuzzer found a crash, leak or timeout" >&2
    exit 1
  fi
  stat() { grep -E "^stat::$1:" "$log" | awk '{print $2}'; }
  coverage=$(grep -E "^#[0-9]+.*(DONE|cov:)" "$log" | tail -1 | grep -oE "cov: [0-9]+ ft: [0-9]+" || true)
  echo "$fuzzer: $(stat number_of_executed_units) executions in $(( $(date +%s) - started )) s," \
    "corpus $(find "$dir" -type f | wc -l) files, ${coverage:-cov: ?}, peak RSS $(stat peak_rss_mb) MB"
done
