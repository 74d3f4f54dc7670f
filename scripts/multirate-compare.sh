#!/usr/bin/env bash
# Runs the crane multi-rate demo (config/crane-multirate.toml: plant and EKF at 2 ms, MPC at
# 20 ms on its own thread) and the same loop single-rate at 2 ms
# (config/crane-singlerate-2ms.toml), one after the other, and prints each run's deadline
# misses per rate from its report.json.
# Usage: scripts/multirate-compare.sh [OUT_DIR]   (default runs/multirate-compare)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-runs/multirate-compare}"
runner="$root/target/release/rt-runner"
mkdir -p "$out"
for name in crane-multirate crane-singlerate-2ms; do
    "$runner" run "$root/config/$name.toml" --out "$out/$name" > "$out/$name.txt"
    python3 - "$out/$name/report.json" "$name" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
rates = r.get("rates") or [{"divisor": 1, "calls": sorted(r["calls"]), "deadline_misses": r["deadline_misses"],
                            "skipped_periods": r["skipped_periods"], "ticks": r["cycles"]}]
for e in rates:
    print(f'{sys.argv[2]}: rate 1/{e["divisor"]} ({" ".join(e["calls"])}): '
          f'{e["deadline_misses"]} deadline misses, {e["skipped_periods"]} skipped periods, {e["ticks"]} ticks')
p99 = r["calls"]["makeOptStep"]["p99"] / 1e3
mx = r["calls"]["makeOptStep"]["max"] / 1e3
print(f'{sys.argv[2]}: makeOptStep p99 {p99:.0f} us, max {mx:.0f} us; wake latency max {r["wake_latency_ns"]["max"] / 1e3:.0f} us')
PY
done
