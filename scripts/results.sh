#!/usr/bin/env bash
# Produces every table of docs/RESULTS.md: `scripts/results.sh [OUT]` (default runs/results).
# --resume continues a run a crash cut short (and starts a fresh one). Each `tsnav eval` uses the
# running system (`tsnav up`) or brings one up on this machine for its run.
set -euo pipefail
out="${1:-runs/results}"
mkdir -p "$out"
for split in val_unseen rxr_val_unseen test; do
  tsnav eval --split "$split" --stages now --out "$out/$split-now" --resume
  tsnav eval --split "$split" --stages forward,now --out "$out/$split-forward-now" --resume
  tsnav eval --split "$split" --stages forward,now,backward --out "$out/$split-full" --resume
done
tsnav eval --split val_unseen --agent random --out "$out/val_unseen-random" --resume
tsnav eval --split val_unseen --agent oracle --out "$out/val_unseen-oracle" --resume
for split in val_unseen rxr_val_unseen test; do
  tsnav report "$out/$split-now" "$out/$split-forward-now" "$out/$split-full" \
    --out "$out/$split.md" --plot "$out/$split.png"
done
tsnav report "$out/val_unseen-random" "$out/val_unseen-full" "$out/val_unseen-oracle" --out "$out/baselines.md"
