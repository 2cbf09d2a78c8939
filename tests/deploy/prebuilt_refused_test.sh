#!/bin/sh
# deploy/build-image.sh --prebuilt DIR with DIR lacking the binaries: exit non-zero
# with an error naming the missing binary, before any podman step, and no
# deploy/prebuilt left in the checkout.   prebuilt_refused_test.sh SOURCE_DIR DIR
src=$1 dir=$2
out=$("$src/deploy/build-image.sh" --prebuilt "$dir" 2>&1)
rc=$?
echo "$out"
[ "$rc" -ne 0 ] || { echo "FAIL: exit status 0"; exit 1; }
echo "$out" | grep -q "$dir/retarget-server is missing (build the project first)" ||
  { echo "FAIL: no error naming the missing binary"; exit 1; }
if echo "$out" | grep -q "STEP"; then echo "FAIL: podman ran"; exit 1; fi
[ ! -e "$src/deploy/prebuilt" ] || { echo "FAIL: deploy/prebuilt left behind"; exit 1; }
echo "ok"
