#!/usr/bin/env bash
# Builds the CPU image with podman (deploy/Dockerfile), compiler cache in a build-time volume.
#   deploy/build-image.sh [TAG]          (default retarget:latest)
# RETARGET_IMAGE_CCACHE: the ccache folder mounted at /ccache; default: the host's own
# (`ccache -k cache_dir`), so the image build reuses the objects of a host build of the
# same sources (CMakeLists.txt maps the checkout path away; DEVELOPERS.md, "Containers").
set -euo pipefail
cd "$(dirname "$0")/.."
export CONTAINERS_CONF="$PWD/deploy/containers.conf"
tag=${1:-retarget:latest}
if [ -z "${RETARGET_IMAGE_CCACHE:-}" ] && command -v ccache > /dev/null; then
  RETARGET_IMAGE_CCACHE=$(ccache -k cache_dir)
  max_size=$(ccache -k max_size)
fi
ccache_dir=${RETARGET_IMAGE_CCACHE:-/var/cache/retarget/image-ccache}
mkdir -p "$ccache_dir"
# --format docker keeps HEALTHCHECK (OCI images have no such field); --network host:
# apt in the build stage reaches the mirror without a podman bridge.
nice -n 5 podman build --format docker --pull=never --network host \
  -v "$ccache_dir:/ccache" --build-arg "CCACHE_MAXSIZE=${max_size:-5.0G}" -f deploy/Dockerfile -t "$tag" .
podman image inspect "$tag" --format 'deploy/build-image: {{.Id}} {{.Size}} bytes' | cut -c1-120
