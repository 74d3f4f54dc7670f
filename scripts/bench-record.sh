#!/usr/bin/env bash
# The crane demo (config/crane.toml, 25 rows of the MPC's predictions a step) free-running
# for STEPS steps, recorded three ways, interleaved, RUNS times: every step as CSV
# ([record] format = "csv"), every step as Parquet (format = "parquet"), and nothing but
# report.json (level = "report", the same plugins and KPIs without files). Prints, per
# variant, the median wall time and the median CPU time of the whole process (user + system,
# from /proc's rusage of the child via GNU time's format), the files' CPU per step (the
# variant's CPU minus level = "report"'s, over the steps), and the bytes per step of each
# recorded file or folder; and the load average before and after. Plots are off.
#
#   scripts/bench-record.sh [STEPS] [RUNS]      (defaults: 20000 steps, 5 runs)
#
# Needs the release build (cargo build --release --workspace --features rt-runner/parquet). The run folders go under
# target/bench-record/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-20000}
runs=${2:-5}
bin="$PWD/target/release/rt-runner"
[ -x "$bin" ] || { echo "bench-record: $bin not found: cargo build --release --workspace --features rt-runner/parquet" >&2; exit 2; }
work="$PWD/target/bench-record"
rm -rf "$work"
mkdir -p "$work"
trap 'rm -rf "$work"' EXIT
variants=(csv parquet report)
records=('format = "csv"' 'format = "parquet"' 'level = "report"')
for i in "${!variants[@]}"; do
    # in config/, for the run file's relative paths
    f="config/.bench-record-${variants[$i]}.toml"
    { sed 's|^dir = "runs/crane"|&\nplots = false|' config/crane.toml; printf '\n[record]\n%s\n' "${records[$i]}"; } >"$f"
done
trap 'rm -rf "$work" config/.bench-record-*.toml' EXIT
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
declare -A wall cpu
for r in $(seq "$runs"); do
    for v in "${variants[@]}"; do
        out="$work/$v"
        rm -rf "$out"
        start=$(date +%s.%N)
        t=$( { /usr/bin/time -f '%U %S' "$bin" run "config/.bench-record-$v.toml" --steps "$steps" \
            --period-us 0 --out "$out" >/dev/null; } 2>&1 | tail -1)
        end=$(date +%s.%N)
        w=$(awk "BEGIN {print $end - $start}")
        c=$(echo "$t" | awk '{print $1 + $2}')
        wall[$v]="${wall[$v]:-} $w"
        cpu[$v]="${cpu[$v]:-} $c"
        printf 'run %d %-8s wall %.3f s  cpu %.3f s\n' "$r" "$v" "$w" "$c"
    done
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
base=$(printf '%s\n' ${cpu[report]} | median)
for v in "${variants[@]}"; do
    w=$(printf '%s\n' ${wall[$v]} | median)
    c=$(printf '%s\n' ${cpu[$v]} | median)
    printf '%-8s median wall %.3f s, cpu %.3f s; files: %.2f us cpu a step\n' "$v" "$w" "$c" \
        "$(awk "BEGIN {print ($c - $base) / $steps * 1e6}")"
done
for v in csv parquet; do
    echo "bytes per step, $v ($steps steps):"
    for f in "$work/$v"/*; do
        case "$(basename "$f")" in report.json|*.svg|*.html|run.toml) continue;; esac
        b=$(du -sb "$f" | cut -f1)
        printf '  %-18s %8.1f\n' "$(basename "$f")" "$(awk "BEGIN {print $b / $steps}")"
    done
done
