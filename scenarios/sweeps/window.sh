#!/bin/sh
# The sliding window d from 1 (= greedy) to 8 on the paper scenario: cost,
# Σ trace P and gain over round-robin against the look-ahead.
# Run from the repository root: sh scenarios/sweeps/window.sh [OUTDIR]
set -eu
# The binary: $GRIDPOLL, or the release build (cargo build --release).
gridpoll=${GRIDPOLL:-target/release/gridpoll}
out=${1:-sweep-out}
mkdir -p "$out"
exec "$gridpoll" sweep scenarios/paper.toml \
  --set schedule.window=1:8:1 \
  --schedulers round-robin,sliding --runs 2000 \
  --json "$out/window.json" --csv "$out/window.csv" \
  --plot "$out/window.png" --force
