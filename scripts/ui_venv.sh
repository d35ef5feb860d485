# Shared by scripts/ui_test.sh and scripts/client_test.sh: the Python with the pinned tools of
# scripts/requirements-ui.txt, in target/ui-venv (created when missing). Sets PYTHON and VENV_BIN;
# PYTHON=... from the caller is used as it is.
ui_python() {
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
