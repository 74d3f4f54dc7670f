#!/usr/bin/env bash
# Wake-up latency of the executive's own cycle next to cyclictest's, measured interleaved on
# this machine: cyclictest (A) and `rt-runner bench` with its built-in no-op plugins (B) run
# A B A B A B with identical options. Prints one table of min, p50, p99 and max for both and
# the ratios bench / cyclictest, computed from the -h histograms of all rounds pooled.
#
#   scripts/bench-vs-cyclictest.sh [OPTIONS...]
#
# OPTIONS go to both tools unchanged; default: -m -p 80 -a 1 -i 1000 -D 30 -q -h 20000
# (-q and an -h histogram are needed). Environment:
#   ROUNDS=3   A B pairs.
#   NS=1       nanosecond figures: adds -N to both and turns -h MAX_US into -h MAX_US*1000
#              (capped at 1000000, cyclictest's limit): with -N cyclictest's buckets are 1 ns
#              wide and -h counts them, so the histogram ends at 1 ms; a percentile beyond it
#              shows as ">". min and max are exact either way. NS=0 keeps 1-µs buckets.
# Needs root (SCHED_FIFO); installs rt-tests (cyclictest) when it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
rounds=${ROUNDS:-3}
ns=${NS:-1}
if [ $# -gt 0 ]; then opts=("$@"); else opts=(-m -p 80 -a 1 -i 1000 -D 30 -q -h 20000); fi

if ! command -v cyclictest >/dev/null; then
    echo "installing rt-tests (cyclictest)" >&2
    if [ "$(id -u)" = 0 ]; then apt_get=(apt-get); else apt_get=(sudo apt-get); fi
    DEBIAN_FRONTEND=noninteractive "${apt_get[@]}" update -qq
    DEBIAN_FRONTEND=noninteractive "${apt_get[@]}" install -y -qq rt-tests >/dev/null
fi
[ "$(id -u)" = 0 ] || echo "warning: not root: cyclictest will refuse SCHED_FIFO" >&2

if [ "$ns" = 1 ]; then
    has_n=0
    for o in "${opts[@]}"; do [ "$o" = -N ] && has_n=1; done
    if [ "$has_n" = 0 ]; then
        conv=(-N)
        next_is_h=0
        for o in "${opts[@]}"; do
            if [ "$next_is_h" = 1 ]; then
                o=$((o * 1000 > 1000000 ? 1000000 : o * 1000))
                next_is_h=0
            elif [ "$o" = -h ]; then
                next_is_h=1
            fi
            conv+=("$o")
        done
        opts=("${conv[@]}")
    fi
fi

cargo build --release -p rt-runner >/dev/null 2>&1 || cargo build --release -p rt-runner
target=$(cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
bin="$target/release/rt-runner"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

echo "options for both: ${opts[*]}" >&2
steal0=$(awk '/^cpu /{print $9}' /proc/stat)
for r in $(seq "$rounds"); do
    echo "round $r/$rounds: cyclictest" >&2
    cyclictest "${opts[@]}" >"$work/A.$r"
    echo "round $r/$rounds: rt-runner bench" >&2
    "$bin" bench "${opts[@]}" >"$work/B.$r" 2>"$work/B.$r.err" || { cat "$work/B.$r.err" >&2; exit 1; }
    [ -s "$work/B.$r.err" ] && sed 's/^/  /' "$work/B.$r.err" >&2
done
steal1=$(awk '/^cpu /{print $9}' /proc/stat)

python3 - "$work" "$rounds" "$(( (steal1 - steal0) * 10 ))" "${opts[*]}" <<'PY'
import sys
work, rounds, steal_ms, opts = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
nsecs = "-N" in opts.split()
unit = "ns" if nsecs else "us"

def parse(path):
    """A cyclictest -q -h output: bucket counts, overflows, min, max."""
    h = {"rows": [], "overflows": 0, "min": None, "max": None}
    for line in open(path):
        if line[:1].isdigit():
            h["rows"].append(int(line.split()[1]))
        elif line.startswith("# Histogram Overflows:"):
            h["overflows"] = int(line.split(":")[1])
        elif line.startswith("# Min Latencies:"):
            h["min"] = int(line.split(":")[1])
        elif line.startswith("# Max Latencies:"):
            h["max"] = int(line.split(":")[1])
    if not h["rows"] or h["min"] is None:
        raise SystemExit(f"{path}: no -q -h histogram in the output (give -q and -h)")
    return h

def pool(hs):
    rows = [sum(c) for c in zip(*(h["rows"] for h in hs))]
    return {"rows": rows, "overflows": sum(h["overflows"] for h in hs),
            "min": min(h["min"] for h in hs), "max": max(h["max"] for h in hs)}

def quantile(h, q):
    """The smallest bucket with at least q of all samples at or below it; None when it lies
    beyond the histogram (among the overflows)."""
    n = sum(h["rows"]) + h["overflows"]
    acc = 0
    for b, c in enumerate(h["rows"]):
        acc += c
        if acc >= q * n:
            return b
    return None

def figures(h):
    return [h["min"], quantile(h, 0.5), quantile(h, 0.99), h["max"]]

A = [parse(f"{work}/A.{r}") for r in range(1, rounds + 1)]
B = [parse(f"{work}/B.{r}") for r in range(1, rounds + 1)]
a, b = figures(pool(A)), figures(pool(B))
limit = len(A[0]["rows"])
fmt = lambda v: f">{limit}" if v is None else str(v)
print(f"wake-up latency ({unit}), {rounds} interleaved rounds each, histograms pooled;"
      f" options: {opts}")
print(f"{'':<18}{'min':>10}{'p50':>10}{'p99':>10}{'max':>10}")
print(f"{'cyclictest':<18}" + "".join(f"{fmt(v):>10}" for v in a))
print(f"{'rt-runner bench':<18}" + "".join(f"{fmt(v):>10}" for v in b))
ratio = lambda x, y: "n/a" if x is None or y is None or y == 0 else f"{x / y:.3f}"
print(f"{'ratio bench/ct':<18}" + "".join(f"{ratio(x, y):>10}" for x, y in zip(b, a)))
per = lambda hs: " ".join(fmt(quantile(h, 0.5)) for h in hs)
print(f"p50 per round ({unit}): cyclictest {per(A)}; rt-runner bench {per(B)}")
total = lambda hs: sum(sum(h["rows"]) + h["overflows"] for h in hs)
over = lambda hs: sum(h["overflows"] for h in hs)
print(f"samples: cyclictest {total(A)} ({over(A)} beyond {limit} {unit}),"
      f" rt-runner bench {total(B)} ({over(B)} beyond {limit} {unit})")
print(f"host steal time during the comparison: {steal_ms} ms (/proc/stat, all CPUs)")
PY
