#!/usr/bin/env bash
# Builds the project's FMUs into target/release/:
#   crane.fmu       the overhead crane (plugins/crane-physics), FMI 2.0 co-simulation
#                   (modelDescription.xml + binaries/linux64/crane.so)
#   vanderpol.fmu   the Van der Pol oscillator of the test FMUs (tests/fmu/vdp2), FMI 2.0
#                   model exchange and co-simulation
# Usage: scripts/build-fmu.sh   (from any directory)
# Cargo has no post-build step, so the tests that need the FMU call this script.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

cargo build --release --quiet -p crane-fmu
target/release/crane-fmu-pack target/release/libcrane_fmu.so target/release/crane.fmu
echo "built $root/target/release/crane.fmu"

work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$work/binaries/linux64"
"${CC:-cc}" -shared -fPIC -std=c99 -Wall -Werror -pedantic -O2 -fvisibility=hidden \
    -Itests/fmu tests/fmu/vdp2/vdp2.c -lm -o "$work/binaries/linux64/vdp2.so"
cp tests/fmu/vdp2/modelDescription.xml "$work/"
rm -f target/release/vanderpol.fmu
(cd "$work" && zip -q -r "$root/target/release/vanderpol.fmu" modelDescription.xml binaries)
echo "built $root/target/release/vanderpol.fmu"
