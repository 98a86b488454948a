#!/usr/bin/env bash
# The main job on a built-in default: set up, record a short session, replay it
# (Section V: fit the abort models, choose the cut-offs, print Table I), run the vision
# system on its frames, a small post-grasp run (second paper: belief, task trials in
# MuJoCo recorded as MCAP, Eq. 3 decisions, Fig. 4 plots), and write a Rerun
# recording of it.  Usage: bash scripts/demo.sh [OUT_DIR]   (default: sessions/demo)
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
export MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT="${1:-sessions/demo}"
GL=.venv/bin/grasplog
if [ -f "$OUT/session.json" ]; then
  $GL record --out "$OUT" --resume
else
  $GL record --grasps 80 --seed 7 --out "$OUT"
fi
$GL info "$OUT"
$GL vision "$OUT" -q
$GL replay "$OUT" --abort-points 1,2,4,8,16 --bootstrap 300
$GL postgrasp run "$OUT" --sensing 100 --trials 100 --validation 10 -q
# live abort and retry with the replay's recommended policy (a short run); redone every
# time, since its policy is the replay just run
rm -rf "$OUT/runs/live"
$GL run --policy "$OUT/derived/replay" --successes 3 --seed 3 --out "$OUT/runs/live" -q
$GL report "$OUT" --figures "$OUT/derived/figures"
if $GL view --help >/dev/null 2>&1; then
  $GL view "$OUT" --save "$OUT/derived/session.rrd"
  echo "open it with: .venv/bin/rerun $OUT/derived/session.rrd"
fi
