#!/usr/bin/env bash
# Load test: a release server on loopback, wrk posting the paper example (2001 samples, every
# series returned) to each endpoint, throughput and latency percentiles, and the server's RSS
# before and after (run longer to check that memory stays flat).
#
#   scripts/loadtest.sh                                  # /v1/kinematics, 20 s
#   DURATION=300 scripts/loadtest.sh                     # five minutes per endpoint
#   scripts/loadtest.sh /v1/kinematics /v1/dynamics /v1/cycle
# Env: DURATION (s per endpoint, default 20), CONNECTIONS (default 4), THREADS (wrk threads, default 1),
#      BIN (default target/release/crusher-cycle, built when missing), SERVER_FLAGS,
#      ACCEPT_ENCODING (e.g. gzip: measure compressed responses),
#      BODY (request file; default the paper example from GET /v1/examples/paper).
# Needs wrk (Debian: apt-get install -y wrk). Traffic goes to 127.0.0.1 only.
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

DURATION=${DURATION:-20}
CONNECTIONS=${CONNECTIONS:-4}
THREADS=${THREADS:-1}
BIN=${BIN:-target/release/crusher-cycle}
ENDPOINTS=("$@")
[ ${#ENDPOINTS[@]} -gt 0 ] || ENDPOINTS=(/v1/kinematics)
command -v wrk >/dev/null || { echo "wrk not found: apt-get install -y wrk" >&2; exit 1; }
[ -x "$BIN" ] || cargo build --release --locked --bin crusher-cycle

# shellcheck disable=SC2086
start_server "$BIN" ${SERVER_FLAGS:-}
work=$(mktemp -d)
if [ -n "${BODY:-}" ]; then
    cp "$BODY" "$work/body.json"
else
    curl -fsS "$BASE_URL/v1/examples/paper" -o "$work/body.json"
fi
cat >"$work/post.lua" <<LUA
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
if "${ACCEPT_ENCODING:-}" ~= "" then wrk.headers["Accept-Encoding"] = "${ACCEPT_ENCODING:-}" end
local f = assert(io.open("$work/body.json", "rb"))
wrk.body = f:read("*a")
f:close()
done = function(summary, latency, requests)
  local errors = summary.errors.status + summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout
  io.write(string.format("RESULT requests=%d errors=%d rps=%.1f p50_ms=%.2f p90_ms=%.2f p99_ms=%.2f max_ms=%.2f\n",
    summary.requests, errors, summary.requests / (summary.duration / 1e6),
    latency:percentile(50) / 1e3, latency:percentile(90) / 1e3, latency:percentile(99) / 1e3, latency.max / 1e3))
end
LUA

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); $(date -u +%F)"
echo "wrk: $THREADS thread(s), $CONNECTIONS connections, ${DURATION}s per endpoint, accept-encoding '${ACCEPT_ENCODING:-}'; server: $BIN ${SERVER_FLAGS:-}"
echo "machine load before: $(cut -d' ' -f1-3 /proc/loadavg) (other processes share these cores)"
for ep in "${ENDPOINTS[@]}"; do
    code=$(curl -s -o "$work/probe.json" -w '%{http_code}' -H 'content-type: application/json' --data-binary "@$work/body.json" "$BASE_URL$ep")
    if [ "$code" = 404 ]; then
        echo "SKIP $ep: the server has no such route (404)"
        continue
    fi
    if [ "$code" != 200 ]; then
        echo "FAIL $ep: the paper example answered $code: $(head -c 300 "$work/probe.json")" >&2
        exit 1
    fi
    bytes=$(wc -c <"$work/probe.json")
    rss_before=$(rss_kib "$SERVER_PID")
    echo "== POST $ep (response $bytes bytes); RSS before ${rss_before} KiB"
    # RSS every RSS_EVERY seconds during the run: flat once the allocator has warmed up?
    ( while sleep "${RSS_EVERY:-5}"; do rss_kib "$SERVER_PID" || exit 0; done ) >"$work/rss.txt" 2>/dev/null &
    sampler=$!
    wrk -t"$THREADS" -c"$CONNECTIONS" -d"${DURATION}s" --timeout 10s --latency -s "$work/post.lua" "$BASE_URL$ep" | tee "$work/wrk.txt"
    kill "$sampler" 2>/dev/null || true
    wait "$sampler" 2>/dev/null || true
    rss_after=$(rss_kib "$SERVER_PID")
    echo "RSS during the run (KiB, every ${RSS_EVERY:-5} s): $(tr '\n' ' ' <"$work/rss.txt")"
    echo "RSS after ${rss_after} KiB (change $((rss_after - rss_before)) KiB)"
    grep '^RESULT' "$work/wrk.txt" | sed "s|^RESULT|SUMMARY $ep|"
done
rm -rf "$work"
