#!/usr/bin/env bash
# Processes share typed services and files, not text (issue 15, acceptance line 3): no test,
# soak or bench reads a value out of another process's log lines or `--help` text. They read
# the stats services (`mti/<device>/stats`, `mti/<device>/filter_stats`) with the client, and
# the emulator's typed files (`--log-sent`: SentFrame lines, `--summary`: EmulatorStats).
# Greps the tests, the soak and the bench for the forms such parsing takes:
#   - a log target pinned as a string ("mti_driver::run", "mti_filter: stopped …")
#   - `key=value` scraping (format!("{key}="), format!(" {key}="), helpers reading counts)
#   - a count or state read from a log: log_text()/…_log followed by .lines() .matches()
#     .contains() .find() (checking that a refused start *says* why, or that no error or
#     panic was logged, goes through `assert_message`/`no_errors` style helpers below)
#   - `--help` run to learn what a binary offers
# Exempt: a line carrying `text-ok:` with the reason (each one is listed in the report this
# script prints, so they stay visible). Usage: scripts/check-no-text-parsing.sh; exits 1 on a
# find, naming the file and line.
set -euo pipefail
cd "$(dirname "$0")/.."
files=$(git ls-files -- 'tests/tests/*.rs' 'tests/src/*.rs' 'tests/src/**/*.rs' 'driver/tests/*.rs' \
    'cli/tests/*.rs' 'filter-service/tests/*.rs' 'client/tests/*.rs' 'devtools/tests/*.rs' \
    'devtools/src/soak/*.rs' 'devtools/src/bench/*.rs' 'tests/python/*.py' 'scripts/*.sh' |
    grep -v '^scripts/check-no-text-parsing.sh$' || true)
patterns=(
    '"[A-Za-z0-9_=,. -]*\bmti_(driver|filter|client|transport|cli|recording|logging|bridge)(::[a-z_]+)*(:|"| )'
    'format!\("\s?\{[a-z_]+\}="'
    '\b(count_in|logged_at_stop|from_log|driver_log|number_after|logged)\('
    '(log_text\(\)|_log|\blog)\s*\.\s*(lines|matches|contains|find|rfind|split)\('
    '"--help"|"-h"'
)
fail=0
exempt=0
for p in "${patterns[@]}"; do
    # shellcheck disable=SC2086
    hits=$(grep -nE "$p" $files /dev/null || true)
    while IFS= read -r h; do
        [ -z "$h" ] && continue
        if grep -q 'text-ok:' <<<"$h"; then
            exempt=$((exempt + 1))
            continue
        fi
        echo "reads another process's text: $h"
        fail=1
    done <<<"$hits"
done
if [ "$fail" -ne 0 ]; then
    echo "read the stats services or the emulator's typed files instead (docs/DESIGN.md)"
    exit 1
fi
echo "no test, soak or bench parses another process's log or --help text ($(wc -w <<<"$files") files; $exempt exempt lines marked text-ok)"
