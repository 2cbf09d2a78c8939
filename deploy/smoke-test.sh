#!/usr/bin/env bash
# Smoke test of the image (deploy/build-image.sh first), with podman:
#  1. the server container (default command) on a fresh models volume becomes healthy
#     (the image's HEALTHCHECK command) with the model copied in from the image;
#  2. a client container streams a clip and the result has the source's frame count;
#  3. a trainer container writes a new model version into the volume and the running
#     server lists it READY (hot load);
#  4. `podman stop` while a stream is open: the stream finishes, the server exits 0.
# Containers talk over the server container's own loopback (--network container:),
# no bridge. Needs build/data/mixamo (the build unpacks ../shared/data there).
#   deploy/smoke-test.sh [IMAGE]         (default retarget:latest)
set -euo pipefail
cd "$(dirname "$0")/.."
export CONTAINERS_CONF="$PWD/deploy/containers.conf"
image=${1:-retarget:latest}
data=$PWD/build/data/mixamo
clip="Body Jab Cross.bvh"
if [ ! -f "$data/Aj/$clip" ] || [ ! -f "$data/Kaya/$clip" ]; then
  echo "smoke: $data/{Aj,Kaya}/$clip missing (build the project with ../shared/data)" >&2
  exit 1
fi
name=retarget-smoke-$$
volume=$name-models
work=$(mktemp -d)
chmod 777 "$work"   # the containers run as uid 10001
cleanup() {
  # One at a time (podman rm stops at a missing name); -v: the anonymous /models
  # volume of a container that mounted none.
  for c in "$name-client" "$name-train" "$name"; do
    podman rm -f -v --ignore "$c" > /dev/null 2>&1 || true
  done
  podman volume rm -f "$volume" > /dev/null 2>&1 || true
  rm -rf "$work"
}
trap cleanup EXIT
trap "exit 1" INT TERM   # so that a timeout still cleans up
fail() {
  echo "smoke: FAILED: $*" >&2
  echo "---- server log" >&2
  podman logs "$name" 2>&1 | tail -40 >&2 || true
  exit 1
}
t0=$(date +%s)
step() { echo "smoke [$(( $(date +%s) - t0 ))s] $*"; }
client() { podman exec "$name" retarget-client --server 127.0.0.1:50051 "$@"; }
cp "$data/Aj/$clip" "$work/source.bvh"
cp "$data/Kaya/$clip" "$work/target.bvh"
cp deploy/smoke-train.json "$work/train.json"

step "server: $image, default command, models volume $volume"
podman volume create "$volume" > /dev/null
if [ -z "$(podman run --rm --no-healthcheck --network none "$image" ls /models)" ]; then
  # The repository has no models/ yet: seed the volume with a tiny "default" model,
  # so that the rest still runs (and say so: the image serves nothing on its own).
  echo "smoke: WARNING: the image has no default model (no models/ in the repository);" \
       "seeding the volume with a tiny one"
  sed 's/"model_name": "smoke"/"model_name": "default"/' deploy/smoke-train.json > "$work/seed.json"
  podman run --rm --no-healthcheck --network none -v "$volume:/models" -v "$data:/data:ro" \
    -v "$work/seed.json:/config/train.json:ro" "$image" \
    retarget-train --config /config/train.json --data /data --out /models > "$work/seed.txt" 2>&1 ||
    { tail -20 "$work/seed.txt"; fail "seeding trainer"; }
fi
# Without systemd podman logs that it cannot put the health check on a timer: expected.
podman run -d --name "$name" --network none -v "$volume:/models" "$image" > /dev/null \
  2> "$work/run.err" || { cat "$work/run.err" >&2; fail "podman run"; }
grep -v "unable to get systemd connection" "$work/run.err" >&2 || true
for i in $(seq 1 120); do
  # The image's HEALTHCHECK command, run by podman (no systemd timer needed).
  if podman healthcheck run "$name" > /dev/null 2>&1; then break; fi
  [ "$(podman inspect "$name" --format '{{.State.Running}}')" = true ] || fail "server exited"
  [ "$i" -lt 120 ] || fail "not healthy after 60 s"
  sleep 0.5
done
client health
client models | tee "$work/models-before.txt"
grep -q "READY" "$work/models-before.txt" || fail "no READY model from the image"
model=$(head -1 "$work/models-before.txt")

step "client container: stream $clip (Aj -> Kaya) with model $model"
podman run --rm --no-healthcheck --name "$name-client" --network "container:$name" -v "$work:/work" "$image" \
  retarget-client --server 127.0.0.1:50051 stream --model "$model" \
  --source /work/source.bvh --target /work/target.bvh --out /work/out.bvh | tee "$work/stream.txt" ||
  fail "stream"
sent=$(sed -n 's/^streaming \([0-9]*\) frames.*/\1/p' "$work/stream.txt")
got=$(sed -n 's/^wrote .*: \([0-9]*\) frames.*/\1/p' "$work/stream.txt")
in_file=$(sed -n 's/^Frames:[[:space:]]*\([0-9]*\).*/\1/p' "$work/source.bvh")
out_file=$(sed -n 's/^Frames:[[:space:]]*\([0-9]*\).*/\1/p' "$work/out.bvh")
[ -n "$sent" ] && [ "$sent" = "$got" ] && [ "$in_file" = "$out_file" ] ||
  fail "frames: sent '$sent', answered '$got', source file '$in_file', result file '$out_file'"
echo "smoke: $out_file frames retargeted onto the target's $(grep -c -E 'JOINT|ROOT' "$work/out.bvh") joints"

step "trainer container: deploy/smoke-train.json into the models volume"
podman run --rm --no-healthcheck --name "$name-train" --network none -v "$volume:/models" \
  -v "$data:/data:ro" -v "$work/train.json:/config/train.json:ro" "$image" \
  retarget-train --config /config/train.json --data /data --out /models > "$work/train.txt" 2>&1 ||
  { tail -20 "$work/train.txt"; fail "trainer"; }
grep "^model:" "$work/train.txt"
for i in $(seq 1 60); do
  client models > "$work/models-after.txt"
  if awk '/^smoke$/ {m=1; next} /^[^ ]/ {m=0} m && /READY/ {found=1} END {exit !found}' \
      "$work/models-after.txt"; then break; fi
  [ "$i" -lt 60 ] || { cat "$work/models-after.txt"; fail "the server did not load smoke"; }
  sleep 0.5
done
cat "$work/models-after.txt"

step "podman stop during an open stream: drains, exits 0"
podman run -d --no-healthcheck --name "$name-client" --network "container:$name" -v "$work:/work" "$image" \
  retarget-client --server 127.0.0.1:50051 stream --model smoke --fps 30 \
  --source /work/source.bvh --target /work/target.bvh > /dev/null
sleep 1.5
podman stop -t 30 "$name" > /dev/null 2> "$work/stop.err" || { cat "$work/stop.err" >&2; fail "podman stop"; }
grep -v "unable to get systemd connection" "$work/stop.err" >&2 || true
code=$(podman inspect "$name" --format '{{.State.ExitCode}}')
podman logs "$name" 2>&1 | grep -E "draining|stopped" || true
[ "$code" = 0 ] || fail "server exit code $code after podman stop"
client_code=$(podman wait "$name-client")
podman logs "$name-client" | tail -3
[ "$client_code" = 0 ] || fail "the stream open at stop failed (exit $client_code)"
step "passed"
