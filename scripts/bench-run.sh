#!/usr/bin/env bash
# Free-run throughput of `rt-runner run`: steps per second with trivial C plugins
# (rt-runner/c/trivial.c), period 0, SCHED_OTHER, unpinned, no memory locking, for four
# choices of files: every file a run writes (the logs, report.json, the plots and
# report.html), every log without the plots, then without trace.csv and timing.csv
# (`[output] trace_csv = false`, `timing = false`), then without any log (also
# `trace`, `meas`, `truth = false`), and `[record] level = "report"` (report.json alone, its
# KPIs computed as the run goes). Each is the median wall time of RUNS runs of the whole
# process (start to exit: setup, the run, the final fdatasync, the KPIs, report.json),
# interleaved; the load average is printed before and after.
#
#   scripts/bench-run.sh [STEPS] [RUNS]      (defaults: 1000000 steps, 5 runs)
#
# The run folders go under target/bench-run/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-1000000}
runs=${2:-5}
cargo build --release -p rt-runner >/dev/null
bin="$PWD/target/release/rt-runner"
work="$PWD/target/bench-run"
rm -rf "$work"
mkdir -p "$work"
trap 'rm -rf "$work"' EXIT
lib="$work/libtrivial.so"
${CC:-cc} -std=c99 -Wall -Werror -O2 -shared -fPIC -Iinclude rt-runner/c/trivial.c -o "$lib"
variants=(all-files no-plots no-trace-csv-no-timing no-logs record-level-report)
outputs=(
    ""
    "plots = false"
    "plots = false
trace_csv = false
timing = false"
    "plots = false
trace_csv = false
timing = false
trace = false
meas = false
truth = false"
    "[record]
level = \"report\""
)
for i in "${!variants[@]}"; do
    {
        echo "[plugins]"
        for role in model optimizer observer simulation; do echo "$role = \"$lib\""; done
    } >"$work/${variants[$i]}.toml"
    cat >>"$work/${variants[$i]}.toml" <<TOML
[cycle]
period_us = 0
steps = $steps
[realtime]
policy = "other"
pin = false
lock_memory = false
[output]
dir = "$work/out"
${outputs[$i]}
TOML
done
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
declare -A times
for r in $(seq "$runs"); do
    for v in "${variants[@]}"; do
        rm -rf "$work/out"
        start=$(date +%s.%N)
        "$bin" run "$work/$v.toml" >/dev/null
        end=$(date +%s.%N)
        t=$(awk "BEGIN {print $end - $start}")
        times[$v]="${times[$v]:-} $t"
        printf 'run %d %-24s %.3f s  files: %s\n' "$r" "$v" "$t" "$(ls "$work/out" | tr '\n' ' ')"
    done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
for v in "${variants[@]}"; do
    m=$(printf '%s\n' ${times[$v]} | median)
    printf '%-24s median %.3f s = %.0f steps per second (%d steps)\n' "$v" "$m" \
        "$(awk "BEGIN {print $steps / $m}")" "$steps"
done
