#!/usr/bin/env bash
# The generic baselines' cost per call on the crane, beside the crane's own plugins: one run
# of config/crane.toml (libcrane_mpc.so, libcrane_ekf.so) and one of config/crane-generic.toml
# (libembocon_nmpc.so, libembocon_ekf.so; horizon 25, 4 RK4 substeps), STEPS steps each at the
# run files' 20 ms period and real-time settings, one after the other. Prints makeOptStep and
# makeObsStep p50, p99 and max (us) of each run from its report.json, and the load average.
#
#   scripts/bench-baselines.sh [STEPS]      (default 3000 steps: 60 s per run)
#
# The run folders go under target/bench-baselines/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-3000}
cargo build --release --workspace >/dev/null
bin="$PWD/target/release/rt-runner"
work="$PWD/target/bench-baselines"
rm -rf "$work"
mkdir -p "$work"
trap 'rm -rf "$work"' EXIT
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for cfg in crane crane-generic; do
    "$bin" run "config/$cfg.toml" --steps "$steps" --out "$work/$cfg" >"$work/$cfg.log" 2>&1 ||
        { cat "$work/$cfg.log"; exit 1; }
done
echo "load average after:  $(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$work" "$steps" <<'PY'
import json, sys
work, steps = sys.argv[1], sys.argv[2]
print(f"{'run file':26} {'call':12} {'p50 us':>9} {'p99 us':>9} {'max us':>9}   ({steps} calls each)")
for cfg in ("crane", "crane-generic"):
    r = json.load(open(f"{work}/{cfg}/report.json"))
    for call in ("makeOptStep", "makeObsStep"):
        d = r["calls"][call]
        print(f"{'config/' + cfg + '.toml':26} {call:12} {d['p50'] / 1e3:9.1f} {d['p99'] / 1e3:9.1f} {d['max'] / 1e3:9.1f}")
PY
