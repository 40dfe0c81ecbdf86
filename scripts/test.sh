#!/usr/bin/env bash
# The README's test command: set-up and test set-up (idempotent), then every test of the workspace,
# with the `mpi` feature (the 2-rank training test runs under Open MPI's mpirun).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/test-setup.sh
# A fresh clone builds everything once: incremental compilation's bookkeeping only costs there
# (set CARGO_INCREMENTAL=1 to keep it while iterating).
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"
cargo test --workspace --locked --features egopat3d/mpi
