#!/usr/bin/env bash
# Builds the overhead crane (plugins/crane-physics) as an FMI 2.0 co-simulation FMU:
#   target/release/crane.fmu   (modelDescription.xml + binaries/linux64/crane.so)
# Usage: scripts/build-fmu.sh   (from any directory)
# Cargo has no post-build step, so the tests that need the FMU call this script.
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

cargo build --release --quiet -p crane-fmu
target/release/crane-fmu-pack target/release/libcrane_fmu.so target/release/crane.fmu
echo "built $root/target/release/crane.fmu"
