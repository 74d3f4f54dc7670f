#!/usr/bin/env bash
# Free-run benchmark of the GEMS-compatible mode: `rt-runner -r` for 1,000,000 steps with
# trivial C plugins (rt-runner/c/trivial.c), writing GEMSTrace.log and MEAS.log, stdout
# discarded. Prints the wall time of each of RUNS runs (process start to exit, so the final
# fdatasync of the logs is included) and their median.
#
#   scripts/bench-gems.sh [STEPS] [RUNS]
#
# BIN=PATH times that binary instead of building and timing target/release/rt-runner;
# KEEP=DIR keeps the logs of the last run there (scripts/bench-gems-ab.sh compares them).
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-1000000}
runs=${2:-5}
if [ -z "${BIN:-}" ]; then
    cargo build --release -p rt-runner >/dev/null
    BIN="$PWD/target/release/rt-runner"
fi
bin=$(realpath "$BIN")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
lib="$work/libtrivial.so"
${CC:-cc} -std=c99 -Wall -Werror -O2 -shared -fPIC -Iinclude rt-runner/c/trivial.c -o "$lib"
times=()
for i in $(seq "$runs"); do
    rm -f "$work"/*.log
    start=$(date +%s.%N)
    (cd "$work" && "$bin" -r "$lib" "$lib" "$lib" "$lib" "$steps" >/dev/null)
    end=$(date +%s.%N)
    t=$(awk "BEGIN {print $end - $start}")
    times+=("$t")
    printf 'run %d: %.3f s\n' "$i" "$t"
done
rows=$(grep -c '^[0-9]' "$work/GEMSTrace.log" || true)
meas=$(grep -c 'with measure CPU time' "$work/MEAS.log" || true)
median=$(printf '%s\n' "${times[@]}" | sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
printf 'steps %d, trace rows %d, MEAS lines %d\n' "$steps" "$rows" "$meas"
printf 'median %.3f s = %.3f us per step (GEMS 0.32: about 4.2 s, 4.2 us per step)\n' \
    "$median" "$(awk "BEGIN {print $median * 1000000 / $steps}")"
if [ -n "${KEEP:-}" ]; then
    mkdir -p "$KEEP"
    mv "$work/GEMSTrace.log" "$work/MEAS.log" "$KEEP/"
fi
