#!/usr/bin/env bash
# Installs dependencies, configures and builds (preset "default" -> build/).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-deps.sh
cmake --preset default
cmake --build --preset default
