#!/usr/bin/env bash
# Browser test of the cycle page: starts the debug binary on a free loopback port, loads
# /ui/?example=loaded and ?example=paper in headless Chromium (the distribution's package, never a
# downloaded browser), checks every figure is drawn, a bad request shows its problem, the sample
# limit stays within the page's point budget, and nothing is loaded from outside the server.
# Screenshots go to target/ui/. Needs /usr/bin/chromium (.ci/run installs it) and Python with
# `playwright` (scripts/requirements-ui.txt, pinned; installed into target/ui-venv when missing).
#
#   scripts/ui_test.sh
#   PYTHON=/path/to/python scripts/ui_test.sh      # a Python that has the pins already
set -euo pipefail
cd "$(dirname "$0")/.."
. scripts/lib.sh
. scripts/ui_lib.sh

ui_setup
[ -x /usr/bin/chromium ] || { echo "ui_test: /usr/bin/chromium missing (apt-get install -y chromium)" >&2; exit 1; }

# The sample limit the page is checked at (the server's default cap).
MAX_SAMPLES=${UI_MAX_SAMPLES:-1000000}
start_server "$BIN" --max-samples "$MAX_SAMPLES" --timeout-ms 300000
status=0
"$PYTHON" scripts/ui_test.py "$BASE_URL" target/ui "$MAX_SAMPLES" || status=$?
server_log_clean "the browser test" || status=1
stop_server
exit $status
