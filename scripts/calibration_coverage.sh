#!/usr/bin/env bash
# The 200-fit coverage tables of docs/VALIDATION.md (issue #31): the Monte Carlo cases of
# tests/fitting/calibration_coverage.rs with COVERAGE_FITS fits each (default 200), one table row per
# case and parameter: | case | sieve_model | parameter | ci95 coverage | wald95 coverage | SE / empirical sd | withheld | not converged |.
# Minutes of CPU (the test profile, opt-level 1); run by hand, not in .ci/run.
set -euo pipefail
cd "$(dirname "$0")/.."
export COVERAGE_FITS="${COVERAGE_FITS:-200}" COVERAGE_PRINT=1
echo "| case | sieve_model | parameter | ci95 coverage | wald95 coverage | SE / empirical sd | withheld | not converged |"
echo "|---|---|---|---|---|---|---|---|"
cargo test --locked --test fitting calibration_coverage -- --test-threads=1 --nocapture 2>/dev/null | grep -o '| .* |$'
