#!/usr/bin/env bash
# Re-measure the figures of README.md's "What the default scene gives" and "What the
# post-grasp framework gives" on the lock's engine: the commands, in order, each output
# kept under $OUT/logs/ (a step whose log ends in "done" is skipped when run again).
# About 3 hours on an idle 2-core machine, most of it recording (s8 alone: 8000 grasps).
#
#   bash bench/readme_figures.sh [OUT]        (default: sessions)
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"
OUT="${1:-sessions}"
GL=.venv/bin/grasplog
mkdir -p "$OUT/logs" runs

step() {  # step NAME COMMAND...: run once, log stdout and stderr, time it
  local name="$1"; shift
  local log="$OUT/logs/$name.log"
  if [ -f "$log" ] && tail -n 1 "$log" | grep -q '^done'; then return; fi
  echo "== $name: $*" >&2
  local t0; t0=$(date +%s)
  "$@" > "$log" 2>&1
  echo "done in $(( $(date +%s) - t0 )) s: $*" >> "$log"
}

again() {  # --resume for a session or run that an interrupted step left behind
  if [ -f "$1/session.json" ]; then echo --resume; fi
}

# sessions: 1000 grasps of seeds 7, 11 and 13 (13: recorded after every design choice)
for seed in 7 11 13; do
  step "record_s$seed" $GL record --grasps 1000 --seed "$seed" --out "$OUT/s$seed" -q \
    $(again "$OUT/s$seed")
  step "info_s$seed" $GL info "$OUT/s$seed" --auc
done
step vision_s7 $GL vision "$OUT/s7" -q
# Table I and the information curve (held-out), two seeds; s7's policy on s11
step replay_s7 $GL replay "$OUT/s7" --abort-points 1,2,4,8,16,32,64 --compare
step replay_s11 $GL replay "$OUT/s11" --abort-points 1,2,4,8,16
step replay_s11_with_s7 $GL replay "$OUT/s11" --thresholds "$OUT/s7/derived/replay" \
  --out "$OUT/s11/derived/replay_s7"
step replay_s13 $GL replay "$OUT/s13" --abort-points 4,16
# live abort and retry (seed 3): the policy tuned with the abort motion's R = 0.206 T
step replay_s7_r206 $GL replay "$OUT/s7" --abort-cost 0.206 --abort-points 1,2,4,8,16 \
  --out "$OUT/s7/derived/replay_r206"
P="$OUT/s7/derived/replay_r206"
for n in 1 4 16; do
  step "live_n$n" $GL run --policy "$P" --abort-points "$n" --successes 200 --seed 3 \
    --out "runs/r3_n$n" -q $(again "runs/r3_n$n")
done
step live_seq_n1 $GL run --policy "$P" --abort-points 1 --bin sequential --successes 150 \
  --seed 3 --out runs/r3_seq_n1 -q $(again runs/r3_seq_n1)
step live_seq_n4 $GL run --policy "$P" --abort-points 4 --bin sequential --successes 150 \
  --seed 3 --out runs/r3_seq_n4 -q $(again runs/r3_seq_n4)
# the post-grasp stage of the live loop: models of s7 + s11, 100 placed markers each
step postgrasp_s7s11 $GL postgrasp run "$OUT/s7" "$OUT/s11" --out "$OUT/pg_s7s11" -q
for n in 1 4; do
  for th in 0 0.5; do
    step "live_place_n${n}_th$th" $GL run --policy "$P" --abort-points "$n" --task place \
      --task-threshold "$th" --postgrasp "$OUT/pg_s7s11" --successes 100 --seed 3 \
      --out "runs/t3_n${n}_th$th" -q $(again "runs/t3_n${n}_th$th")
  done
done
# scale: 8000 grasps in one session (the 20-minute target; keep the machine idle), then
# the paper-sized post-grasp run on it (NO_SCALE=1 stops before them)
if [ -n "${NO_SCALE:-}" ]; then exit 0; fi
step record_s8 $GL record --grasps 8000 --seed 8 --out "$OUT/s8" -q $(again "$OUT/s8")
step postgrasp_s8 $GL postgrasp run "$OUT/s8" -q
echo "figures: $OUT/logs/" >&2
