#!/bin/sh
# Installs the pinned third-party readers of siloflow's particle snapshots (ase for the LAMMPS
# dump, vtk for the VTK XML PolyData; tools/snapshots/requirements.txt) into a venv and runs
# the test that writes a spot drainage's snapshots and reads them back with them.
# Usage: tools/snapshots/check-third-party.sh   (from anywhere in the repository; needs
# python3 with venv and the package index; VENV=dir picks the venv, target/snapshots-venv
# by default)
set -eu
cd "$(dirname "$0")/../.."
VENV="${VENV:-target/snapshots-venv}"
if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
fi
"$VENV/bin/pip" install --quiet -r tools/snapshots/requirements.txt
# The test skips (and says so) without the readers; here they are required.
SILOFLOW_PYTHON="$VENV/bin/python" SILOFLOW_REQUIRE_THIRD_PARTY=1 \
    cargo test --release --test snapshots -- --nocapture
