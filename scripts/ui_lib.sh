# Shared by scripts/ui_test.sh and scripts/client_test.sh (sourced after scripts/lib.sh).
# ui_setup: sets BIN (default target/debug/crusher-cycle, built when missing) and PYTHON, the Python
# with the pinned tools of scripts/requirements-ui.txt in target/ui-venv (created when missing;
# PYTHON=... from the caller is used as it is), and VENV_BIN, the folder of its tools.
ui_setup() {
    BIN=${BIN:-target/debug/crusher-cycle}
    [ -x "$BIN" ] || cargo build --locked --bin crusher-cycle
    if [ -z "${PYTHON:-}" ]; then
        local venv=target/ui-venv
        [ -x "$venv/bin/python" ] || python3 -m venv "$venv"
        "$venv/bin/pip" install --quiet --disable-pip-version-check -r scripts/requirements-ui.txt
        PYTHON=$venv/bin/python
    fi
    VENV_BIN=$(dirname "$PYTHON")
    # Playwright drives the system Chromium; it must never fetch a browser of its own.
    export PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1
}

# server_log_clean WHAT: fails (returns 1) when the server logged an error during WHAT.
server_log_clean() {
    grep -q '"level":"ERROR"' "$SERVER_LOG" || return 0
    echo "server logged errors during $1:" >&2
    grep '"level":"ERROR"' "$SERVER_LOG" | head -20 >&2
    return 1
}
