#!/bin/sh
# Packet loss on sensor 3 from 0 to 50 %: the paper scenario plus one
# packet_loss event (a copy in OUTDIR; scenarios/paper.toml is not touched),
# swept over the event's probability events[0].p.
# Run from the repository root: sh scenarios/sweeps/packet-loss.sh [OUTDIR]
set -eu
# The binary: $GRIDPOLL, or the release build (cargo build --release).
gridpoll=${GRIDPOLL:-target/release/gridpoll}
out=${1:-sweep-out}
mkdir -p "$out"
scenario="$out/paper-loss.toml"
cat scenarios/paper.toml - > "$scenario" <<'TOML'

[[events]]
kind = "packet_loss"
sensor = 3
p = 0.2
at = 1
TOML
exec "$gridpoll" sweep "$scenario" \
  --set 'events[0].p=0:0.5:0.1' \
  --schedulers round-robin,greedy,sliding-d5 --runs 2000 \
  --json "$out/packet-loss.json" --csv "$out/packet-loss.csv" \
  --plot "$out/packet-loss.png" --force
