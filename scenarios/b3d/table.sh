#!/usr/bin/env bash
# The B3D table of scenarios/README.md: every scenarios/b3d/*.toml run in
# full (its own duration and seed) under least action and under FCFS, each a
# real multi-process run, then one Markdown row per scenario from the two
# summary.json files: every cell is "least action / FCFS".
#
#   scenarios/b3d/table.sh [OUT]     (OUT: run directories, default runs/b3d-table)
#
# Needs a release build (cargo build --release) and jq. The two policies of
# one scenario run side by side (two cores); the whole table took 109 s at
# `704caed` on the 2-core machine. A run that disagrees exits 1 and still
# writes its summary; a run that fails to produce one shows as "failed".
set -uo pipefail
cd "$(dirname "$0")/../.."
bin=${ETIQUETTE:-target/release/etiquette}
out=${1:-runs/b3d-table}
mkdir -p "$out"

# field of a summary.json, rounded: num FILE EXPR DIGITS
num() { jq -r "($2) as \$x | if \$x == null then \"-\" else (\$x * pow(10; $3) | round / pow(10; $3)) end" "$1"; }
both() { echo "$(num "$1" "$3" "$4") / $(num "$2" "$3" "$4")"; }

echo "| scenario | vehicles | throughput (veh/h) | mean delay (s) | mean batch | completed | violations | pairwise agreement | deadlocks |"
echo "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
for f in scenarios/b3d/*.toml; do
  n=$(basename "$f" .toml)
  "$bin" run "$f" --policy least-action --out "$out/$n" >"$out/$n.log" 2>&1 &
  "$bin" run "$f" --policy fcfs --out "$out/$n-fcfs" >"$out/$n-fcfs.log" 2>&1 &
  wait
  la="$out/$n/summary.json"
  fc="$out/$n-fcfs/summary.json"
  if [[ -f $la && -f $fc ]]; then
    echo "| \`$n\` | $(jq .vehicles "$la") | $(both "$la" "$fc" .throughput_veh_h 0) | $(both "$la" "$fc" .mean_delay_s 1) | $(both "$la" "$fc" .mean_batch_length 2) | $(both "$la" "$fc" .completed 0) | $(both "$la" "$fc" .violations 0) | $(both "$la" "$fc" .pairwise_agreement 3) | $(both "$la" "$fc" .deadlocks 0) |"
  else
    echo "| \`$n\` | failed | | | | | | | |"
  fi
done
