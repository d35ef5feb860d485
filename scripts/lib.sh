# Shared by scripts/*.sh: start the service on a free loopback port and stop it on exit.
# Usage: start_server BINARY [server flags...]; sets SERVER_PID and BASE_URL.

start_server() {
    local bin=$1
    shift
    SERVER_LOG=$(mktemp)
    # Port 0: the kernel picks a free loopback port; the server logs the address it bound.
    "$bin" serve --addr 127.0.0.1:0 --log-format json "$@" 2>"$SERVER_LOG" &
    SERVER_PID=$!
    trap stop_server EXIT
    local addr="" i
    for i in $(seq 1 200); do
        addr=$(grep -o '"addr":"127\.0\.0\.1:[0-9]*"' "$SERVER_LOG" | head -n1 | cut -d'"' -f4 || true)
        [ -n "$addr" ] && break
        kill -0 "$SERVER_PID" 2>/dev/null || { cat "$SERVER_LOG" >&2; echo "server exited" >&2; exit 1; }
        sleep 0.05
    done
    [ -n "$addr" ] || { cat "$SERVER_LOG" >&2; echo "server did not report its address" >&2; exit 1; }
    BASE_URL="http://$addr"
    echo "server pid $SERVER_PID at $BASE_URL (log $SERVER_LOG)"
}

stop_server() {
    if [ -n "${SERVER_PID:-}" ] && kill -0 "$SERVER_PID" 2>/dev/null; then
        kill -TERM "$SERVER_PID"
        wait "$SERVER_PID" || true
    fi
    SERVER_PID=""
}

# Resident set size of a process (KiB).
rss_kib() {
    awk '/^VmRSS:/ {print $2}' "/proc/$1/status"
}
