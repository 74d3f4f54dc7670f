#!/usr/bin/env bash
# Two `rt-runner` binaries side by side on scripts/bench-gems.sh's benchmark (`-r`, 10^6 steps
# of trivial plugins, both GEMS logs written): ROUNDS rounds of one run of OLD then one run of
# NEW, interleaved, so that both see the same load. Prints each run, the load average at the
# start and the end, both medians and their ratio, and checks that the two binaries wrote the
# same bytes: GEMSTrace.log identical but for its `# Arguments:` line (the binary's path),
# MEAS.log identical once its durations are masked (they are measurements).
#
#   scripts/bench-gems-ab.sh OLD NEW [STEPS] [ROUNDS]      (defaults: 1000000 steps, 15 rounds)
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 2 ]; then
    echo "usage: scripts/bench-gems-ab.sh OLD NEW [STEPS] [ROUNDS]" >&2
    exit 2
fi
old=$(realpath "$1")
new=$(realpath "$2")
steps=${3:-1000000}
rounds=${4:-15}
keep=$(mktemp -d)
trap 'rm -rf "$keep"' EXIT
median() { sort -n | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "load average at start: $(cut -d' ' -f1-3 /proc/loadavg)"
old_times=()
new_times=()
for i in $(seq "$rounds"); do
    for side in old new; do
        if [ "$side" = old ]; then bin=$old; else bin=$new; fi
        t=$(BIN=$bin KEEP="$keep/$side" scripts/bench-gems.sh "$steps" 1 | awk '/^run 1:/ {print $3}')
        if [ "$side" = old ]; then old_times+=("$t"); else new_times+=("$t"); fi
        printf 'round %2d %s: %s s  (load %s)\n' "$i" "$side" "$t" "$(cut -d' ' -f1 /proc/loadavg)"
    done
done
echo "load average at end: $(cut -d' ' -f1-3 /proc/loadavg)"
mo=$(printf '%s\n' "${old_times[@]}" | median)
mn=$(printf '%s\n' "${new_times[@]}" | median)
printf 'OLD %s: median %.3f s (min %.3f, max %.3f)\n' "$1" "$mo" \
    "$(printf '%s\n' "${old_times[@]}" | sort -n | head -1)" "$(printf '%s\n' "${old_times[@]}" | sort -n | tail -1)"
printf 'NEW %s: median %.3f s (min %.3f, max %.3f)\n' "$2" "$mn" \
    "$(printf '%s\n' "${new_times[@]}" | sort -n | head -1)" "$(printf '%s\n' "${new_times[@]}" | sort -n | tail -1)"
awk "BEGIN {printf \"NEW / OLD %.3f; GEMS 0.32 (about 4.2 s) / NEW %.1fx, / OLD %.1fx\n\", $mn / $mo, 4.2 / $mn, 4.2 / $mo}"
same=yes
if ! cmp -s <(grep -v '^# Arguments:' "$keep/old/GEMSTrace.log") \
    <(grep -v '^# Arguments:' "$keep/new/GEMSTrace.log"); then
    same=no
    echo "GEMSTrace.log differs" >&2
fi
if ! cmp -s <(sed 's/\t[0-9]*\tns$/\tN\tns/' "$keep/old/MEAS.log") \
    <(sed 's/\t[0-9]*\tns$/\tN\tns/' "$keep/new/MEAS.log"); then
    same=no
    echo "MEAS.log differs (durations masked)" >&2
fi
echo "same bytes (GEMSTrace.log but for # Arguments:, MEAS.log but for the durations): $same"
[ "$same" = yes ]
