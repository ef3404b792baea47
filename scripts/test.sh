#!/usr/bin/env bash
# Installs what the tests need (Debian's chromium for the browser tests, the package with its
# test extra) and runs the whole test suite on both cores (pytest-xdist). `.ci/run` calls exactly this.
#
#   bash scripts/test.sh            the whole suite (browser tests included)
#   bash scripts/test.sh --quick    engines and boards with their doctests: no browser, no app, no
#                                   slow Monte-Carlo tests; no chromium install
# Other arguments go to pytest (e.g. `bash scripts/test.sh --quick -k freqid`, `-n 0` for one process).
set -euo pipefail
cd "$(dirname "$0")/.."
quick=0
args=()
for a in "$@"; do
    if [ "$a" = "--quick" ]; then quick=1; else args+=("$a"); fi
done
if [ "$quick" = 0 ] && ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then apt-get update -q && apt-get install -y -q chromium; \
    else sudo apt-get update -q && sudo apt-get install -y -q chromium; fi
fi
# pip's resolve of an install that is already complete takes ~11 s: skipped when this checkout is
# installed editable with every requirement of the test extra met (scripts/deps_ok.py)
if ! python3 -I scripts/deps_ok.py test 2>/dev/null; then
    python3 -m pip install -q -e '.[test]'
fi
# -n 2: this machine has two cores. --dist loadgroup: tests spread one by one over the workers,
# except those marked xdist_group (the mypy runs share one incremental cache; the crash and load
# tests share one expensive server fixture per module), which stay together on one worker.
xdist=(-n "${IDENTBOARD_TEST_WORKERS:-2}" --dist loadgroup)
if [ "$quick" = 1 ]; then
    # the fuzz tests draw a third (engines) or half (boards) of their examples: the full run draws all
    IDENTBOARD_FUZZ_SCALE="${IDENTBOARD_FUZZ_SCALE:-0.5}" python3 -m pytest -q "${xdist[@]}" -m "not browser and not slow and not app" ${args[@]+"${args[@]}"}
else
    python3 -m pytest -q "${xdist[@]}" ${args[@]+"${args[@]}"}
fi
