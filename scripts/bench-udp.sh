#!/usr/bin/env bash
# The crane at 1 kHz with its plant in this process against over loopback UDP, both
# realtime, in interleaved pairs; and the loopback floor: a plain UDP ping-pong of the same
# datagram sizes between two pinned threads (`rt-runner plant pingpong`).
#
#   scripts/bench-udp.sh [STEPS] [PAIRS]      (defaults: 10000 steps, 3 pairs)
#
# The executive runs on CPU 1 (SCHED_FIFO 80), the plant server on CPU 0 (SCHED_FIFO 70).
# Prints per run: deadline misses, wake-up latency p50/p99/max, and over UDP the round
# trip (the plant's own time subtracted) p50/p99/max; then the floor. Needs root for
# SCHED_FIFO (without it the runs fall back and say so). Run folders go under
# target/bench-udp/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-10000}
pairs=${2:-3}
cargo build -q --release -p rt-runner -p crane-sim -p crane-model -p crane-mpc -p crane-ekf >/dev/null
bin="$PWD/target/release/rt-runner"
work="$PWD/target/bench-udp"
rm -rf "$work"
mkdir -p "$work"
port=47190
plant_pid=""
cleanup() {
    [ -n "$plant_pid" ] && kill "$plant_pid" 2>/dev/null || true
    rm -rf "$work"
}
trap cleanup EXIT
sed -e "s|127.0.0.1:47110|127.0.0.1:$port|" -e "s|\.\./target|$PWD/target|g" \
    config/crane-udp.toml >"$work/udp.toml"
sed -e "s|\.\./target|$PWD/target|g" -e "s|\${CONFIG_DIR}|$PWD/config|g" \
    config/crane.toml >"$work/local.toml"
# No measurement noise: the two runs compute the same trajectory.
sed -i -e '/^noise_std/d' "$work/local.toml" "$work/udp.toml"

CRANE_SIM_CONFIG="$PWD/config/crane-plant.conf" "$bin" plant serve target/release/libcrane_sim.so \
    --listen 127.0.0.1:$port --cpu 0 --priority 70 2>"$work/plant.log" &
plant_pid=$!
sleep 0.5

summary() {
    python3 - "$1" "$2" <<'PY'
import json, sys
r = json.load(open(sys.argv[2] + "/report.json"))
w = r["wake_latency_ns"]
line = f"{sys.argv[1]:<10} misses {r['deadline_misses']:>4}  wake p50 {w['p50']/1e3:7.1f} p99 {w['p99']/1e3:7.1f} max {w['max']/1e3:8.1f} us"
io = r.get("io")
if io:
    t = io["rtt"]
    line += f"  rtt p50 {t['p50_ns']/1e3:6.1f} p99 {t['p99_ns']/1e3:6.1f} max {t['max_ns']/1e3:8.1f} us  timeouts {io['timeouts']}"
print(line)
PY
}

echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for i in $(seq 1 "$pairs"); do
    for v in local udp; do
        "$bin" run "$work/$v.toml" --steps "$steps" --period-us 1000 --cpu 1 \
            --out "$work/$v-$i" >/dev/null 2>"$work/$v-$i.err" || true
        summary "$v" "$work/$v-$i"
    done
done
"$bin" plant pingpong --count "$steps" --request-bytes 68 --reply-bytes 284 --cpus 1,0 --priority 80
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
