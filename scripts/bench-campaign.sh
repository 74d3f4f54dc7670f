#!/usr/bin/env bash
# A campaign's own cost per run, above the run itself: RUNS free-run crane runs
# (config/crane.toml, STEPS steps each, one set, one scenario, seeds 1..RUNS, no per-run
# plots) through `rt-runner campaign`, at --jobs 1 and at --jobs 2. For each it prints the
# campaign's wall time, runs per minute, the median in-run time (from a run's first release
# to its last cycle's end, from its timing.csv), the median child wall time (process start
# to exit, from results.sqlite) and the per-run overhead: campaign wall time / runs - the
# median in-run time. The load average is printed before and after.
#
#   scripts/bench-campaign.sh [RUNS] [STEPS]      (defaults: 100 runs, 500 steps)
#
# The campaign folders go under target/bench-campaign/ and are deleted at the end.
set -euo pipefail
cd "$(dirname "$0")/.."
runs=${1:-100}
steps=${2:-500}
cargo build --release --workspace >/dev/null
bin="$PWD/target/release/rt-runner"
work="$PWD/target/bench-campaign"
rm -rf "$work"
mkdir -p "$work"
trap 'rm -rf "$work"' EXIT
seeds=$(seq -s, 1 "$runs")
cat >"$work/campaign.toml" <<TOML
[campaign]
name = "bench"
base = "$PWD/config/crane.toml"
seeds = [$seeds]
mode = "free-run"
record = "files"    # the in-run time below is read from each run's timing.csv
[[set]]
name = "crane"
cycle = { steps = $steps }
[[scenario]]
name = "nominal"
TOML
echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for jobs in 1 2; do
    out="$work/jobs$jobs"
    start=$(date +%s.%N)
    "$bin" campaign "$work/campaign.toml" --jobs "$jobs" --out "$out" >"$work/jobs$jobs.log"
    end=$(date +%s.%N)
    python3 - "$out" "$start" "$end" "$runs" "$jobs" <<'PY'
import glob, json, os, sqlite3, statistics, sys
out, start, end, runs, jobs = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5])
wall = end - start
db = sqlite3.connect(os.path.join(out, "results.sqlite"))
rows = db.execute("select status, wall_s, dir from runs").fetchall()
completed = [r for r in rows if r[0] == "completed"]
in_run, sync = [], []
for _, _, d in completed:
    lines = open(os.path.join(d, "timing.csv")).read().split("\n")
    data = [l.split(",") for l in lines if l[:1].isdigit()]
    in_run.append((int(data[-1][4]) - int(data[0][1])) / 1e9)  # last done_ns - first release_ns
    rep = json.load(open(os.path.join(d, "report.json")))
    sync.append((rep.get("sync_ns") or 0) / 1e9)
med_in = statistics.median(in_run)
med_child = statistics.median(r[1] for r in completed)
print(f"--jobs {jobs}: {len(completed)}/{runs} runs completed in {wall:.2f} s = {60 * runs / wall:.0f} runs per minute")
print(f"  median in-run time {1e3 * med_in:.1f} ms, median child wall time {1e3 * med_child:.1f} ms "
      f"(of which the final fdatasync/fsync {1e3 * statistics.median(sync):.1f} ms)")
print(f"  overhead per run: wall / runs - median in-run = {1e3 * (wall / runs - med_in):.1f} ms "
      f"(child wall - in-run, median: {1e3 * (med_child - med_in):.1f} ms)")
PY
    rm -rf "$out"
done
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
