#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds, tests and runs with.
#   scripts/install-deps.sh [GROUP ...]    groups: build test fuzz runtime
# No group: build test fuzz (a developer machine, CI). The container image's build
# stage takes `build`, its runtime stage `runtime` (deploy/Dockerfile).
# Idempotent: does nothing when all are present. Needs root (or sudo).
set -euo pipefail

# To build the binaries (retarget, retarget-server, retarget-client, retarget-train).
build=(
  build-essential cmake ninja-build ccache pkg-config git python3
  libabsl-dev libglm-dev libtinygltf-dev nlohmann-json3-dev
  libtorch-dev libopenblas0-pthread
  libgrpc++-dev protobuf-compiler-grpc libprotobuf-dev protobuf-compiler
  libcpp-httplib-dev
)
# Tests, benchmarks, the Python client's tests, the manifest test (python3-yaml).
test=(
  libgtest-dev libgmock-dev libbenchmark-dev
  python3-grpcio python3-protobuf python3-yaml
  jq linux-perf  # scripts/bench.sh (perf: its profile of the server)
  libcairo2-dev libwebp-dev  # retarget preview (built only when found; webp: its animation)
)
# The fuzz preset.
fuzz=(clang-14 libclang-rt-14-dev)
# What the built binaries load at run time (the image's runtime stage): the shared
# libraries they link (objdump -p | NEEDED) and OpenBLAS, which LibTorch calls.
runtime=(
  libtorch1.13 libopenblas0-pthread
  libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623
  libcpp-httplib0.11 libtinygltf2d
)

groups=("$@")
[ ${#groups[@]} -gt 0 ] || groups=(build test fuzz)
packages=()
for g in "${groups[@]}"; do
  case "$g" in
    build) packages+=("${build[@]}") ;;
    test) packages+=("${test[@]}") ;;
    fuzz) packages+=("${fuzz[@]}") ;;
    runtime) packages+=("${runtime[@]}") ;;
    *) echo "install-deps: unknown group '$g' (build test fuzz runtime)" >&2; exit 2 ;;
  esac
done

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install-deps: all ${#packages[@]} packages present"
  exit 0
fi

sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
echo "install-deps: installing ${missing[*]}"
"${sudo_cmd[@]}" apt-get update -qq
DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
