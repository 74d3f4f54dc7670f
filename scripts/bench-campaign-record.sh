#!/usr/bin/env bash
# Runs per minute of a free-run campaign whose runs record every file (`[campaign] record =
# "files"`) against the default, where they record only their report.json: RUNS crane runs
# (config/crane.toml, STEPS steps each, seeds 1..RUNS, --jobs JOBS), the two campaigns
# interleaved, PAIRS times. It prints each campaign's wall time and runs per minute, the
# medians and their ratio, and the load average before and after.
#
#   scripts/bench-campaign-record.sh [PAIRS] [RUNS] [STEPS] [JOBS]   (defaults: 3 100 500 2)
#
# The campaign folders go under target/bench-campaign-record/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${1:-3}
runs=${2:-100}
steps=${3:-500}
jobs=${4:-2}
cargo build --release --workspace >/dev/null
bin="$PWD/target/release/rt-runner"
work="$PWD/target/bench-campaign-record"
rm -rf "$work"
mkdir -p "$work"
trap 'rm -rf "$work"' EXIT
seeds=$(seq -s, 1 "$runs")
for variant in files report; do
    record=""
    [ "$variant" = files ] && record='record = "files"'
    cat >"$work/$variant.toml" <<TOML
[campaign]
name = "bench-$variant"
base = "$PWD/config/crane.toml"
seeds = [$seeds]
mode = "free-run"
$record
[[set]]
name = "crane"
cycle = { steps = $steps }
[[scenario]]
name = "nominal"
TOML
done
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for pair in $(seq 1 "$pairs"); do
    for variant in files report; do
        out="$work/out-$variant"
        start=$(date +%s.%N)
        "$bin" campaign "$work/$variant.toml" --jobs "$jobs" --out "$out" >"$work/$variant.log"
        end=$(date +%s.%N)
        du=$(du -sb "$out/runs" | cut -f1)
        echo "$variant $start $end $du" >>"$work/times"
        rm -rf "$out"
        awk -v p="$pair" -v v="$variant" -v s="$start" -v e="$end" -v d="$du" \
            'BEGIN { printf "pair %d, %s: %.2f s, %d bytes of run folders\n", p, v, e - s, d }'
    done
done
python3 - "$work/times" "$runs" "$jobs" <<'PY'
import statistics, sys
times, runs, jobs = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
walls = {"files": [], "report": []}
for line in open(times):
    v, start, end, _ = line.split()
    walls[v].append(float(end) - float(start))
med = {v: statistics.median(w) for v, w in walls.items()}
for v in ("files", "report"):
    per_min = [60 * runs / w for w in walls[v]]
    print(f"record {v:6}: median {med[v]:.2f} s = {60 * runs / med[v]:.0f} runs per minute "
          f"(each: {', '.join(f'{r:.0f}' for r in per_min)}), --jobs {jobs}")
print(f"report-only runs per minute / every file: {med['files'] / med['report']:.2f}")
PY
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
