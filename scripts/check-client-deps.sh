#!/usr/bin/env bash
# What an application that links the client gets (issue 15, acceptance line 1): at most MAX
# crates in `cargo tree -p PACKAGE -e normal`, none of mcap, zstd, lz4, tracing-subscriber, and
# no toml but the one iceoryx2 itself depends on (it reads its own config files with it).
# Usage: scripts/check-client-deps.sh [PACKAGE (mti-client)] [MAX (65)]; exits 1 on a breach.
set -euo pipefail
cd "$(dirname "$0")/.."
pkg=${1:-mti-client}
max=${2:-65}
crates=$(cargo tree --locked -p "$pkg" -e normal --prefix none | sed 's/ (\*)$//' | sort -u)
count=$(grep -c . <<<"$crates")
fail=0
if [ "$count" -gt "$max" ]; then
    echo "$pkg: $count crates in its normal dependency tree (at most $max)"
    fail=1
fi
banned=$(grep -E '^(mcap|zstd|zstd-sys|zstd-safe|lz4|lz4-sys|lz4_flex|tracing-subscriber) ' <<<"$crates" || true)
if [ -n "$banned" ]; then
    echo "$pkg depends on:"
    echo "$banned"
    fail=1
fi
# every toml in the tree must be there for iceoryx2 alone
for t in $(grep -E '^toml ' <<<"$crates" | awk '{print $1 "@" substr($2, 2)}'); do
    users=$(cargo tree --locked -p "$pkg" -e normal -i "$t" --prefix none --depth 1 | tail -n +2 |
        sed 's/ (\*)$//' | grep -vE '^iceoryx2(-[a-z-]+)? ' || true)
    if [ -n "$users" ]; then
        echo "$pkg: $t is used by more than iceoryx2:"
        echo "$users"
        fail=1
    fi
done
if [ "$fail" -ne 0 ]; then exit 1; fi
echo "$pkg: $count crates in its normal dependency tree (at most $max); no mcap, zstd, lz4, tracing-subscriber; toml only under iceoryx2"
