#!/usr/bin/env bash
# Wake-up latency of the executive next to cyclictest, on this machine, at 1 kHz and 10 kHz:
# cyclictest right before and right after each `rt-runner run` with trivial plugins
# (rt-runner/c/trivial.c), with the same priority, CPU, memory locking and duration.
# Also prints the executive's own overhead per cycle (cycle time minus plugin calls).
#
#   scripts/bench-rt.sh [DURATION_S] [CPU]      (defaults: 30 s, CPU 1; needs root)
set -euo pipefail
cd "$(dirname "$0")/.."
dur=${1:-30}
cpu=${2:-1}
if ! command -v cyclictest >/dev/null; then
    echo "installing rt-tests (cyclictest)" >&2
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq rt-tests >/dev/null
fi
cargo build --release -p rt-runner >/dev/null
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
lib="$work/libtrivial.so"
${CC:-cc} -std=c99 -Wall -Werror -O2 -shared -fPIC -Iinclude rt-runner/c/trivial.c -o "$lib"
bin="$PWD/target/release/rt-runner"

percentiles() { # histogram file (cyclictest -q -h format) -> "p50 p99 max" in us
    python3 - "$1" <<'PY'
import sys
counts = {}
maxv = None
for line in open(sys.argv[1]):
    if line.startswith("# Max Latencies:"):
        maxv = int(line.split(":")[1].split()[0])
    if line[:1].isdigit():
        b, c = line.split()[:2]
        counts[int(b)] = int(c)
total = sum(counts.values())
def q(p):
    acc = 0
    for b in sorted(counts):
        acc += counts[b]
        if acc >= p * total:
            return b
    return max(counts)
print(q(0.5), q(0.99), maxv)
PY
}

printf '%-28s %10s %10s %10s %14s %14s\n' "run" "p50 us" "p99 us" "max us" "overhead p50" "overhead p99"
for period in 1000 100; do
    for phase in before ours after; do
        if [ "$phase" = ours ]; then
            cat > "$work/run.toml" <<TOML
[plugins]
model = "$lib"
optimizer = "$lib"
observer = "$lib"
simulation = "$lib"
[cycle]
period_us = $period
duration_s = $dur
[realtime]
policy = "fifo"
priority = 80
cpu = $cpu
lock_memory = true
[output]
dir = "$work/run-$period"
trace = false
meas = false
timing = false
truth = false
TOML
            "$bin" run "$work/run.toml" >/dev/null 2>"$work/err" || { cat "$work/err" >&2; exit 1; }
            python3 - "$work/run-$period/report.json" "$period" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
w, o = r["wake_latency_ns"], r["overhead_ns"]
print("%-28s %10.3f %10.1f %10.1f %11.0f ns %11.0f ns" % (
    "rt-runner %s us" % sys.argv[2], w["p50"] / 1e3, w["p99"] / 1e3, w["max"] / 1e3, o["p50"], o["p99"]))
PY
        else
            cyclictest -m -p 80 -a "$cpu" -i "$period" -D "$dur" -q -h 20000 > "$work/ct.txt"
            read -r p50 p99 max < <(percentiles "$work/ct.txt")
            printf '%-28s %10s %10s %10s\n' "cyclictest $period us ($phase)" "$p50" "$p99" "$max"
        fi
    done
done
steal=$(awk '/^cpu /{print $9}' /proc/stat)
echo "host steal time so far: $steal ticks (/proc/stat); p99 and max are host preemption on a VM"
