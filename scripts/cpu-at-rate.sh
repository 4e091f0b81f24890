#!/usr/bin/env bash
# Measures CPU (% of one core) and resident memory of mti-driver and mti-filter under
# `mti up` at a given rate, from /proc/<pid>/stat (utime+stime) and /proc/<pid>/status (VmRSS).
# Usage: scripts/cpu-at-rate.sh [RATE_HZ=100] [SECONDS=30]   (after cargo build --release)
set -euo pipefail
rate=${1:-100}
secs=${2:-30}
bin=$(cd "$(dirname "$0")/.." && pwd)/target/release
tmp=$(mktemp -d)
trap 'kill "$up" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$tmp"; rm -f /dev/shm/mticpu$$_*' EXIT
cat > "$tmp/mti.toml" <<TOML
[transport]
prefix = "mticpu$$_"
root_path = "$tmp/iox2/"
TOML
"$bin/mti" up --config "$tmp/mti.toml" --rate "$rate" --status-every 0 -q 2>"$tmp/up.log" &
up=$!
sleep 3
pid_of() { for c in $(cat /proc/"$up"/task/*/children); do if [ "$(cat /proc/"$c"/comm)" = "$1" ]; then echo "$c"; fi; done; }
drv=$(pid_of mti-driver); flt=$(pid_of mti-filter)
ticks() { awk '{print $14 + $15}' /proc/"$1"/stat; }
hz=$(getconf CLK_TCK)
d0=$(ticks "$drv"); f0=$(ticks "$flt"); t0=$(date +%s.%N)
sleep "$secs"
d1=$(ticks "$drv"); f1=$(ticks "$flt"); t1=$(date +%s.%N)
rss() { awk '/VmRSS/ {print $2/1024}' /proc/"$1"/status; }
awk -v d=$((d1 - d0)) -v f=$((f1 - f0)) -v hz="$hz" -v t0="$t0" -v t1="$t1" -v rate="$rate" \
    -v dr="$(rss "$drv")" -v fr="$(rss "$flt")" 'BEGIN {
  el = t1 - t0;
  printf "{\"rate_hz\": %s, \"seconds\": %.1f, \"driver_cpu_pct\": %.3f, \"filter_cpu_pct\": %.3f, \"driver_rss_mib\": %.1f, \"filter_rss_mib\": %.1f}\n",
    rate, el, 100 * d / hz / el, 100 * f / hz / el, dr, fr }'
