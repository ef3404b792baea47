#!/usr/bin/env bash
# Installs what the tests need (Debian's chromium for the browser tests, the package with its
# test extra) and runs the whole test suite. `.ci/run` calls exactly this.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v chromium >/dev/null 2>&1; then
    if [ "$(id -u)" = 0 ]; then apt-get update -q && apt-get install -y -q chromium; \
    else sudo apt-get update -q && sudo apt-get install -y -q chromium; fi
fi
python3 -m pip install -q -e '.[test]'
python3 -m pytest -q "$@"
