#!/usr/bin/env bash
# Regenerate every experiment of docs/results.md (CSV, JSON summary and PNGs in docs/images/results/).
# ONLY=default runs just the three experiments of graspkit's default run (feasibility, best-known, anytime).
#
#   GRASPKIT_SHARED=/path/to/shared bash scripts/reproduce.sh          # the modest setting used in the docs
#   GRASPKIT_SHARED=/path/to/shared FULL=1 bash scripts/reproduce.sh   # the paper's setting (100 runs each)
#
# Interrupted? Run it again: every experiment resumes from its CSV. To start afresh, delete the CSVs.
# Extra arguments are passed to every `graspkit experiment` call (e.g. --workers 4).
set -euo pipefail
: "${GRASPKIT_SHARED:?set GRASPKIT_SHARED to the directory holding meshes/}"
here="$(cd "$(dirname "$0")/.." && pwd)"
G="${GRASPKIT:-$here/.venv/bin/graspkit}"
[ -x "$G" ] || G="$(command -v graspkit)"
M="$GRASPKIT_SHARED/meshes"
MESHES=("$M/bunny.off" "$M/dinopet.off" "$M/octopus.off" "$M/stanford-bunny.obj")
OUT="${OUT:-$here/docs/images/results}"
# runs per setting: levels, complexity, neighborhood, sampling, contacts; heuristic: sets of 20 kmeans starts
if [ "${FULL:-0}" = 1 ]; then
  RL=100; RC=100; RN=100; RS=100; RM=100; RH=5; CONTACTS=3,4,5
else
  # modest: what docs/results.md shows (2 shared cores, about 45 minutes)
  RL=20; RC=20; RN=3; RS=6; RM=8; RH=1; CONTACTS=3,4
fi
mkdir -p "$OUT"
# graspkit's default run (issue 11): feasibility on every shared mesh, seeds 0-49; best known; anytime
ALL=("$M/bunny.off" "$M/stanford-bunny.obj" "$M/dinopet.off" "$M/octopus.off" "$M/cow.off" "$M/teapot.off"
     "$M/genustwo.off" "$M/holyplate.off" "$M/torus30x30.off")
"$G" experiment feasibility "${ALL[@]}" --runs 50 --out "$OUT" "$@"
"$G" experiment best-known "${ALL[@]:0:6}" --runs 20 --out "$OUT" "$@"
"$G" experiment anytime "$M/bunny.off" "$M/stanford-bunny.obj" "$M/octopus.off" --runs 4 --out "$OUT" "$@"
[ "${ONLY:-}" = default ] && exit 0
"$G" experiment neighbors "${MESHES[@]}" --out "$OUT" "$@"
"$G" experiment complexity "${MESHES[@]}" --runs "$RC" --out "$OUT" "$@"
"$G" experiment levels "${MESHES[@]}" --runs "$RL" --out "$OUT" "$@"
"$G" experiment heuristic "${MESHES[@]}" --runs "$RH" --out "$OUT" "$@"
"$G" experiment sampling "${MESHES[@]}" --runs "$RS" --out "$OUT" "$@"
"$G" experiment neighborhood "${MESHES[@]}" --runs "$RN" --out "$OUT" "$@"
"$G" experiment contacts "${MESHES[@]}" --runs "$RM" --contacts "$CONTACTS" --out "$OUT" "$@"
