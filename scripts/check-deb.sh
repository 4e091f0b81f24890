#!/usr/bin/env bash
# The Debian package (issue 17, line 7): builds it with cargo-deb from the binaries the test
# command built (no rebuild), then checks with dpkg-deb, not with our own reading of the
# metadata, that it carries the four binaries, the udev rule, the systemd units, the
# configuration as a conffile, and the postinst, and not the developer tool mti-dev (bench, soak). Usage: scripts/check-deb.sh; exits 1 on a miss.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v cargo-deb >/dev/null 2>&1; then
    echo "installing cargo-deb 3.8.0 (debug build: it only packs files here)"
    cargo install --quiet --locked --debug --version 3.8.0 cargo-deb
fi
out="$(mktemp -d)/mti-shm.deb"
trap 'rm -rf "$(dirname "$out")"' EXIT
# --profile dev packs target/debug (cargo-deb warns that releases should use release).
# --strip and the system's gzip: the debug binaries are 780 MB with their symbols, and the
# debug build of cargo-deb took 4 min 43 s to compress them (3 s this way).
cargo deb --quiet -p mti-cli --no-build --profile dev --strip --fast --compress-type gz --compress-system -o "$out" 2>/dev/null
contents=$(dpkg-deb -c "$out")
fail=0
for f in usr/bin/mti usr/bin/mti-driver usr/bin/mti-filter usr/bin/mti-bridge \
    usr/lib/udev/rules.d/99-mti-shm.rules usr/lib/systemd/system/mti@.service \
    usr/lib/systemd/user/mti.service etc/mti-shm/mti.toml; do
    if ! grep -qE " \./$f\$" <<<"$contents"; then
        echo "the package lacks /$f"
        fail=1
    fi
done
for b in mti mti-driver mti-filter mti-bridge; do
    grep -qE "^-rwxr-xr-x .* \./usr/bin/$b\$" <<<"$contents" || { echo "/usr/bin/$b is not 755"; fail=1; }
done
if grep -qE " \./usr/bin/mti-dev\$" <<<"$contents"; then
    echo "the package ships the developer tool /usr/bin/mti-dev"
    fail=1
fi
ctrl=$(mktemp -d)
dpkg-deb -e "$out" "$ctrl"
grep -qx "/etc/mti-shm/mti.toml" "$ctrl/conffiles" || { echo "mti.toml is not a conffile"; fail=1; }
[ -x "$ctrl/postinst" ] || { echo "no postinst"; fail=1; }
grep -q '^Package: mti-shm$' "$ctrl/control" || { echo "the package is not named mti-shm"; fail=1; }
rm -rf "$ctrl"
# The stripped binaries still start: each one unpacked from the package exits 0 on --version.
root=$(mktemp -d)
dpkg-deb -x "$out" "$root"
for b in mti mti-driver mti-filter mti-bridge; do
    "$root/usr/bin/$b" --version >/dev/null 2>&1 || { echo "/usr/bin/$b from the package does not run"; fail=1; }
done
rm -rf "$root"
if [ "$fail" = 0 ]; then
    echo "mti-shm.deb: $(grep -c . <<<"$contents") entries; the binaries, udev rule, units, conffile and postinst are in"
fi
exit "$fail"
