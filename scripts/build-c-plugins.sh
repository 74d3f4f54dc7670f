#!/usr/bin/env bash
# Builds the double-integrator example plugins (plugins/c-double-integrator)
# into target/c-plugins/ of the repository:
#   libdi_model.so  Model
#   libdi_opt.so    Optimizer (with its own copy of the model code)
#   libdi_obs.so    Observer  (with its own copy of the model code)
#   libdi_sim.so    SimulationApplication
# Usage: scripts/build-c-plugins.sh   (from any directory; CC overrides cc)
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

src=plugins/c-double-integrator
out=target/c-plugins
cc="${CC:-cc}"
flags=(-std=c99 -Wall -Werror -O2 -shared -fPIC -Iinclude -I"$src")

mkdir -p "$out"
"$cc" "${flags[@]}" "$src/di_model.c" -o "$out/libdi_model.so"
"$cc" "${flags[@]}" "$src/di_optimizer.c" "$src/di_model.c" -o "$out/libdi_opt.so"
"$cc" "${flags[@]}" "$src/di_observer.c" "$src/di_model.c" -o "$out/libdi_obs.so"
"$cc" "${flags[@]}" "$src/di_simulation.c" -o "$out/libdi_sim.so"

echo "built the double-integrator plugins into $root/$out:"
for lib in libdi_model.so libdi_opt.so libdi_obs.so libdi_sim.so; do
    echo "  $out/$lib"
done
