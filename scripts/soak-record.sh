#!/usr/bin/env bash
# Ring drops of a recorded run under load: the crane demo (config/crane.toml) at 10 kHz
# (--period-us 100) for MINUTES minutes, recording every step as FORMAT ("csv" or
# "parquet", [record] format), its RT thread on CPU 1 (SOAK_CPU), with two busy loops
# pinned to the other CPU (where the logger runs). Prints the ring's dropped records, the
# deadline misses and the records lost from report.json, the bytes of the run folder, and
# the load average before and after. SOAK_DETAILS_EVERY=N keeps the optimizer's details of
# every N-th step only ([record] details_every, default 1: every step; the crane's
# predictions are 5.9 kB a step as CSV, 35 GB in 10 minutes at 10 kHz). SOAK_EXTRA_LOAD=N
# adds N busy loops on any CPU (a machine as loaded as one running builds; default 0).
#
#   scripts/soak-record.sh FORMAT MINUTES [OUT_DIR]
#
# Needs the release build (cargo build --release --workspace --features rt-runner/parquet) and, for SCHED_FIFO, root.
set -euo pipefail
cd "$(dirname "$0")/.."
format=${1:?usage: scripts/soak-record.sh csv|parquet MINUTES [OUT_DIR]}
minutes=${2:?usage: scripts/soak-record.sh csv|parquet MINUTES [OUT_DIR]}
out=${3:-runs/soak-record}
cpu=${SOAK_CPU:-1}
other=$(( cpu == 0 ? 1 : 0 ))
case "$format" in csv|parquet) ;; *) echo "soak-record: FORMAT is csv or parquet, not '$format'" >&2; exit 2;; esac
bin=target/release/rt-runner
[ -x "$bin" ] || { echo "soak-record: $bin not found: cargo build --release --workspace --features rt-runner/parquet" >&2; exit 2; }
steps=$(( minutes * 60 * 10000 ))
dir="$out-$format-$(date -u +%Y%m%dT%H%M%SZ)"
mkdir -p "$(dirname "$dir")"
run=$(mktemp --suffix=.toml -p config)
busy=()
cleanup() {
    for p in "${busy[@]}"; do kill "$p" 2>/dev/null || true; done
    rm -f "$run"
}
trap cleanup EXIT
# config/crane.toml with a [record] section of the format (in config/, for its relative paths)
details_every=${SOAK_DETAILS_EVERY:-1}
{ cat config/crane.toml; printf '\n[record]\nformat = "%s"\ndetails_every = %s\n' "$format" "$details_every"; } >"$run"
for _ in 1 2; do
    taskset -c "$other" sh -c 'while :; do :; done' &
    busy+=($!)
done
for _ in $(seq 1 "${SOAK_EXTRA_LOAD:-0}"); do
    sh -c 'while :; do :; done' &
    busy+=($!)
done
echo "soak-record: $format, $minutes min at 10 kHz ($steps steps), details every $details_every, RT CPU $cpu, busy loops on CPU $other, ${SOAK_EXTRA_LOAD:-0} more on any CPU"
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
"$bin" run "$run" --period-us 100 --steps "$steps" --cpu "$cpu" --out "$dir" >/dev/null || true
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$dir/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print(f"ring dropped {r.get('ring_dropped')}  misses {r.get('deadline_misses')}  "
      f"records lost {r.get('records_lost')}  last step {r.get('last_step')}  "
      f"stop {r.get('stop_reason')}")
PY
echo "run folder $dir: $(du -sb "$dir" | cut -f1) bytes"
