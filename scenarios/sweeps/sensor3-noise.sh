#!/bin/sh
# Sensor 3's noise variance R_3 (the paper's 2.0) from 0.25 to 4: how much the
# tree search gains over round-robin as the noisy sensor gets worse.
# Run from the repository root: sh scenarios/sweeps/sensor3-noise.sh [OUTDIR]
# sensors[2] is the third [[sensors]] entry: paths count from 0, like the
# scenario errors. Quote the --set value so the shell does not glob the brackets.
set -eu
# The binary: $GRIDPOLL, or the release build (cargo build --release).
gridpoll=${GRIDPOLL:-target/release/gridpoll}
out=${1:-sweep-out}
mkdir -p "$out"
exec "$gridpoll" sweep scenarios/paper.toml \
  --set 'sensors[2].R[0][0]=0.25,0.5,1,2,3,4' \
  --schedulers round-robin,greedy,sliding-d5 --runs 2000 \
  --json "$out/sensor3-noise.json" --csv "$out/sensor3-noise.csv" \
  --plot "$out/sensor3-noise.png" --force
