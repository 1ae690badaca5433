#!/usr/bin/env bash
# Build the Python bindings (tools/py) into the project's .venv and run their tests.
# Idempotent; works from scratch (creates .venv with python3 -m venv if missing) using only PyPI
# and crates.io. Exits non-zero if the build or a test fails.
#
#   bash tools/py/build_and_test.sh            # build (release) + pytest tools/py/tests
#   PYTEST_ARGS="-k vec -x" bash tools/py/build_and_test.sh
#
# The Rust build uses its own target folder (tools/py/target, git-ignored) so that it does not
# contend with the root workspace's target/ (cargo still serialises on its package cache lock).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
venv="$root/.venv"
py="$venv/bin/python"

if [ ! -x "$py" ]; then
    echo "== creating $venv"
    python3 -m venv "$venv"
fi

# Tools the build and the tests need. `pip install` skips what is already satisfied, so this is
# quick on a prepared venv; numpy is normally there already (tools/requirements.txt pins it).
need=()
"$py" -c 'import maturin' 2>/dev/null || need+=("maturin>=1.9,<2")
"$py" -c 'import pytest' 2>/dev/null || need+=("pytest>=7")
"$py" -c 'import numpy' 2>/dev/null || need+=("numpy>=1.24")
if [ ${#need[@]} -gt 0 ]; then
    echo "== pip install ${need[*]}"
    "$py" -m pip install --quiet --disable-pip-version-check "${need[@]}"
fi
# gymnasium is optional: the gym wrapper tests are skipped without it.
if ! "$py" -c 'import gymnasium' 2>/dev/null; then
    echo "== pip install gymnasium (optional)"
    "$py" -m pip install --quiet --disable-pip-version-check "gymnasium>=1.0" \
        || echo "   gymnasium not installed: its tests will be skipped"
fi

echo "== maturin develop --release (tools/py)"
start=$(date +%s)
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$here/target}"
(
    cd "$here"
    VIRTUAL_ENV="$venv" PATH="$venv/bin:$PATH" "$venv/bin/maturin" develop --release --quiet
)
echo "   built in $(( $(date +%s) - start )) s"

echo "== pytest tools/py/tests"
cd "$root"
# shellcheck disable=SC2086
"$py" -m pytest "$here/tests" -q ${PYTEST_ARGS:-}
