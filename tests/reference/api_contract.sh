#!/usr/bin/env bash
# The API against its own OpenAPI document, with schemathesis (issue 18):
#
#     tests/reference/api_contract.sh [--max-examples N] [--seed N]
#
# Builds `paracal`, serves a throwaway database (the demo campaigns, one admin user whose
# token schemathesis sends, so every route is reached) on a free port of 127.0.0.1, runs
# `schemathesis run .../api/openapi.json --checks all` (the settings and their one reason in
# schemathesis.toml), stops the server and exits with schemathesis' status. Schemathesis is
# installed into tests/reference/.venv on first use (PyPI, the version of requirements.txt).
# Not part of scripts/test-all: the Rust test suite never depends on Python.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
examples=25
seed=1
while [ $# -gt 0 ]; do
    case "$1" in
        --max-examples) examples="$2"; shift 2 ;;
        --seed) seed="$2"; shift 2 ;;
        *) echo "usage: $0 [--max-examples N] [--seed N]" >&2; exit 2 ;;
    esac
done

venv="$here/.venv"
if [ ! -x "$venv/bin/schemathesis" ]; then
    echo "== installing schemathesis into $venv"
    python3 -m venv "$venv"
    "$venv/bin/pip" install -q "$(grep '^schemathesis==' "$here/requirements.txt")"
fi

echo "== building paracal"
(cd "$root" && cargo build -q -p paracal)
bin="$root/target/debug/paracal"

work="$(mktemp -d)"
server=""
cleanup() {
    if [ -n "$server" ]; then kill "$server" 2>/dev/null || true; wait "$server" 2>/dev/null || true; fi
    rm -rf "$work"
}
trap cleanup EXIT
db="sqlite://$work/paracal.db"
token="$("$bin" user add schemathesis --role admin --database "$db" 2>/dev/null)"
"$bin" serve --bind 127.0.0.1:0 --database "$db" --static-dir "$root/static" \
    >"$work/stdout" 2>"$work/server.log" &
server=$!
for _ in $(seq 1 600); do
    grep -q '^listening on ' "$work/stdout" 2>/dev/null && break
    sleep 0.1
done
base="$(sed -n 's/^listening on //p' "$work/stdout" | head -1)"
if [ -z "$base" ]; then
    echo "the server did not start:" >&2
    cat "$work/server.log" >&2
    exit 1
fi
echo "== schemathesis against $base (max $examples examples per operation, seed $seed)"
status=0
# From the scratch folder: schemathesis keeps its state in ./.schemathesis.
cd "$work"
# /api/events is left out: the list stream never ends, so no response to check ever comes
# (server/tests/server/events.rs tests it).
"$venv/bin/schemathesis" --config-file "$here/schemathesis.toml" run "$base/api/openapi.json" \
    --checks all --max-examples "$examples" --seed "$seed" --exclude-path /api/events \
    -H "Authorization: Bearer $token" || status=$?
if grep -q 'ERROR\|panicked' "$work/server.log"; then
    echo "== the server logged errors:" >&2
    grep 'ERROR\|panicked' "$work/server.log" | head -20 >&2
    status=1
fi
exit "$status"
