#!/usr/bin/env bash
# The benchmarks of bench/ in one command. Builds nothing: it runs build/bin/*.
#   scripts/bench.sh           streaming (N = 1..96 streams at 120 fps, 10 s each; the
#                              server pinned to CPU 0 and the load generator, one event
#                              loop, to CPU 1), a perf profile of the server at 48
#                              streams, hot reload under 48 streams, overload (twice the
#                              most streams served with <= 1 % dropped for 10 s, then
#                              back, with and without skipping late frames), the in-process
#                              step, torch x OpenBLAS thread settings at 48 streams (all
#                              with the server's default precision), the streams again
#                              on shared cores and with fp32 GRUs, the same streams
#                              with the shipped model (newest models/default), over one
#                              connection and as one stage (StreamStage, both models up
#                              to saturation), the transport's floor (echo-server),
#                              training speed;
#                              prints the tables and writes them into docs/BENCHMARKS.md
#                              (between its bench:begin/end markers; the notes stay) and
#                              the latency-vs-streams chart, docs/images/latency-vs-streams.png
#   scripts/bench.sh --short   a few seconds of the streaming bench (N = 1, 8, reload
#                              under 8; the random model, then the shipped one) and nothing
#                              written: CI runs it so it cannot rot.
#                              Fails when the bench breaks, never on timing.
# Arguments after the mode go to stream_bench (e.g. --seconds 10, --server-arg --max-wait-us
# --server-arg 1000). Environment: BENCH_BIN (build/bin), BENCH_DATA (build/data/mixamo),
# BENCH_OUT (docs/BENCHMARKS.md), BENCH_TRAIN_STEPS (cpu config, 40),
# BENCH_TRAIN_STEPS_PAPER (paper config, 20), BENCH_TRAIN=0 to skip training, BENCH_MODEL
# (models/default: the model folder whose newest version is benched as shipped).
set -euo pipefail
cd "$(dirname "$0")/.."

mode=full
if [ "${1:-}" = "--short" ]; then
  mode=short
  shift
fi
bin=${BENCH_BIN:-build/bin}
data=${BENCH_DATA:-build/data/mixamo}
out_doc=${BENCH_OUT:-docs/BENCHMARKS.md}
train_steps=${BENCH_TRAIN_STEPS:-40}
train_steps_paper=${BENCH_TRAIN_STEPS_PAPER:-20}
log_every=5  # training steps per logged interval; the first interval is warm-up

for tool in stream_bench retarget-server; do
  if [ ! -x "$bin/$tool" ]; then
    echo "bench: $bin/$tool is missing; build it first (cmake --build --preset default)" >&2
    exit 1
  fi
done

tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

load() { cut -d' ' -f1-3 /proc/loadavg; }
cores=$(nproc)
cpu_model=$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo | head -1)
build_type=$(sed -n 's/^CMAKE_BUILD_TYPE:[A-Z]*=//p' "$bin/../CMakeCache.txt" 2>/dev/null || true)
commit=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
load_start=$(load)

{
  echo "Run $(date -u '+%Y-%m-%d %H:%M UTC'), commit $commit"
  echo
  echo "- Machine: $cores cores, ${cpu_model:-unknown CPU}, $(awk '/MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo)"
  echo "- Build: ${build_type:-unknown} ($bin)"
  echo "- Threads: OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-unset}," \
       "OMP_NUM_THREADS=${OMP_NUM_THREADS:-unset}; the server's and the bench's own settings are" \
       "in the tables' headings"
  echo "- Load average (1/5/15 min) at the start: $load_start"
  echo
} > "$tmp/header.md"

echo "bench: streaming ($mode)" >&2
# Pinned: the server on CPU 0 and the load generator (one event loop) on CPU 1,
# so neither takes the other's time; the same streams shared follow, for
# comparison. One core: shared only.
pinned=()
[ "$cores" -ge 2 ] && pinned=(--server-cpus 0 --client-cpus 1)
stream_args=("$@")
if [ "$mode" = short ]; then
  stream_args=(--short "${pinned[@]}" "${stream_args[@]}")
else
  stream_args=(--seconds 10 --sweep-threads 48 --profile-streams 48 --overload-streams auto
               "${pinned[@]}" "${stream_args[@]}")
fi
# stream_bench ARGS... into OUT (markdown); a failure shows what it wrote and
# stops the bench with WHAT (the benchmark is broken, not slow).
stream_bench_to() {  # OUT WHAT ARGS...
  local out=$1 what=$2
  shift 2
  if ! "$bin/stream_bench" "$@" --markdown "$out" > /dev/null; then
    [ -f "$out" ] && cat "$out"
    echo "bench: $what FAILED (the benchmark is broken, not slow)" >&2
    exit 1
  fi
}
# Appends FILE to the streaming tables under "## TITLE", its headings one level down.
append_section() {  # TITLE FILE
  { echo; echo "## $1"; echo; sed 's/^### /#### /' "$2"; } >> "$tmp/stream.md"
}
stream_bench_to "$tmp/stream.md" "stream_bench" "${stream_args[@]}"

# The latency-vs-streams picture (docs/images/latency-vs-streams.png, full runs only): p50
# and p99 of the first streams table, on a log axis, the 120 fps frame period dashed.
latency_chart() {  # stream.md out.png
  awk -F'|' '
    /^\| streams \| offered/ { table = 1; next }
    table && /^\|---/ { next }
    table && /^\|/ { gsub(/ /, ""); rows[n++] = sprintf("{\"label\": \"%s\", \"values\": [%s, %s]}", $2, $7, $8); next }
    table { exit }
    END {
      printf "{\"title\": \"Latency of answered frames against live 120 fps streams (ms)\", "
      printf "\"series\": [\"p50\", \"p99\"], \"log_scale\": true, \"reference\": 8.33, \"groups\": ["
      for (i = 0; i < n; ++i) printf "%s%s", (i ? ", " : ""), rows[i]
      print "]}"
    }' "$1" > "$tmp/latency-chart.json"
  "$bin/retarget" chart --spec "$tmp/latency-chart.json" --out "$2" > /dev/null
}
if [ "$mode" = full ]; then
  latency_chart "$tmp/stream.md" "$(dirname "$out_doc")/images/latency-vs-streams.png"
fi

# The model users get (the newest version of models/default, or BENCH_MODEL), the
# same way: a trained network of its own size instead of the random paper-size
# one above, streaming a real character's clip onto another when the data is
# there. The short run proves the bench can serve and reload it.
shipped_dir=${BENCH_MODEL:-models/default}
echo "bench: streaming the shipped model, the newest version in $shipped_dir ($mode)" >&2
shipped_args=(--model-from "$shipped_dir" --streams 1,16,32,48,64,96 --seconds 10)
[ "$mode" = short ] && shipped_args=(--short --model-from "$shipped_dir")
# Real characters when the data is there (every joint of theirs in every frame, both ways).
shipped_clip="the procedural walk"
clip_args=()
if [ -f "$data/Aj/Sitting Drinking.bvh" ] && [ -f "$data/Kaya/Sitting Drinking.bvh" ]; then
  clip_args=(--source "$data/Aj/Sitting Drinking.bvh" --target "$data/Kaya/Sitting Drinking.bvh")
  shipped_clip="Aj's Sitting Drinking onto Kaya"
fi
shipped_args+=("${clip_args[@]}")
stream_bench_to "$tmp/stream-shipped.md" "stream_bench --model-from $shipped_dir" \
  "${shipped_args[@]}" "${pinned[@]}" "$@"
if [ "$mode" = full ]; then
  append_section "The shipped model: the newest version in $shipped_dir, $shipped_clip (the same bench)" \
    "$tmp/stream-shipped.md"
  # A stage whose performers all come from one machine: every stream over one
  # connection (HTTP/2 multiplexes them), the same model and clip.
  echo "bench: streaming the shipped model over one connection" >&2
  stream_bench_to "$tmp/stream-one-connection.md" "stream_bench --connections 1" \
    --model-from "$shipped_dir" --streams 16,32,48,64 --seconds 10 "${clip_args[@]}" \
    --reload-streams 0 --connections 1 "${pinned[@]}" "$@"
  append_section "The shipped model, every stream over one connection (a stage sending its performers from one machine)" \
    "$tmp/stream-one-connection.md"
  # The stage as one StreamStage call: every performer's frame of a tick in one
  # message, their answers in one back, so the transport's cost is a tick's,
  # not a frame's. The shipped model and the paper-size one, up to saturation.
  echo "bench: the shipped and the paper-size model as one stage (StreamStage)" >&2
  stream_bench_to "$tmp/stream-stage-shipped.md" "stream_bench --stage --model-from $shipped_dir" \
    --model-from "$shipped_dir" --streams 16,48,96,192 --seconds 10 "${clip_args[@]}" \
    --reload-streams 0 --stage "${pinned[@]}" "$@"
  append_section "The shipped model as one stage (StreamStage: every performer's frame of a tick in one message each way)" \
    "$tmp/stream-stage-shipped.md"
  stream_bench_to "$tmp/stream-stage.md" "stream_bench --stage" \
    --streams 16,48,96,128,192 --seconds 10 --reload-streams 0 --stage "${pinned[@]}" "$@"
  append_section "The paper-size model as one stage (the first bench's model and walk, StreamStage)" \
    "$tmp/stream-stage.md"
fi

# The floor under "outside step": echo-server (bench/echo_server.cc) carries the
# same streams, the same clip and connection, and answers every frame with a
# fixed one of the same size: no model, no features, no step. Its CPU per frame
# is what gRPC costs to carry a frame in and its answer out on this machine.
if [ "$mode" = full ] && [ -x "$bin/echo-server" ]; then
  echo "bench: the transport's floor (echo-server)" >&2
  stream_bench_to "$tmp/stream-echo.md" "stream_bench --server-bin echo-server" \
    --server-bin "$bin/echo-server" --model-from "$shipped_dir" --streams 16,32,48,64 \
    --seconds 10 "${clip_args[@]}" --reload-streams 0 --connections 1 "${pinned[@]}" "$@"
  { echo; echo "## The transport's floor: the same streams over one connection, answered by echo-server (no model)"
    echo
    echo "echo-server speaks the Stream protocol and answers every frame with a fixed frame of the"
    echo "target's joints ($shipped_clip): its \"server CPU ms/frame\" is gRPC's cost to carry a frame"
    echo "in and its answer out, the floor under retarget-server's \"outside step ms/frame\" above."
    awk '/^### Streams at/ { p = 1 } p && /^Server RSS/ { exit } p' "$tmp/stream-echo.md" |
      sed 's/^### /#### /'; } >> "$tmp/stream.md"
fi

# The same streams unpinned: server and load generator on every core.
if [ "$mode" = full ] && [ ${#pinned[@]} -gt 0 ]; then
  echo "bench: streaming, shared cores (comparison)" >&2
  stream_bench_to "$tmp/stream-shared.md" "stream_bench (shared cores)" \
    --seconds 10 --reload-streams 0 "$@"
  { echo; echo "## Comparison: the same streams on shared cores (nothing pinned)"; echo
    awk '/^### Streams at/ { p = 1 } p && /^Server RSS/ { exit } p' "$tmp/stream-shared.md" |
      sed 's/^### /#### /'; } >> "$tmp/stream.md"
fi

# The same streams with float32 GRUs, for comparison (the run above uses the
# server's default, --precision auto: bf16 on a CPU with native bf16).
if [ "$mode" = full ]; then
  echo "bench: streaming with --precision fp32 (comparison)" >&2
  stream_bench_to "$tmp/stream-fp32.md" "stream_bench --precision fp32" \
    --precision fp32 --reload-streams 0 --streams 1,16,48,96 "${pinned[@]}" "$@"
  append_section "Comparison: the same bench with --precision fp32 (float32 GRUs)" "$tmp/stream-fp32.md"
fi

# Foot planting's cost per frame of a stream (in-process, one core).
if [ -x "$bin/foot_planting_bench" ]; then
  min_time=1
  [ "$mode" = short ] && min_time=0.05
  if ! "$bin/foot_planting_bench" --benchmark_min_time="$min_time" --benchmark_format=json \
      > "$tmp/planting.json"; then
    echo "bench: foot_planting_bench FAILED" >&2
    exit 1
  fi
  {
    echo
    echo "### Foot planting per frame (FootPlanter::Step on a walk; target: under 50 us)"
    echo
    echo "| target joints | us per frame |"
    echo "|---:|---:|"
    jq -r '.benchmarks[] | "| \(.joints) | \((.real_time / 10 | round) / 100) |"' "$tmp/planting.json"
  } >> "$tmp/stream.md"
fi

# Training speed: a few dozen steps of each config, from the trainer's own log
# (steps/s over each log interval, TrainStep only), skipping the first interval.
train_row() {  # config steps
  local config=$1 steps=$2 name
  name=$(basename "$config" .json)
  jq --argjson steps "$steps" --argjson every "$log_every" \
    '.steps = $steps | .log_interval = $every | .checkpoint_interval = $steps
     | .validation_windows = 4 | .model_name = "bench-train"' "$config" > "$tmp/$name.json"
  local started=$SECONDS
  if ! "$bin/retarget-train" --config "$tmp/$name.json" --data "$data" --out "$tmp/models-$name" \
      > "$tmp/train-$name.log" 2>&1; then
    tail -20 "$tmp/train-$name.log" >&2
    echo "bench: retarget-train FAILED on $config" >&2
    return 1
  fi
  local wall=$(( SECONDS - started ))
  local device
  device=$(sed -n 's/^training .* on \([^ ]*\)$/\1/p' "$tmp/train-$name.log" | head -1)
  jq -rs --arg name "$name" --arg device "$device" --argjson every "$log_every" --argjson wall "$wall" '
    [.[] | select(.steps_per_s != null and .step > $every)] as $rows
    | ($rows | length * $every) as $steps
    | ($rows | map($every / .steps_per_s) | add) as $seconds
    | "| \($name) | \($device) | \($steps) | \(($steps / $seconds * 100 | round) / 100) | \(1000 * $seconds / $steps | round) | \($wall) |"' \
    "$tmp/models-$name/bench-train/train_log.jsonl"
}

if [ "$mode" = full ] && [ "${BENCH_TRAIN:-1}" != 0 ]; then
  if [ ! -d "$data" ]; then
    echo "bench: $data is missing (the unpacked shared Mixamo data); BENCH_TRAIN=0 skips training" >&2
    exit 1
  fi
  echo "bench: training speed" >&2
  {
    echo
    echo "### Training ($data, batch 16, window 60; steps timed after a $log_every-step warm-up)"
    echo
    echo "| config | device | steps timed | steps/s | s per 1,000 steps | wall s (load + steps + checkpoint) |"
    echo "|---|---|---:|---:|---:|---:|"
    train_row configs/cpu.json "$train_steps"
    train_row configs/paper.json "$train_steps_paper"
    echo
    echo "Hidden size x layers: cpu.json $(jq -r '"\(.hidden_size) x \(.layers), threads \(.threads)"' configs/cpu.json);" \
         "paper.json $(jq -r '"\(.hidden_size) x \(.layers), threads \(.threads)"' configs/paper.json)."
  } > "$tmp/train.md"
fi

{
  cat "$tmp/header.md" "$tmp/stream.md"
  [ -f "$tmp/train.md" ] && cat "$tmp/train.md"
  echo
  echo "Load average (1/5/15 min) at the end: $(load)"
} > "$tmp/tables.md"
cat "$tmp/tables.md"

if [ "$mode" = full ]; then
  mkdir -p "$(dirname "$out_doc")"
  if [ -f "$out_doc" ] && grep -q '^<!-- bench:begin -->$' "$out_doc"; then
    awk -v tables="$tmp/tables.md" '
      /^<!-- bench:begin -->$/ { print; while ((getline line < tables) > 0) print line; skip = 1; next }
      /^<!-- bench:end -->$/ { skip = 0 }
      !skip { print }' "$out_doc" > "$tmp/doc.md"
  else
    {
      echo "# Benchmarks"
      echo
      echo "Written by \`scripts/bench.sh\` (bench/); the tables between the markers are replaced"
      echo "on every run, the rest is kept."
      echo
      echo "<!-- bench:begin -->"
      cat "$tmp/tables.md"
      echo "<!-- bench:end -->"
    } > "$tmp/doc.md"
  fi
  cp "$tmp/doc.md" "$out_doc"
  echo "bench: wrote $out_doc" >&2
fi
