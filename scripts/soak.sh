#!/usr/bin/env bash
# Soak test: the crane demo at 1 kHz for DURATION_S seconds. Every 10 s it records the
# executive's RSS and VmLck, its open file descriptors, and from timing.csv the deadline
# misses, the skipped periods and the records the ring dropped (steps missing from
# timing.csv). It fails if RSS or the fd count grows after the first minute.
#
#   scripts/soak.sh DURATION_S [OUT_DIR]
#
# Environment: SOAK_RSS_TOL_KB (default 64) is the RSS growth tolerated after the first
# minute (page-granular noise); SOAK_EVERY_S (default 10) the sampling interval;
# SOAK_CPU (default 1) the RT CPU. Needs the release build (cargo build --release
# --workspace). Prints one line per sample and a verdict; exit 0 = flat, 1 = growth,
# 2 = the run failed.
set -euo pipefail
cd "$(dirname "$0")/.."
duration=${1:?usage: scripts/soak.sh DURATION_S [OUT_DIR]}
out=${2:-runs/soak}
every=${SOAK_EVERY_S:-10}
tol_kb=${SOAK_RSS_TOL_KB:-64}
cpu=${SOAK_CPU:-1}
steps=$((duration * 1000))
bin=target/release/rt-runner
[ -x "$bin" ] || { echo "soak: $bin not found: cargo build --release --workspace" >&2; exit 2; }

# a folder of its own, named by the start time (the executive would pick a suffix for an
# existing one, and prints its folder only at the end)
dir="$out-$(date -u +%Y%m%dT%H%M%SZ)"
[ ! -e "$dir" ] || { echo "soak: $dir exists" >&2; exit 2; }
mkdir -p "$(dirname "$dir")"
log=$(mktemp)
"$bin" run config/crane.toml --period-us 1000 --steps "$steps" --cpu "$cpu" --out "$dir" >"$log" 2>&1 &
pid=$!
trap 'kill "$pid" 2>/dev/null || true; rm -f "$log"' EXIT
echo "soak: $duration s at 1 kHz, pid $pid, run folder $dir"
verdict=0
(python3 - "$pid" "$dir/timing.csv" "$every" "$tol_kb" "$duration" <<'EOF'
import os, sys, time

pid, timing, every, tol_kb, duration = sys.argv[1], sys.argv[2], float(sys.argv[3]), int(sys.argv[4]), float(sys.argv[5])

def status():
    try:
        with open(f"/proc/{pid}/status") as f:
            kv = dict(line.split(":", 1) for line in f if ":" in line)
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except (FileNotFoundError, ProcessLookupError):
        return None
    kb = lambda k: int(kv.get(k, "0 kB").split()[0])
    return kb("VmRSS"), kb("VmLck"), fds

cols, buf, pos = None, "", 0
rows = misses = skipped = 0
last_step = -1
def read_timing():
    """Reads the lines appended to timing.csv since the last call."""
    global cols, buf, pos, rows, misses, skipped, last_step
    try:
        with open(timing) as f:
            f.seek(pos)
            chunk = f.read()
            pos = f.tell()
    except FileNotFoundError:
        return
    buf += chunk
    *lines, buf = buf.split("\n")
    for line in lines:
        if not line or line.startswith("#"):
            continue
        fields = line.split(",")
        if cols is None:
            cols = {name: i for i, name in enumerate(fields)}
            continue
        rows += 1
        step = int(fields[cols["step"]])
        flags = int(fields[cols["flags"]])
        misses += flags & 1
        skipped += int(fields[cols["skipped_before"]])
        last_step = max(last_step, step)

t0 = time.monotonic()
samples = []
print(f"{'t_s':>6} {'rss_kB':>8} {'vmlck_kB':>9} {'fds':>4} {'rows':>9} {'misses':>7} {'skipped':>8} {'dropped':>8}", flush=True)
while True:
    s = status()
    read_timing()
    if s is None:
        break
    t = time.monotonic() - t0
    # rows the ring dropped: steps executed (the last one seen, plus the skipped periods,
    # which are not steps) that have no row
    dropped = max(0, last_step + 1 - rows)
    samples.append((t, *s))
    print(f"{t:6.0f} {s[0]:8d} {s[1]:9d} {s[2]:4d} {rows:9d} {misses:7d} {skipped:8d} {dropped:8d}", flush=True)
    time.sleep(every)

late = [x for x in samples if x[0] >= 60.0]
if len(late) < 2:
    print(f"soak: too short to judge growth after the first minute ({len(samples)} samples)")
    sys.exit(0)
base, worst_rss, worst_fds = late[0], max(x[1] for x in late), max(x[3] for x in late)
grew_rss = worst_rss - base[1]
grew_fds = worst_fds - base[3]
print(f"soak: {samples[-1][0]:.0f} s; after the first minute RSS {base[1]} -> max {worst_rss} kB "
      f"(+{grew_rss}, tolerance {tol_kb}), fds {base[3]} -> max {worst_fds} (+{grew_fds}); "
      f"VmLck {base[2]} -> {samples[-1][2]} kB; {rows} rows, {misses} misses, {skipped} skipped, "
      f"{max(0, last_step + 1 - rows)} dropped")
sys.exit(1 if grew_rss > tol_kb or grew_fds > 0 else 0)
EOF
) || verdict=$?
rc=0
wait "$pid" || rc=$?
tail -n 12 "$log"
if [ "$rc" -ne 0 ]; then echo "soak: the run exited with status $rc" >&2; exit 2; fi
exit "$verdict"
