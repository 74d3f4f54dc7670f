#!/usr/bin/env bash
# The generic baselines' cost per call on the crane, beside the crane's own plugins and the
# public ACADO crane optimizer: runs of config/crane.toml (libcrane_mpc.so, libcrane_ekf.so),
# of config/crane-generic.toml (libembocon_nmpc.so, libembocon_ekf.so; horizon 25, 4 RK4
# substeps) and, when it is built, of the ACADO optimizer (horizon 25, code-generated RTI with
# qpOASES) on the public example's crane, STEPS steps each at the same 20 ms period and
# real-time settings. ROUNDS rounds, the runs in turn within each round (crane, crane-generic,
# acado, crane, ...), so that the machine's load falls on all alike. Prints the median over the
# rounds of makeOptStep's and makeObsStep's p50, p99 and max (us) from each run's
# report.json, each makeOptStep p50 as a multiple of ACADO's, and the load average.
#
#   scripts/bench-baselines.sh [STEPS [ROUNDS]]     (default 3000 steps, 60 s per run; 3 rounds)
#
# The ACADO run needs target/acado/ from scripts/build-acado-crane.sh (ACADO_CRANE_OPT names
# another build of libOptimizer_CraneExample_Acado_O2.so). Its crane is not libcrane_model.so's
# (8 states with the drives' voltages, 8 outputs, 10 ms intervals, against 6 states, 3 outputs,
# 20 ms): scripts/acado/public_crane_model.c is that crane, and the plant is the same model
# integrated by libembocon_model_sim.so. docs/src/baselines.md says what that means for the
# comparison. The run folders go under target/bench-baselines/ and are deleted at the end
# (BENCH_KEEP=1 keeps them).
set -euo pipefail
cd "$(dirname "$0")/.."
steps=${1:-3000}
rounds=${2:-3}
for n in "$steps" "$rounds"; do
    [[ $n =~ ^[1-9][0-9]*$ ]] || { echo "bench-baselines: '$n' is not a positive whole number (usage: scripts/bench-baselines.sh [STEPS [ROUNDS]])" >&2; exit 2; }
done
cargo build -q --release --workspace
root=$PWD
bin="$root/target/release/rt-runner"
work="$root/target/bench-baselines"
rm -rf "$work"
mkdir -p "$work"
trap '[ -n "${BENCH_KEEP:-}" ] || rm -rf "$work"' EXIT

runs=(crane crane-generic)
acado_opt=${ACADO_CRANE_OPT:-$root/target/acado/libOptimizer_CraneExample_Acado_O2.so}
acado_obs=$root/target/acado/libObserver_CraneExample.so
acado_model=$root/target/acado/libpublic_crane_model.so
missing=""
for f in "$acado_opt" "$acado_obs" "$acado_model"; do
    [ -f "$f" ] || { missing=$f; break; }
done
if [ -n "$missing" ]; then
    echo "ACADO row skipped: no $missing (build it with scripts/build-acado-crane.sh [CHECKOUT of EMBOCONcs/EMBOCON_Interfaces])"
else
    runs+=(acado)
    # The public example's crane as the plant: all 8 states measured, 10 ms per step.
    cat >"$work/acado-plant.toml" <<EOF
model = "$acado_model"
step_s = 0.01
outputs = ["x_C", "x_L", "v_C", "v_L", "theta", "omega", "u_C", "u_L"]
[parameters]
EOF
    # The cycle and real-time settings of config/crane.toml; the plugins' own step is 10 ms.
    cat >"$work/acado.toml" <<EOF
[env]
EMBOCON_MODEL_SIM = "$work/acado-plant.toml"

[plugins]
model = "$acado_model"
optimizer = "$acado_opt"
observer = "$acado_obs"
simulation = "$root/target/release/libembocon_model_sim.so"

[cycle]
period_us = 20000
sample_time_s = 0.01
steps = 500
order = "spec"
overrun = "skip"

[realtime]
policy = "fifo"
priority = 80
cpu = 1
lock_memory = true

[output]
dir = "$work/acado-out"
EOF
fi

config_of() {
    case $1 in
    acado) echo "$work/acado.toml" ;;
    *) echo "config/$1.toml" ;;
    esac
}

echo "load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
for ((round = 1; round <= rounds; round++)); do
    for run in "${runs[@]}"; do
        out="$work/$run.$round"
        "$bin" run "$(config_of "$run")" --steps "$steps" --out "$out" >"$out.log" 2>&1 ||
            { echo "bench-baselines: the $run run of round $round failed:"; tail -n 20 "$out.log"; exit 1; }
    done
done
echo "load average after:  $(cut -d' ' -f1-3 /proc/loadavg)"

python3 - "$work" "$steps" "$rounds" "${runs[@]}" <<'PY'
import json, statistics, sys
work, steps, rounds, runs = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4:]
labels = {
    "crane": "crane: libcrane_mpc/ekf",
    "crane-generic": "crane-generic: embocon_nmpc/ekf",
    "acado": "ACADO crane optimizer",
}
calls = ("makeOptStep", "makeObsStep")
med = {}
for run in runs:
    for call in calls:
        figures = []
        for k in range(1, rounds + 1):
            d = json.load(open(f"{work}/{run}.{k}/report.json"))["calls"][call]
            figures.append((d["p50"], d["p99"], d["max"]))
        med[run, call] = [statistics.median(f[i] for f in figures) / 1e3 for i in range(3)]
acado = med.get(("acado", "makeOptStep"))
print(f"median of {rounds} rounds, {steps} calls per run, in us")
print(f"{'run':33} {'call':12} {'p50':>8} {'p99':>8} {'max':>8} {'p50 / ACADO':>12}")
for run in runs:
    for call in calls:
        p50, p99, mx = med[run, call]
        ratio = f"{p50 / acado[0]:11.2f}x" if acado and call == "makeOptStep" else ""
        print(f"{labels[run]:33} {call:12} {p50:8.1f} {p99:8.1f} {mx:8.1f} {ratio:>12}")
PY
