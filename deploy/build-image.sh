#!/usr/bin/env bash
# Builds the CPU image with podman (deploy/Dockerfile), compiler cache in a build-time volume.
#   deploy/build-image.sh [--prebuilt BIN_DIR] [TAG]          (default retarget:latest)
# --prebuilt: the image gets BIN_DIR's retarget-server, -server-main, -client and -train
# (a host build on Debian 12, e.g. build/bin; debug info stripped) instead of compiling
# them in its build stage. CI uses it: the build stage cannot reuse the host build's
# objects when the two are on different Debian point releases (deploy/Dockerfile).
# RETARGET_IMAGE_CCACHE: the ccache folder mounted at /ccache; default: the host's own
# (`ccache -k cache_dir`), so the image build reuses the objects of a host build of the
# same sources (CMakeLists.txt maps the checkout path away; DEVELOPERS.md, "Containers").
set -euo pipefail
cd "$(dirname "$0")/.."
export CONTAINERS_CONF="$PWD/deploy/containers.conf"
binaries=(retarget-server retarget-server-main retarget-client retarget-train)
prebuilt=
if [ "${1:-}" = --prebuilt ]; then
  prebuilt=${2:?"--prebuilt needs the folder of the built binaries (e.g. build/bin)"}
  shift 2
fi
tag=${1:-retarget:latest}
build_args=()
if [ -n "$prebuilt" ]; then
  # deploy/prebuilt is in the build context (.dockerignore leaves out build*/).
  rm -rf deploy/prebuilt
  mkdir -p deploy/prebuilt
  trap 'rm -rf deploy/prebuilt' EXIT
  for b in "${binaries[@]}"; do
    if [ ! -x "$prebuilt/$b" ]; then
      echo "build-image: $prebuilt/$b is missing (build the project first)" >&2
      exit 1
    fi
    strip --strip-debug -o "deploy/prebuilt/$b" "$prebuilt/$b"
  done
  build_args=(--target prebuilt)
fi
if [ -z "${RETARGET_IMAGE_CCACHE:-}" ] && command -v ccache > /dev/null; then
  RETARGET_IMAGE_CCACHE=$(ccache -k cache_dir)
  max_size=$(ccache -k max_size)
fi
ccache_dir=${RETARGET_IMAGE_CCACHE:-/var/cache/retarget/image-ccache}
mkdir -p "$ccache_dir"
# --format docker keeps HEALTHCHECK (OCI images have no such field); --network host:
# apt in the build stage reaches the mirror without a podman bridge.
nice -n 5 podman build --format docker --pull=never --network host \
  -v "$ccache_dir:/ccache" --build-arg "CCACHE_MAXSIZE=${max_size:-5.0G}" "${build_args[@]}" \
  -f deploy/Dockerfile -t "$tag" .
podman image inspect "$tag" --format 'deploy/build-image: {{.Id}} {{.Size}} bytes' | cut -c1-120
