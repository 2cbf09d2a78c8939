#!/bin/sh
# stream_bench's model, clip, connection and reload flags: a model folder
# without a version, a --source without --target, a negative --connections, a
# --reload-write that is neither before nor during and a missing clip file
# each exit non-zero naming the problem, before any server starts,
# and leave no work folder behind.
#   stream_bench_refused_test.sh STREAM_BENCH SCRATCH_DIR
bench=$1 scratch=$2
rm -rf "$scratch" && mkdir -p "$scratch/models/empty"
before=$(ls -d /tmp/stream_bench.* 2>/dev/null | wc -l)
expect() {  # message, then the flags
  want=$1
  shift
  out=$("$bench" --short "$@" 2>&1)
  rc=$?
  echo "$out"
  [ "$rc" -ne 0 ] || { echo "FAIL: exit status 0 for $*"; exit 1; }
  echo "$out" | grep -qF -e "$want" || { echo "FAIL: no '$want' for $*"; exit 1; }
  if echo "$out" | grep -q "streams for"; then echo "FAIL: streams ran for $*"; exit 1; fi
}
expect "--model-from: $scratch/models/empty: no complete checkpoint version" --model-from "$scratch/models/empty"
expect "--source and --target go together" --source "$scratch/walk.bvh"
expect "--connections: bad value '-1'" --connections -1
expect "--reload-write: before or during, not 'sometimes'" --reload-write sometimes
expect "cannot open BVH file '$scratch/walk.bvh'" --source "$scratch/walk.bvh" \
  --target "$scratch/body.bvh"
after=$(ls -d /tmp/stream_bench.* 2>/dev/null | wc -l)
[ "$after" -le "$before" ] || { echo "FAIL: a /tmp/stream_bench.* work folder was left"; exit 1; }
rm -rf "$scratch"
echo "ok"
