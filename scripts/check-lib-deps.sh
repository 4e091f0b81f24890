#!/usr/bin/env bash
# Library crates keep their errors typed (issue 15, acceptance line 4): no package with a
# library target (lib, rlib, cdylib, staticlib) has `anyhow` among its normal
# [dependencies]; binaries-only packages (mti-cli) and dev-dependencies (examples, tests,
# benches) may use it. Read from `cargo metadata`, not from our own parsing of Cargo.toml.
# Exempt: the packages named in `exempt` below, each with its reason here. None: the test
# harness mti-tests and the developer tooling mti-devtools have typed errors too.
# Usage: scripts/check-lib-deps.sh; exits 1 naming each library that depends on anyhow.
set -euo pipefail
cd "$(dirname "$0")/.."
exempt=""
cargo metadata --locked --no-deps --format-version 1 | EXEMPT="$exempt" python3 -c '
import json, os, sys
meta = json.load(sys.stdin)
exempt = set(os.environ["EXEMPT"].split())
lib_kinds = {"lib", "rlib", "cdylib", "staticlib", "dylib", "proc-macro"}
bad, libs = [], []
for p in meta["packages"]:
    kinds = {k for t in p["targets"] for k in t["kind"]}
    if not kinds & lib_kinds or p["name"] in exempt:
        continue
    libs.append(p["name"])
    normal = [d["name"] for d in p["dependencies"] if d["kind"] is None]
    if "anyhow" in normal:
        bad.append(p["name"])
for name in bad:
    print(f"{name}: a library crate with anyhow in its [dependencies] (use a thiserror enum that keeps the cause)")
if bad:
    sys.exit(1)
names, skipped = " ".join(sorted(libs)), " ".join(sorted(exempt)) or "none"
print(f"no anyhow in the [dependencies] of the {len(libs)} library crates ({names}); exempt: {skipped}")
'
