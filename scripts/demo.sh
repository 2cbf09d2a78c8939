#!/usr/bin/env bash
# The demo, end to end: installs, builds, generates sample characters and motions,
# retargets a walk onto a differently proportioned character with the copy
# baseline, writes BVH and glTF results and scores them. With ../shared/data
# present it also retargets a real Mixamo clip and scores it against Mixamo's own.
set -euo pipefail
cd "$(dirname "$0")/.."
mkdir -p build && scripts/build.sh > build/demo-build.log 2>&1 || { cat build/demo-build.log; exit 1; }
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

echo "== 3. sanity: the same character retargeted onto itself scores 0"
"$bin" apply --source "$demo/procedural/child/jump.bvh" --target "$demo/procedural/child/squat.bvh" \
  --out "$demo/out/jump_on_child.bvh" > /dev/null
"$bin" eval --pred "$demo/out/jump_on_child.bvh" --truth "$demo/procedural/child/jump.bvh" | sed -n 1,6p

if [ -d build/data/mixamo ]; then
  echo "== 4. real data: Mixamo 'Running' from Aj onto BigVegas, scored against Mixamo's own retarget"
  "$bin" apply --source "build/data/mixamo/Aj/Running.bvh" --target build/data/mixamo/rest/BigVegas.bvh \
    --out "$demo/out/running_aj_on_bigvegas.bvh"
  "$bin" eval --pred "$demo/out/running_aj_on_bigvegas.bvh" --truth build/data/mixamo/BigVegas/Running.bvh | sed -n 1,6p
  echo "== 5. real data: onto a glTF character (X Bot), meshes kept, new animation 'retargeted'"
  "$bin" apply --source "build/data/mixamo/Aj/Running.bvh" --target ../shared/data/gltf/Xbot-threejs.glb \
    --out "$demo/out/running_on_xbot.glb"
else
  echo "== (../shared/data not found: skipping the real-data steps)"
fi

echo
echo "results are in $demo/out/:"
ls -1 "$demo/out" | sed 's/^/  /'
