#!/usr/bin/env bash
# The demo, end to end: installs, builds, generates sample characters and motions,
# retargets a walk onto a differently proportioned character with the copy
# baseline, writes BVH and glTF results and scores them, then starts
# retarget-server on models/ (the project's model `default`), streams the walk
# through `retarget-client stream` like a live capture, writes the result and
# stops the server with SIGTERM. With ../shared/data present it also retargets
# a real Mixamo clip and scores it against Mixamo's own.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ -z "$(ls -d models/default/*/ 2>/dev/null)" ]; then
  echo "demo: models/default/<version>/ is missing: the server step needs the project's" >&2
  echo "demo: default model (or put a retarget-train version folder there)" >&2
  exit 1
fi
echo "== 0. install and build (scripts/build.sh; the whole log: build/demo-build.log)"
echo "   a first build compiles LibTorch code for 15-25 minutes on 2 cores; later ones take seconds"
mkdir -p build
# The build's own progress, about every 5 % of its steps, and apt's and CMake's stage lines.
set +e
scripts/build.sh 2>&1 | tee build/demo-build.log | awk '
  /^\[[0-9]+\/[0-9]+\]/ { split(substr($1, 2), n, "/"); pct = int(100 * n[1] / n[2]);
                           if (pct >= shown + 5 || n[1] == n[2]) { shown = pct;
                             printf "   build: %d of %d steps (%d %%)\n", n[1], n[2], pct; fflush() } ; next }
  /^install-deps|^-- Configuring done|^-- Build files/ { print "   " $0; fflush() }'
build_status=${PIPESTATUS[0]}
set -e
if [ "$build_status" -ne 0 ]; then tail -40 build/demo-build.log; echo "demo: the build failed (build/demo-build.log)" >&2; exit 1; fi
bin=build/bin/retarget
demo=build/demo
rm -rf "$demo" && mkdir -p "$demo/out"

echo "== 1. procedural sample data (the project's own, no external files)"
"$bin" generate --out "$demo/procedural" --frames 240 --fps 30

echo "== 2. retarget 'average' walk onto the 'short_legs' character (copy baseline)"
"$bin" apply --method copy --source "$demo/procedural/average/walk.bvh" \
  --target "$demo/procedural/short_legs/walk.bvh" --out "$demo/out/walk_on_short_legs.bvh"
"$bin" apply --method copy --source "$demo/procedural/average/walk.bvh" \
  --target "$demo/procedural/short_legs/walk.bvh" --out "$demo/out/walk_on_short_legs.glb"

echo "== 3. sanity: the same character retargeted onto itself scores 0 (the default model leaves a body of the source's own proportions to copy)"
"$bin" apply --source "$demo/procedural/child/jump.bvh" --target "$demo/procedural/child/squat.bvh" \
  --out "$demo/out/jump_on_child.bvh" > /dev/null
"$bin" eval --pred "$demo/out/jump_on_child.bvh" --truth "$demo/procedural/child/jump.bvh" | sed -n 1,7p

echo "== 4. the server: retarget-server on models/, the walk streamed through retarget-client"
server_log="$demo/server.log"
build/bin/retarget-server --models models --listen 127.0.0.1:0 --metrics-listen "" \
  2> "$server_log" &
server_pid=$!
stop_server() { kill "$server_pid" 2> /dev/null || true; }
trap stop_server EXIT
address=""
for _ in $(seq 1 300); do  # the port is logged once it listens (port 0 picks a free one)
  port=$(sed -n 's/.*listening on port \([0-9]*\).*/\1/p' "$server_log")
  if [ -n "$port" ] && build/bin/retarget-client --server "127.0.0.1:$port" health > /dev/null 2>&1; then
    address="127.0.0.1:$port"
    break
  fi
  kill -0 "$server_pid" 2> /dev/null || break
  sleep 0.1
done
if [ -z "$address" ]; then
  cat "$server_log" >&2
  echo "demo: retarget-server did not become ready" >&2
  exit 1
fi
build/bin/retarget-client --server "$address" models
build/bin/retarget-client --server "$address" stream --model default \
  --source "$demo/procedural/average/walk.bvh" --target "$demo/procedural/short_legs/walk.bvh" \
  --out "$demo/out/walk_on_short_legs_server.bvh"
kill -TERM "$server_pid"
trap - EXIT
server_status=0
wait "$server_pid" || server_status=$?
if [ "$server_status" -ne 0 ]; then
  cat "$server_log" >&2
  echo "demo: retarget-server exited $server_status after SIGTERM (expected 0)" >&2
  exit 1
fi
echo "retarget-server stopped cleanly (exit 0)"

if [ -d build/data/mixamo ]; then
  echo "== 5. real data: Mixamo 'Running' from Aj onto BigVegas, scored against Mixamo's own retarget"
  "$bin" apply --source "build/data/mixamo/Aj/Running.bvh" --target build/data/mixamo/rest/BigVegas.bvh \
    --out "$demo/out/running_aj_on_bigvegas.bvh"
  "$bin" eval --pred "$demo/out/running_aj_on_bigvegas.bvh" --truth build/data/mixamo/BigVegas/Running.bvh | sed -n 1,7p
  echo "== 6. real data: onto a glTF character (X Bot), meshes kept, new animation 'retargeted'"
  "$bin" apply --source "build/data/mixamo/Aj/Running.bvh" --target ../shared/data/gltf/Xbot-threejs.glb \
    --out "$demo/out/running_on_xbot.glb"
else
  echo "== (../shared/data not found: skipping the real-data steps)"
fi

echo
echo "results are in $demo/out/:"
ls -1 "$demo/out" | sed 's/^/  /'
