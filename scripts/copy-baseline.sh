#!/usr/bin/env bash
# Scores the copy baseline on the shared data (docs/RESULTS.md was made with it):
# Mixamo validation motions for several character pairs, and peer-san (Aj -> BigVegas)
# beside the SAN peer's own outputs. Needs a build (scripts/build.sh) and ../shared/data.
set -euo pipefail
cd "$(dirname "$0")/.."
echo "| source -> target | pairs | windows | local MSE | global MSE | normalised | foot skate |"
echo "|---|---|---|---|---|---|---|"
scripts/score.sh copy copy Aj:Kaya Aj:BigVegas Kaya:Goblin_m BigVegas:Mremireh_m \
  Goblin_m:Vampire_m Vampire_m:Aj peer-san
peer=build/data/peer-san
python3 - "$(build/bin/retarget eval --pred "$peer/results" --truth "$peer/target" --json 2>/dev/null)" <<'PY'
import json, sys
s = json.loads(sys.argv[1])
g = lambda k: "%.3f +- %.3f" % tuple(s[k])
print(f"| peer-san Aj -> BigVegas, SAN results/ | {s['pairs']} | {s['windows']} | {g('local_mse')} | {g('global_mse')} | {g('norm')} | {g('skate')} |")
PY
