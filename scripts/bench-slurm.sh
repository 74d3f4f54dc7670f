#!/usr/bin/env bash
# What a campaign costs on Slurm next to the same campaign run here: 2 sets x 2 scenarios x
# 3 seeds of the C double integrator (config/double-integrator.toml, 500 free-run steps),
# `--jobs 2` here, then --submit, the wait until squeue lists none of its tasks, and
# --collect. Prints the seconds of each, ROUNDS times (default 3).
# Needs a Slurm that answers (scripts/slurm-one-node.sh start DIR, then its SLURM_CONF line)
# and a release build (cargo build --release --workspace).
#   scripts/bench-slurm.sh [ROUNDS]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
rounds="${1:-3}"
exe="$root/target/release/rt-runner"
[ -x "$exe" ] || { echo "bench-slurm.sh: build it first: cargo build --release --workspace" >&2; exit 1; }
squeue -h >/dev/null || { echo "bench-slurm.sh: squeue gets no answer (is SLURM_CONF set?)" >&2; exit 1; }
"$root/scripts/build-c-plugins.sh" >/dev/null
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
cat >"$work/campaign.toml" <<TOML
[campaign]
name = "di-bench"
base = "$root/config/double-integrator.toml"
seeds = [1, 2, 3]
mode = "free-run"
[[set]]
name = "soft"
cycle = { steps = 500 }
[[set]]
name = "stiff"
cycle = { steps = 500 }
optimizer = { parameters = { kp = 6.0 } }
[[scenario]]
name = "nominal"
[[scenario]]
name = "noisy"
scenario = { noise_std = { pos_meas = 0.01 } }
TOML
now() { date +%s.%N; }
secs() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", b - a }'; }
cd "$work"
for round in $(seq "$rounds"); do
    rm -rf local slurm
    t0="$(now)"
    "$exe" campaign campaign.toml --out "$work/local" --jobs 2 >/dev/null 2>&1
    t1="$(now)"
    job="$("$exe" campaign campaign.toml --out "$work/slurm" --submit | sed -n 's/.*Slurm job \([0-9]*\).*/\1/p')"
    while squeue -h -r -o %i | grep -q "^${job}_"; do sleep 0.2; done
    t2="$(now)"
    "$exe" campaign campaign.toml --out "$work/slurm" --collect >"$work/collect.txt"
    t3="$(now)"
    echo "round $round: here --jobs 2 $(secs "$t0" "$t1") s; Slurm submit to last task $(secs "$t1" "$t2") s; collect $(secs "$t2" "$t3") s; $(grep -o '[0-9]* collected now ([^)]*)' "$work/collect.txt")"
done
