#!/usr/bin/env bash
# The production driver does not ship the emulator (issue 15): `mti-emulator` is not in the
# dependency tree of `mti-driver` (normal and build dependencies, all features), read from
# `cargo tree`. The tests crate and `mti-dev soak` may depend on both.
# Usage: scripts/check-driver-deps.sh; exits 1 naming the path to the emulator if it is there.
set -euo pipefail
cd "$(dirname "$0")/.."
banned="mti-emulator"
tree=$(cargo tree --locked -p mti-driver -e normal,build --all-features --prefix none |
    sed 's/ (\*)$//' | sort -u)
if grep -qE "^($banned) " <<<"$tree"; then
    echo "mti-driver depends on $banned:"
    cargo tree --locked -p mti-driver -e normal,build --all-features -i "$banned" || true
    exit 1
fi
echo "mti-driver: no $banned in its normal and build dependency tree ($(grep -c . <<<"$tree") crates)"
