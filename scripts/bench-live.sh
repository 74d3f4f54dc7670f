#!/usr/bin/env bash
# The cycle with a host watching and tuning, against the cycle alone: the crane at 1 kHz
# (STEPS steps, [tune] allowing optimizer.parameters.q_cart_pos), started through
# `rt-runner serve`, in PAIRS interleaved pairs (the order alternates within a pair):
#   loaded: 4 live clients at 30 frames a second and a parameter change every second;
#   alone:  no client.
# It prints each run's figures (rt-serve/examples/live_load.rs) and then the medians, and
# the ratios loaded / alone of wake-up latency p99 and deadline misses, the logger thread's
# CPU per step, and from the loaded runs the frame lag (run step when a frame is sent minus
# the frame's last step, at 1 kHz steps = ms) p50 and p99 and the time from a
# POST .../parameters to its answer (sent once the RT thread applied the change) p50, p99.
#
#   scripts/bench-live.sh [PAIRS] [STEPS]      (defaults: 5 pairs, 20000 steps = 20 s each)
#
# The service's root goes under target/bench-live/ and is deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
pairs=${1:-5}
steps=${2:-20000}
cargo build --release -p rt-runner -p crane-model -p crane-mpc -p crane-ekf -p crane-sim >/dev/null
cargo build --release -p rt-serve --example live_load >/dev/null
bin="$PWD/target/release/rt-runner"
load="$PWD/target/release/examples/live_load"
work="$PWD/target/bench-live"
rm -rf "$work"
mkdir -p "$work/root"
sed -e "s|\.\./target/release|$PWD/target/release|" \
    -e "s|\${CONFIG_DIR}/crane-plant.conf|$PWD/config/crane-plant.conf|" \
    -e "s|^period_us = 20000|period_us = 1000|" \
    -e "s|^details_horizon = 25|details_horizon = 0|" \
    config/crane.toml >"$work/root/crane-live.toml"
cat >>"$work/root/crane-live.toml" <<'TOML'

[tune]
allow = ["optimizer.parameters.q_cart_pos"]
limits = { "optimizer.parameters.q_cart_pos" = [1.0, 500.0] }
TOML
"$bin" serve --listen 127.0.0.1:0 --root "$work/root" >"$work/serve.out" 2>"$work/serve.err" &
svc=$!
trap 'kill $svc 2>/dev/null; wait $svc 2>/dev/null; rm -rf "$work"' EXIT
for _ in $(seq 50); do
    grep -q listening "$work/serve.out" 2>/dev/null && break
    sleep 0.1
done
url=$(grep -o 'http://[0-9.:]*' "$work/serve.out")
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
: >"$work/runs.jsonl"
for i in $(seq "$pairs"); do
    if [ $((i % 2)) = 1 ]; then order="loaded alone"; else order="alone loaded"; fi
    for kind in $order; do
        if [ "$kind" = loaded ]; then args=(4 1000); else args=(0 0); fi
        line=$("$load" "$url" crane-live.toml "$steps" "${args[@]}")
        echo "$kind $line"
        echo "{\"kind\": \"$kind\", \"r\": $line}" >>"$work/runs.jsonl"
    done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$work/runs.jsonl" <<'PY'
import json, statistics, sys
runs = [json.loads(l) for l in open(sys.argv[1])]
def med(kind, key):
    v = [r["r"][key] for r in runs if r["kind"] == kind and r["r"][key] is not None]
    return statistics.median(v) if v else float("nan")
def ratio(a, b):
    return a / b if b else float("nan")
print(f"{'median':<26}{'loaded':>14}{'alone':>14}{'ratio':>10}")
for key in ["wake_p99_ns", "deadline_misses", "logger_cpu_ns_per_step"]:
    l, a = med("loaded", key), med("alone", key)
    print(f"{key:<26}{l:>14.1f}{a:>14.1f}{ratio(l, a):>10.3f}")
for key in ["wake_p99_ns", "deadline_misses", "logger_cpu_ns_per_step"]:
    for kind in ["loaded", "alone"]:
        v = sorted(r["r"][key] for r in runs if r["kind"] == kind)
        print(f"spread {key} {kind}: {v[0]} .. {v[-1]}")
for key in ["lag_steps_p50", "lag_steps_p99", "post_ms_p50", "post_ms_p99", "frames", "lost_frames", "changes"]:
    print(f"loaded {key}: {med('loaded', key):.2f}")
PY
