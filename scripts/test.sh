#!/usr/bin/env bash
# The README's test command: set-up and test set-up (idempotent), then every test of the workspace.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
bash scripts/test-setup.sh
cargo test --workspace --locked
