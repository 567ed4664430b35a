#!/usr/bin/env bash
# The fairness table of issue 16 (README.md, "Drivers who are not alike"):
# least action with impatience 0, 0.02 and 0.05 per s against FCFS, on the
# paper's scenario and every scenarios/b3d/*.toml, over a range of seeds;
# every run a real multi-process run (`etiquette sweep`), then one Markdown
# row per scenario and policy from the runs' summary.json files: means over
# the seeds, except the max delay (the largest) and the counts (sums).
#
#   scenarios/b3d/fairness.sh [OUT] [SEEDS]
#       OUT: sweep directories (default runs/fairness); SEEDS: A..B (1..5)
#
# Needs a release build (cargo build --release) and jq; JOBS runs at once
# (default 2); SCENARIOS (names, space-separated, such as "jnc02 jnc06")
# runs only those. 20 runs a scenario: about 80 minutes on the 2-core machine.
set -uo pipefail
cd "$(dirname "$0")/../.."
bin=${ETIQUETTE:-target/release/etiquette}
out=${1:-runs/fairness}
seeds=${2:-1..5}
jobs=${JOBS:-2}
mkdir -p "$out"

# one row: row NAME DIR POLICY LABEL IMPATIENCE
row() {
  local runs=("$2"/*/summary.json)
  if [[ ! -f ${runs[0]} ]]; then
    echo "| \`$1\` | $4 | $5 | failed | | | | | | | | |"
    return
  fi
  jq -rs --arg p "$3" --arg name "$1" --arg lab "$4" --arg imp "$5" '
    def mean(f): [.[] | f | select(. != null)] | if length == 0 then "-" else (add / length * 10 | round / 10) end;
    [.[] | select(.policy == $p)] as $r
    | ($r | group_by(.outcome) | map("\(length) \(.[0].outcome)") | join(", ")) as $outcomes
    | "| `\($name)` | \($lab) | \($imp) | \($outcomes) | \($r | map(.violations) | add) | \($r | map(.completed) | add)/\($r | map(.vehicles) | add) | \($r | mean(.throughput_veh_h) | if type == "number" then round else . end) | \($r | mean(.mean_delay_s)) | \($r | mean(.p95_delay_s)) | \([$r[] | .max_delay_s | select(. != null)] | max // "-" | if type == "number" then (. * 10 | round / 10) else . end) | \($r | [.[] | .mean_batch_length | select(. != null)] | if length == 0 then "-" else (add / length * 100 | round / 100) end) | \($r | length) |"
  ' "${runs[@]}"
}

echo "| scenario | policy | impatience (per s) | outcomes | violations | completed | throughput (veh/h) | mean delay (s) | p95 delay (s) | max delay (s) | mean batch | runs |"
echo "| --- | --- | ---: | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"
for f in scenarios/cross-paper.toml scenarios/b3d/*.toml; do
  n=$(basename "$f" .toml)
  if [[ -n ${SCENARIOS:-} && " $SCENARIOS " != *" $n "* ]]; then
    continue
  fi
  mkdir -p "$out/$n"
  "$bin" sweep "$f" --policy least-action,fcfs --seeds "$seeds" --jobs "$jobs" \
    --out "$out/$n/i0" >"$out/$n/i0.log" 2>&1
  for i in 0.02 0.05; do
    "$bin" sweep "$f" --impatience "$i" --seeds "$seeds" --jobs "$jobs" \
      --out "$out/$n/i$i" >"$out/$n/i$i.log" 2>&1
  done
  row "$n" "$out/$n/i0" least-action "least action" 0
  row "$n" "$out/$n/i0.02" least-action "least action" 0.02
  row "$n" "$out/$n/i0.05" least-action "least action" 0.05
  row "$n" "$out/$n/i0" fcfs FCFS —
done
