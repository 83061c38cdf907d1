#!/usr/bin/env bash
# The README's test command: every test, with the set-up it needs done first — the wasm32
# target, the repository's venv `.venv` from requirements.txt, and (as root with apt) the HDF5
# library. What cannot be set up here is skipped with one line saying what was skipped and the
# command that enables it; everything else runs. It never fails late over set-up.
#
# Builds: the default test build (`cargo test --workspace`), then the feature tests (CARLA,
# gymnasium bridge) with `--workspace` as well, so that dependencies resolve to the same
# features and only the crates whose features differ are built again.
set -euo pipefail
cd "$(dirname "$0")/.."
note() { echo "tests/run-all.sh: $*" >&2; }
skipped=()

# The WebAssembly example plugins are built and tested end to end (tests/wasm_plugins.rs).
if ! rustup target list --installed | grep -qx wasm32-unknown-unknown; then
    note "adding the wasm32-unknown-unknown target (the WebAssembly example plugins' tests)"
    rustup target add wasm32-unknown-unknown
fi

# The venv of the gymnasium bridge, the CARLA tests' h5py and the Ray test.
venv=false
if [ -x .venv/bin/python ] || python3 -m venv .venv >/dev/null 2>&1; then
    # Also when .venv exists: requirements.txt may have grown since it was made (a no-op,
    # without the network, when everything is installed).
    if .venv/bin/pip install -q --disable-pip-version-check -r requirements.txt; then
        venv=true
    fi
fi
if $venv; then
    export VIRTUAL_ENV="$PWD/.venv"
    # Build against the venv's Python, so that its version is the linked one.
    export PYO3_PYTHON="$VIRTUAL_ENV/bin/python"
else
    rm -rf .venv
    skipped+=("the gymnasium bridge's, the CARLA loader's and the Ray launcher's tests: no Python venv with requirements.txt; enable them with: sudo apt-get install python3-venv python3-dev && tests/run-all.sh")
fi

# The CARLA dataset loader (`--features carla`) links the HDF5 C library.
have_hdf5() { pkg-config --exists hdf5 2>/dev/null || [ -e /usr/include/hdf5/serial/hdf5.h ]; }
if ! have_hdf5 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    note "installing libhdf5-dev and pkg-config with apt-get (the CARLA loader's tests link the HDF5 library)"
    if ! { apt-get update -qq && apt-get install -y -qq libhdf5-dev pkg-config; } >/dev/null; then
        note "apt-get could not install libhdf5-dev"
    fi
fi
carla=false
if $venv && have_hdf5; then
    carla=true
elif $venv; then
    skipped+=("the CARLA loader's tests (tests/carla.rs): no HDF5 library; enable them with: sudo apt-get install libhdf5-dev pkg-config && tests/run-all.sh")
fi

cargo test --workspace --release
# One feature at a time: a binary with both would load the system's HDF5 (the CARLA loader)
# and h5py's own copy (through the bridge's Python) into one process, which breaks h5py.
if $carla; then
    cargo test --workspace --release --features carla --test carla
fi
if $venv; then
    cargo test --workspace --release --features gym --test gym_bridge
fi
if $venv; then
    # The Ray launcher (examples/cluster/ray_sweep.py) on a local Ray instance with 2 workers
    # against a single-process run: identical merged report. `ray` is optional for users
    # (examples/cluster/requirements-ray.txt); the tests install it.
    .venv/bin/pip install -q --disable-pip-version-check -r examples/cluster/requirements-ray.txt
    .venv/bin/python tests/ray_sweep.py target/release/usn
fi
for s in "${skipped[@]}"; do
    note "SKIPPED $s"
done
