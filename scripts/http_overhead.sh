#!/usr/bin/env bash
# Issue #35: the server CPU of one summary-only cycle request against the same request through
# the engine alone, on the same machine in the same run.
#
#   scripts/http_overhead.sh                # 3 alternating rounds of 15 s load and the bench
# Env: ROUNDS (default 3), DURATION (s of load per round, default 15), CONNECTIONS (default 1),
#      SERVER_CORE (default 0), LOAD_CORE (default 1), BIN (default target/release/crusher-cycle,
#      built when missing), SERVER_FLAGS, PERF=1 (also record a profile of the server: perf.data).
#
# The server runs pinned to SERVER_CORE (`taskset`), the load generator (wrk) to LOAD_CORE. The
# server's user + system CPU (/proc/PID/stat, every thread) over a load round divided by the
# requests it answered is the CPU per request. The engine-only time is the criterion bench
# `cycle/paper_example_summary_only_with_engine` (analysis::cycle of the parsed request
# with `fields: ["summary", "energy"]` and its JSON), run pinned to SERVER_CORE between the load
# rounds; each round prints both and their ratio. Needs wrk (apt-get install -y wrk).
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh

ROUNDS=${ROUNDS:-3}
DURATION=${DURATION:-15}
CONNECTIONS=${CONNECTIONS:-1}
SERVER_CORE=${SERVER_CORE:-0}
LOAD_CORE=${LOAD_CORE:-1}
BIN=${BIN:-target/release/crusher-cycle}
BENCH=paper_example_summary_only_with_engine
command -v wrk >/dev/null || { echo "wrk not found: apt-get install -y wrk" >&2; exit 1; }
[ -x "$BIN" ] || cargo build --release --locked --bin crusher-cycle
# The bench binary once, so the rounds time the bench, not its build.
cargo bench --locked --bench cycle --no-run >/dev/null 2>&1

# The server starts from this shell pinned to SERVER_CORE, so it inherits the pin (and sizes its
# runtime for one core); the shell gets its own cores back afterwards.
own_cores=$(taskset -pc $$ | awk '{print $NF}')
taskset -pc "$SERVER_CORE" $$ >/dev/null
# shellcheck disable=SC2086
start_server "$BIN" ${SERVER_FLAGS:-}
taskset -pc "$own_cores" $$ >/dev/null
work=$(mktemp -d)
curl -fsS "$BASE_URL/v1/examples/paper" |
    python3 -c 'import json, sys; r = json.load(sys.stdin); r["output"] = {"fields": ["summary", "energy"]}; print(json.dumps(r))' \
        >"$work/body.json"
cat >"$work/post.lua" <<LUA
wrk.method = "POST"
wrk.headers["Content-Type"] = "application/json"
local f = assert(io.open("$work/body.json", "rb"))
wrk.body = f:read("*a")
f:close()
done = function(summary, latency, requests)
  local errors = summary.errors.status + summary.errors.connect + summary.errors.read + summary.errors.write + summary.errors.timeout
  io.write(string.format("RESULT %d %d\n", summary.requests, errors))
end
LUA
ticks=$(getconf CLK_TCK)
cpu_ticks() { awk '{print $14 + $15}' "/proc/$SERVER_PID/stat"; }

echo "machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'); $(date -u +%F)"
echo "server on core $SERVER_CORE: $BIN ${SERVER_FLAGS:-}; wrk on core $LOAD_CORE, $CONNECTIONS connection(s), ${DURATION}s a round"
# Warm the server (allocator, buffers) before the first round.
taskset -c "$LOAD_CORE" wrk -t1 -c"$CONNECTIONS" -d2s -s "$work/post.lua" "$BASE_URL/v1/cycle" >/dev/null
if [ "${PERF:-}" = 1 ]; then
    perf record -F 2000 -g --call-graph dwarf,16384 -p "$SERVER_PID" -o perf.data -- sleep "$DURATION" >/dev/null 2>&1 &
    perf_pid=$!
fi
for round in $(seq 1 "$ROUNDS"); do
    before=$(cpu_ticks)
    result=$(taskset -c "$LOAD_CORE" wrk -t1 -c"$CONNECTIONS" -d"${DURATION}s" -s "$work/post.lua" "$BASE_URL/v1/cycle" | awk '/^RESULT/ {print $2, $3}')
    after=$(cpu_ticks)
    read -r requests errors <<<"$result"
    [ "$errors" = 0 ] || { echo "round $round: $errors errors" >&2; exit 1; }
    server_us=$(python3 -c "print(($after - $before) / $ticks / $requests * 1e6)")
    taskset -c "$SERVER_CORE" cargo bench --locked --bench cycle -- --noplot "cycle/$BENCH\$" >/dev/null 2>&1
    engine_us=$(python3 -c "import json; print(json.load(open('target/criterion/cycle/$BENCH/new/estimates.json'))['median']['point_estimate'] / 1e3)")
    python3 -c "print(f'round $round: {$requests} requests, server CPU {$server_us:.1f} µs per request, engine only {$engine_us:.1f} µs: ratio {$server_us / $engine_us:.3f}')"
done
[ -z "${perf_pid:-}" ] || wait "$perf_pid" || true
