#!/usr/bin/env bash
# Regenerates README.md's "Results": `balance compare --paper` on the recovery and push
# scenarios at 1 kHz and 10 kHz, tables spliced into README.md between its
# `<!-- compare:ID:begin/end -->` markers, metrics and plots kept in docs/results/ID/.
# Lockstep runs are deterministic: rerunning this changes nothing unless the code did.
#
#   scripts/results.sh            # from the repository root; about 15 s after the build
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --release --quiet
for scenario in recovery push; do
  for rate in 1000 10000; do
    id="$scenario-$((rate / 1000))k"
    out="docs/results/$id"
    rm -rf "$out"
    target/release/balance compare --paper --scenario "$scenario" --rate-hz "$rate" \
      --out "$out" --no-rrd --readme README.md --section "$id" > /dev/null
    # The trajectories are large and reproducible: keep the tables and the plots only.
    rm -rf "$out/runs"
  done
done
echo "results.sh: README.md and docs/results/ regenerated"
