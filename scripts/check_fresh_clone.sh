#!/usr/bin/env bash
# The README's test command on a fresh clone (issue 16): `git clone` this checkout's HEAD into an
# empty temporary directory, with nothing beside it (no sibling folders, no results of earlier runs), and
# run `cargo test --workspace --release` there. CARGO_TARGET_DIR points at this checkout's target
# directory (or the caller's CARGO_TARGET_DIR), so only the workspace's own crates rebuild.
# Prints cargo's own test output; exits with its status.
# Usage: bash scripts/check_fresh_clone.sh   (from anywhere)
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)
export CARGO_TARGET_DIR=${CARGO_TARGET_DIR:-$root/target}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
git clone --quiet "$root" "$TMP/clone"
cd "$TMP/clone"
echo "fresh clone of $(git rev-parse --short HEAD) in $TMP/clone (beside it: $(ls -A "$TMP" | tr '\n' ' '))"
cargo test --workspace --release
