#!/usr/bin/env bash
# All tests: the project's Python environment (pinned: grid2op, lightsim2grid, pandapower,
# onnxruntime, …; needed by the ONNX Runtime tests and the Python bindings), the Rust tests, then
# the Python bindings built and tested. Idempotent; works on a fresh machine (PyPI + crates.io).
set -euo pipefail
cd "$(dirname "$0")/.."
bash tools/setup-python.sh
echo "== cargo test --release"
cargo test --release
echo "== Python bindings (tools/py)"
bash tools/py/build_and_test.sh
echo "== grid2op agent (tools/tests)"
.venv/bin/python -m pytest -q tools/tests
