#!/usr/bin/env bash
# The pure crates depend on no I/O crate (issue 15, acceptance line 1), checked on
# `cargo tree -p CRATE -e normal --all-features`:
#   scripts/check-pure-crates.sh CRATE …          no iceoryx2 crate at all, no serial port,
#                                                  MCAP or tracing subscriber (codec, simulator,
#                                                  Allan analysis)
#   scripts/check-pure-crates.sh --types CRATE …  the sample types: iceoryx2's ZeroCopySend trait
#                                                  and derive (and their building blocks) only,
#                                                  none of its shared memory, POSIX or OS layers
# Exits 1 on a breach, naming the crates found.
set -euo pipefail
cd "$(dirname "$0")/.."
io='serialport|mcap|tracing-subscriber|libudev|nix'
banned="iceoryx2[a-z0-9-]*|$io"
if [ "${1:-}" = "--types" ]; then
    shift
    banned="iceoryx2|iceoryx2-cal|iceoryx2-bb-posix|iceoryx2-pal-posix|iceoryx2-bb-linux|iceoryx2-pal-os-api|iceoryx2-bb-memory|$io"
fi
if [ "$#" -eq 0 ]; then
    echo "usage: $0 [--types] CRATE …" >&2
    exit 2
fi
fail=0
for pkg in "$@"; do
    found=$(cargo tree --locked -p "$pkg" -e normal --all-features --prefix none |
        sed 's/ (\*)$//' | sort -u | grep -E "^($banned) " || true)
    if [ -n "$found" ]; then
        echo "$pkg depends on:"
        echo "$found"
        fail=1
    else
        echo "$pkg: no I/O crate in its normal dependency tree"
    fi
done
exit "$fail"
