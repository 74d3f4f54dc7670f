#!/usr/bin/env bash
# Builds the public ACADO crane optimizer of the EMBOCON interfaces repository
# (EMBOCONcs/EMBOCON_Interfaces, Examples/GEMS/Optimizer_CraneExample_Acado: ACADO-generated
# C and qpOASES 1.3embedded, N = 25) for scripts/bench-baselines.sh, with gcc/g++ alone (the
# repository's Eclipse makefile, at -O2 instead of -O0 -g3), into target/acado/:
#   libOptimizer_CraneExample_Acado_O2.so  Optimizer (the ACADO RTI solver)
#   libObserver_CraneExample.so            Observer (the public example's: x = y)
#   libpublic_crane_model.so               Model of the same crane (scripts/acado/), also the
#                                          plant through libembocon_model_sim.so
#
#   scripts/build-acado-crane.sh [DIR]
#
# DIR is a checkout of that repository (or its Examples/GEMS folder). Without DIR the
# script uses target/acado-src, cloning Examples/GEMS at the pinned commit below into it
# when it is missing; that needs the network (ACADO_CRANE_REPO names another URL, or a
# local mirror). Optional: nothing in CI or the tests needs it. The public code is compiled
# where it lies and never copied into this repository. Prints one line; exit status 2 for a
# bad DIR, 1 when the clone or the build fails (the compiler's output is in build.log).
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

url=${ACADO_CRANE_REPO:-https://github.com/EMBOCONcs/EMBOCON_Interfaces}
pin=ae6ff3247f8f8ed7398e2bfaa7a9c30d1191c8fa # "Update makefile", 2016-03-23
out=target/acado
log=$out/build.log

# One line on stderr and the exit status: fail STATUS MESSAGE (2: a bad DIR, 1: the rest).
fail() {
    echo "build-acado-crane: $2" >&2
    exit "$1"
}

if [ $# -gt 1 ]; then
    echo "usage: scripts/build-acado-crane.sh [DIR]" >&2
    exit 2
fi
if [ $# -eq 1 ]; then
    src=$1
else
    src=target/acado-src
    if [ ! -d "$src/Examples/GEMS" ]; then
        rm -rf "$src"
        mkdir -p "$src"
        # Only Examples/GEMS: the pinned commit without blobs, then the sparse checkout
        # fetches that folder's files (the repository's FPGA example is large).
        if ! err=$(git -C "$src" init -q 2>&1 &&
            git -C "$src" remote add origin "$url" 2>&1 &&
            git -C "$src" sparse-checkout set Examples/GEMS 2>&1 &&
            git -C "$src" fetch -q --depth 1 --filter=blob:none origin "$pin" 2>&1 &&
            git -C "$src" checkout -q --detach FETCH_HEAD 2>&1); then
            rm -rf "$src"
            fail 1 "cannot clone $url at ${pin:0:12}: $(printf '%s\n' "$err" | grep -v '^$' | tail -n 1); pass a checkout: scripts/build-acado-crane.sh DIR"
        fi
    fi
fi
[ -d "$src" ] || fail 2 "$src: no such directory"
gems=$src
[ -d "$gems/Examples/GEMS" ] && gems=$gems/Examples/GEMS
opt=$gems/Optimizer_CraneExample_Acado
obs=$gems/Observer_CraneExample
for f in "$opt/EMBOCON_OptimizerInterface.c" "$opt/crane_nmpc_export/acado.h" \
    "$opt/crane_nmpc_export/qpoases/solver.cpp" "$obs/EMBOCON_ObserverInterface.c"; do
    [ -f "$f" ] || fail 2 "$f: missing (is $src a checkout of $url?)"
done

mkdir -p "$out/obj"
rm -f "$out"/*.so "$out"/obj/*.o # a failed build leaves nothing stale for the benchmark
: >"$log"
# compile WHAT CMD...: runs one compile or link line, logged; on failure names WHAT and the
# compiler's first error.
compile() {
    local what=$1
    shift
    echo "$*" >>"$log"
    if ! "$@" >>"$log" 2>&1; then
        fail 1 "building $what failed: $(grep -m1 'error:' "$log" || tail -n 1 "$log") (all of it in $log)"
    fi
}
cxx=(g++ -fPIC -O2 -Wall -fmessage-length=0)
objs=()
# The Eclipse project compiles the C files with g++: its headers say extern "C" unguarded.
for f in EMBOCON_DataTypes.c EMBOCON_ModelInterface.c EMBOCON_OptimizerInterface.c \
    crane_nmpc_export/condensing.c crane_nmpc_export/gauss_newton_method.c \
    crane_nmpc_export/integrator.c; do
    o=$out/obj/opt_$(basename "$f" .c).o
    compile "$opt/$f" "${cxx[@]}" -x c++ -I"$opt/crane_nmpc_export" -c -o "$o" "$opt/$f"
    objs+=("$o")
done
for f in "$opt"/crane_nmpc_export/qpoases/solver.cpp "$opt"/crane_nmpc_export/qpoases/SRC/*.cpp; do
    o=$out/obj/qpoases_$(basename "$f" .cpp).o
    compile "$f" "${cxx[@]}" -c -o "$o" "$f"
    objs+=("$o")
done
compile "$out/libOptimizer_CraneExample_Acado_O2.so" g++ -shared -o "$out/libOptimizer_CraneExample_Acado_O2.so" "${objs[@]}"

obs_objs=()
for f in EMBOCON_DataTypes.c EMBOCON_ModelInterface.c EMBOCON_ObserverInterface.c; do
    o=$out/obj/obs_$(basename "$f" .c).o
    compile "$obs/$f" gcc -fPIC -O2 -c -o "$o" "$obs/$f"
    obs_objs+=("$o")
done
compile "$out/libObserver_CraneExample.so" gcc -shared -o "$out/libObserver_CraneExample.so" "${obs_objs[@]}"

compile scripts/acado/public_crane_model.c gcc -std=c99 -Wall -Wextra -Werror -O2 -shared -fPIC -Iinclude -Iplugins/c-double-integrator \
    -o "$out/libpublic_crane_model.so" scripts/acado/public_crane_model.c -lm

commit=$(git -C "$src" rev-parse --short=12 HEAD 2>/dev/null || echo "not a git checkout")
echo "built $out/libOptimizer_CraneExample_Acado_O2.so, libObserver_CraneExample.so and libpublic_crane_model.so from $src ($commit) with g++ -O2"
