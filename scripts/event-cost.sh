#!/usr/bin/env bash
# What a scenario event costs on the RT thread: the crane of config/crane-nominal.toml,
# free-running for STEPS steps with an event every EVERY steps, once on setpoint_cart_pos
# (the MPC moves its reference in place) and once on setpoint_cable_len (the MPC rebuilds
# its QP). Prints, per kind, the events applied and the p50, p99 and max of timing.csv's
# event_ns (the setter's time, the plugin's cost), next to makeOptStep's p50.
#
#   scripts/event-cost.sh [STEPS] [EVERY]
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-5000}
every=${2:-10}
cargo build --release -p rt-runner -p crane-model -p crane-mpc -p crane-ekf -p crane-sim >/dev/null
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
bin="$PWD/target/release/rt-runner"
# The base without its [realtime] and [output] tables, its paths absolute.
base=$(awk '/^\[/ {skip = ($0 == "[realtime]" || $0 == "[output]")} !skip' config/crane-nominal.toml |
    sed -e "s|\${CONFIG_DIR}|$PWD/config|" -e "s|\"\.\./target/|\"$PWD/target/|" \
        -e 's/^period_us = .*/period_us = 0/' -e "s/^steps = .*/steps = $steps/")
for kind in setpoint_cart_pos:0.5:1.0 setpoint_cable_len:1.2:1.5; do
    IFS=: read -r name a b <<<"$kind"
    file="$work/$name.toml"
    {
        echo "$base"
        printf '[realtime]\npolicy = "other"\npin = false\nlock_memory = false\ncpu_dma_latency = false\n'
        printf '[output]\nplots = false\n'
        v=$a
        for ((k = every; k < steps; k += every)); do
            printf '[[events]]\nstep = %d\noptimizer.parameters = { %s = %s }\n' "$k" "$name" "$v"
            if [ "$v" = "$a" ]; then v=$b; else v=$a; fi
        done
    } >"$file"
    "$bin" run "$file" --out "$work/$name" >/dev/null
    # Column values, by name, of the rows with flag 32 (events) or of every row.
    column() {
        grep -v '^#' "$work/$name/timing.csv" | awk -F, -v want="$1" -v only="$2" '
            NR == 1 { for (i = 1; i <= NF; i++) col[$i] = i; next }
            only == "" || int($col["flags"] / 32) % 2 == 1 { print $col[want] }' | sort -n
    }
    stats() { awk '{ v[NR] = $1 } END { printf "%d %d %d %d", NR, v[int((NR - 1) * 0.5) + 1], v[int((NR - 1) * 0.99) + 1], v[NR] }'; }
    read -r m p50 p99 max <<<"$(column event_ns events | stats)"
    read -r _ opt50 _ _ <<<"$(column opt_ns "" | stats)"
    printf '%-19s %4d events: event_ns p50 %7d  p99 %7d  max %7d   (makeOptStep p50 %d ns)\n' \
        "$name" "$m" "$p50" "$p99" "$max" "$opt50"
done
